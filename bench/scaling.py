#!/usr/bin/env python3
"""Cost per particle-step and memory per particle from N = 10^4 to 10^7 (FPM with spin).

The fluid particle model with spin (rho = 3, a = 25, gamma_par = gamma_perp = 4.5,
I = 0.1, kT = 1, dt = 0.04, dpd-vv) in cubic periodic boxes of N = 10^4, 10^5, 10^6 and
10^7 particles, from a random start: `--warmup` steps (default 20), then `--steps` timed
steps (default 20, or more below N = 10^5: at least 2·10^6 particle-steps, about a
second, where 20 steps of 10^4 particles took a tenth of one and moved by 20 %)
resumed from the warm-up's checkpoint on 1 and 2 threads. The table:
particle-steps per second and nanoseconds per particle-step (the step loop only, from
summary.json, less the time spent writing checkpoints) and the peak resident memory of each process (its VmHWM, sampled as
compare.py does) per particle.

    cargo build --release -p fpmd       # the default build: an MPI build would add
                                        # the MPI library's ~14 MB to every peak
    python3 bench/scaling.py            # about 7 minutes on 2 cores (10^7 dominates)
    python3 bench/scaling.py --largest 1000000

Writes bench/SCALING.md (committed) and bench/results/scaling.json.
"""
import argparse
import json
import os
import shutil
from pathlib import Path

from compare import run_process, step_loop_s

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "bench", "results")
WORK = os.path.join(OUT, "scaling-work")

CONFIG = """version = 1
[system]
dimension = 3
box = [{l}, {l}, {l}]
particles = {n}
kT = 1.0
seed = 3
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5, s_par = 2.0, s_perp = 2.0 }}
[integrator]
kind = "dpd-vv"
timestep = 0.04
[run]
steps = {steps}
equilibration = 0
thermo_every = {steps}
checkpoint_every = {steps}
"""


def run(args, cwd):
    """Run a command in `cwd`; return its wall time and peak RSS (bytes): the
    program's own VmHWM, as compare.py measures it (the child's ru_maxrss would
    include the resident set of the forked copy of this Python process)."""
    r = run_process(args, env=None, cwd=Path(cwd), nice=0)
    if r["rc"] != 0:
        with open(os.path.join(cwd, "stdout.txt")) as f:
            raise SystemExit(f"{' '.join(args)} failed: {f.read()}")
    return r["process_wall_s"], r["peak_rss_bytes"]


def timed_steps(n, steps):
    """The timed steps at N = n: `steps`, or enough for 2·10^6 particle-steps."""
    return max(steps, -(-2_000_000 // n))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fpmd", default=os.path.join(ROOT, "target", "release", "fpmd"))
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--largest", type=int, default=10_000_000)
    args = ap.parse_args()
    fpmd = os.path.join(OUT, "scaling-fpmd")
    os.makedirs(WORK, exist_ok=True)
    shutil.copy(args.fpmd, fpmd)
    rows = []
    n = 10_000
    while n <= args.largest:
        l = round((n / 3.0) ** (1 / 3), 6)
        folder = os.path.join(WORK, f"n{n}")
        shutil.rmtree(folder, ignore_errors=True)
        os.makedirs(folder)
        cfg = os.path.join(folder, "config.toml")
        with open(cfg, "w") as f:
            f.write(CONFIG.format(l=l, n=n, steps=args.warmup))
        wall, rss_fresh = run([fpmd, "run", cfg, "--output", os.path.join(folder, "warmup"), "--force"], folder)
        for threads in [1, 2]:
            out = os.path.join(folder, f"t{threads}")
            shutil.copytree(os.path.join(folder, "warmup"), out)
            wall, rss = run(
                [
                    fpmd,
                    "run",
                    "--resume",
                    os.path.join(out, "checkpoint"),
                    "--steps",
                    str(args.warmup + timed_steps(n, args.steps)),
                    "--threads",
                    str(threads),
                ],
                out,
            )
            with open(os.path.join(out, "summary.json")) as f:
                perf = json.load(f)["performance"]
            # The checkpoint written at the end (1.9 GB at N = 10^7) is timed apart:
            # it is I/O, not the cost of a step.
            checkpoint_s = perf.get("checkpoint_s", 0.0)
            rate = n * perf["steps_this_invocation"] / step_loop_s(perf)
            rows.append(
                dict(
                    n=n,
                    threads=threads,
                    particle_steps_per_second=rate,
                    checkpoint_s=checkpoint_s,
                    ns_per_particle_step=1e9 / rate,
                    peak_rss_bytes=rss,
                    peak_rss_fresh_bytes=rss_fresh,
                    bytes_per_particle=rss / n,
                    wall_s=wall,
                )
            )
            print(f"N = {n:>9}, {threads} thread(s): {rate / 1e6:.3f} M particle-steps/s, "
                  f"{1e9 / rate:.0f} ns/particle-step, peak {rss / 2**20:.0f} MiB ({rss / n:.0f} B/particle)",
                  flush=True)
        shutil.rmtree(folder)
        n *= 10
    lines = [
        "# Cost and memory per particle against N (FPM with spin, dt = 0.04)",
        "",
        f"`python3 bench/scaling.py` ({args.warmup} warm-up steps, {args.steps} timed steps "
        "(at least 2·10⁶ particle-steps: 200 at N = 10⁴) resumed "
        "from the warm-up's checkpoint; peak RSS of the resumed process). The step loop's time "
        "less that of the checkpoints it writes (every 20 steps and at its end; encoded, synced and "
        "renamed: the last column, `checkpoint_s` of summary.json), which is I/O rather than the cost "
        "of a step.",
        "",
        "| N | threads | particle-steps/s | ns per particle-step | peak RSS (MiB) | bytes/particle | checkpoint s |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['threads']} | {r['particle_steps_per_second'] / 1e6:.3f} M | "
            f"{r['ns_per_particle_step']:.0f} | {r['peak_rss_bytes'] / 2**20:.0f} | {r['bytes_per_particle']:.0f} "
            f"| {r['checkpoint_s']:.2f} |"
        )
    big = [r for r in rows if r["threads"] == 1]
    if len(big) >= 2:
        a, b = big[-2], big[-1]
        marginal = (b["peak_rss_bytes"] - a["peak_rss_bytes"]) / (b["n"] - a["n"])
        lines += ["", f"Marginal memory from N = {a['n']} to {b['n']}: {marginal:.0f} bytes/particle."]
    with open(os.path.join(ROOT, "bench", "SCALING.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(OUT, "scaling.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
