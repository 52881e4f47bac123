#!/usr/bin/env python3
"""Alternating timed runs of two fpmd binaries (bench/README.md, "Profiling
configurations").

    python3 bench/ab_pairs.py RUN_DIR THREADS PAIRS STEPS BINARY_A BINARY_B

RUN_DIR is a finished run (a warm-up, e.g. one of compare.py's
``bench/results/work/fpmd_dpd_24000_warmup/run``). Each pair resumes two copies of
its checkpoint for STEPS more steps on THREADS threads, one with each binary (A
first in even pairs, B first in odd ones), and times the step loop as compare.py
does (``wall_time_s`` less ``checkpoint_s`` of the resumed run's summary.json).
Prints each pair's rates (M particle-steps/s) and B/A, then the median of each
binary's rates and the median and mean (± its standard error) of the per-pair
ratios: the two runs of a pair are seconds apart, so a pair's ratio sees less of
the machine's slow spells than the two medians do.
"""

import json
import shutil
import statistics as st
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare import step_loop_s  # noqa: E402


def fail(msg: str) -> None:
    sys.exit(f"error: {msg}")


def rate(binary: Path, run: Path, warm: int, steps: int, threads: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "run"
        shutil.copytree(run, d)
        cmd = [str(binary), "run", "--resume", str(d / "checkpoint"), "--steps", str(warm + steps)]
        p = subprocess.run(cmd + ["--threads", str(threads)], capture_output=True, text=True)
        if p.returncode != 0:
            fail(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip()[-500:]}")
        perf = json.loads((d / "summary.json").read_text())["performance"]
        if perf["steps_this_invocation"] != steps:
            fail(f"{binary} ran {perf['steps_this_invocation']} steps, not {steps}")
        return perf["particle_steps_per_second"] * perf["wall_time_s"] / step_loop_s(perf) / 1e6


def main() -> None:
    if len(sys.argv) != 7:
        fail("usage: ab_pairs.py RUN_DIR THREADS PAIRS STEPS BINARY_A BINARY_B")
    run = Path(sys.argv[1])
    try:
        threads, pairs, steps = (int(x) for x in sys.argv[2:5])
    except ValueError:
        fail(f"THREADS, PAIRS and STEPS must be whole numbers, not {sys.argv[2:5]}")
    if threads < 1 or pairs < 2 or steps < 1:
        fail("THREADS and STEPS must be at least 1, PAIRS at least 2")
    a, b = Path(sys.argv[5]), Path(sys.argv[6])
    for x in (a, b):
        if not x.is_file():
            fail(f"{x}: no such binary")
    summary = run / "summary.json"
    if not (run / "checkpoint").is_file() or not summary.is_file():
        fail(f"{run}: not a finished run (no checkpoint and summary.json)")
    warm = json.loads(summary.read_text())["performance"]["steps_this_invocation"]
    ra, rb, ratios = [], [], []
    for k in range(pairs):
        if k % 2 == 0:
            x, y = rate(a, run, warm, steps, threads), rate(b, run, warm, steps, threads)
        else:
            y, x = rate(b, run, warm, steps, threads), rate(a, run, warm, steps, threads)
        ra.append(x)
        rb.append(y)
        ratios.append(y / x)
        print(f"A {x:.3f}  B {y:.3f}  B/A {y / x:.3f}", flush=True)
    print(
        f"medians: A {st.median(ra):.3f}, B {st.median(rb):.3f}; B/A per pair: median {st.median(ratios):.3f}, "
        f"mean {st.mean(ratios):.3f} ± {st.stdev(ratios) / len(ratios) ** 0.5:.3f}; B faster in "
        f"{sum(r > 1 for r in ratios)} of {len(ratios)}"
    )


if __name__ == "__main__":
    main()
