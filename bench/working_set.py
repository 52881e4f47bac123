#!/usr/bin/env python3
"""The memory a step of fpmd works through, measured as last-level cache misses in
Valgrind's cache simulator, for last-level caches of a few sizes (bench/README.md,
change 55).

    python3 bench/working_set.py [--fpmd PATH] [--models dpd,fpm] [--sizes 2,3,4]

For each model (the benchmark's Groot-Warren DPD and FPM with spin at N = 24 000,
`compare.py`'s configurations), a 50-step warm-up run writes a checkpoint; then
`valgrind --tool=cachegrind --cache-sim=yes` runs the resumed checkpoint for 10 and
for 30 more steps on one thread, with a last-level cache of each size (16-way, or
12-way where that makes the number of sets a power of two), and the difference of
the two runs, over 20 steps, gives the data references, first-level misses and
last-level misses per step: the start-up (reading the checkpoint, the first sort)
cancels. A step whose data fits in the last level misses it only for what it writes
out of the cache; one whose data does not fit goes to memory for much of it.

Needs Valgrind (Debian's `valgrind` package); about a minute per model and size.
The binary is `target/release/fpmd` unless `--fpmd` names another (build it with
`cargo build --release -p fpmd`).
"""

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare import DT, fpmd_config  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
N = 24000
WARMUP = 50


def ways_for(size: int) -> int:
    """16 ways, or fewer where that makes the number of 64-byte sets a power of two."""
    for ways in (16, 12, 8, 6, 4, 3, 2, 1):
        sets = size // (64 * ways)
        if sets * 64 * ways == size and sets & (sets - 1) == 0:
            return ways
    sys.exit(f"error: {size} bytes: no associativity gives a power-of-two number of sets")


def counts(text: str) -> dict:
    """Cachegrind's summary: data references, D1 misses and LL data misses."""
    out = {}
    for key, name in (("refs", r"D\s+refs"), ("d1", r"D1\s+misses"), ("ll", r"LLd\s+misses")):
        m = re.search(name + r":\s+([\d,]+)", text)
        if not m:
            raise RuntimeError(f"no '{name}' line in cachegrind's output:\n{text[-2000:]}")
        out[key] = int(m.group(1).replace(",", ""))
    return out


def cachegrind(fpmd: Path, run: Path, steps: int, size: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "run"
        shutil.copytree(run, d)
        cmd = [
            "valgrind",
            "--tool=cachegrind",
            "--cache-sim=yes",
            f"--LL={size},{ways_for(size)},64",
            f"--cachegrind-out-file={tmp}/cg.out",
            str(fpmd),
            "run",
            "--resume",
            str(d / "checkpoint"),
            "--steps",
            str(WARMUP + steps),
            "--threads",
            "1",
        ]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
        return counts(p.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fpmd", type=Path, default=ROOT / "target" / "release" / "fpmd")
    ap.add_argument("--models", default="dpd,fpm", help="comma-separated: dpd, ext, fpm (default dpd,fpm)")
    ap.add_argument("--sizes", default="2,3,4", help="last-level cache sizes in MB, comma-separated (default 2,3,4)")
    args = ap.parse_args()
    if shutil.which("valgrind") is None:
        sys.exit("error: valgrind is not installed (Debian: apt-get install valgrind)")
    if not args.fpmd.is_file():
        sys.exit(f"error: {args.fpmd}: no such binary (cargo build --release -p fpmd, or --fpmd PATH)")
    models = [m for m in args.models.split(",") if m]
    for m in models:
        if m not in ("dpd", "ext", "fpm"):
            sys.exit(f"error: model {m!r}: give dpd, ext or fpm")
    try:
        sizes = [int(float(s) * 2**20) for s in args.sizes.split(",") if s]
    except ValueError:
        sys.exit(f"error: --sizes {args.sizes!r}: give sizes in MB, comma-separated")
    if not sizes or any(s < 2**16 for s in sizes):
        sys.exit("error: --sizes: give at least one size of at least 0.0625 MB")
    print(f"fpmd: {args.fpmd}; N = {N}, 1 thread; per step, from the difference of 30- and 10-step resumed runs")
    print()
    print("| model | last-level cache | data refs | D1 misses | LL misses | LL misses / D1 misses |")
    print("|---|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for model in models:
            warm = Path(tmp) / model
            warm.mkdir()
            (warm / "config.toml").write_text(fpmd_config(model, N, WARMUP, DT))
            p = subprocess.run(
                [str(args.fpmd), "run", "config.toml", "--output", "run", "--threads", "1"],
                cwd=warm,
                capture_output=True,
                text=True,
            )
            if p.returncode != 0:
                sys.exit(f"error: the warm-up run failed ({p.returncode}):\n{p.stdout[-1000:]}{p.stderr[-1000:]}")
            summary = json.loads((warm / "run" / "summary.json").read_text())
            if summary["performance"]["steps_this_invocation"] != WARMUP:
                sys.exit(f"error: the warm-up run made {summary['performance']['steps_this_invocation']} steps, not {WARMUP}")
            for size in sizes:
                a, b = (cachegrind(args.fpmd, warm / "run", s, size) for s in (10, 30))
                per = {k: (b[k] - a[k]) / 20 for k in a}
                print(
                    f"| {model} | {size / 2**20:g} MB | {per['refs'] / 1e6:.2f} M | {per['d1'] / 1e3:.0f} k "
                    f"| {per['ll'] / 1e3:.1f} k | {per['ll'] / per['d1']:.3f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
