#!/usr/bin/env python3
"""The cost of splitting a run between MPI ranks, measured against the model of
docs/parallel.md.

Runs Groot–Warren DPD (ρ = 3, a = 25, γ = 4.5, kT = 1, dt = 0.04) in cubic boxes of
N = 3000 … 192 000 particles on one process (one thread) and on 2 MPI ranks (one thread
each, `mpirun.mpich -np 2`), and from each run's summary.json takes the wall time per
step and rank 0's communication figures: exchanges (collectives and point-to-point rounds), bytes sent and
seconds inside them (waiting for the other rank included). It prints, per
size, the speed-up of 2 ranks over 1, the communication share of a step, and the bytes
per step next to the model's prediction, and writes the table to bench/MPI_SCALING.md.

Usage: python3 bench/mpi_scaling.py [--fpmd PATH] [--sizes 3000,24000,...] [--repeats K]

Without --fpmd it builds the command with the `mpi` feature
(`MPICC=mpicc.mpich cargo build --release -p fpmd --features mpi`) and copies it to
bench/.bin/fpmd-mpi-scaling, so that later builds cannot change it. Needs MPICH
(Debian: libmpich-dev mpich libclang-dev). Run it on a quiet machine: two ranks on a
two-core machine leave nothing for other work.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "bench" / "results" / "mpi_scaling"

CONFIG = """version = 1
[system]
dimension = 3
box = [{L}, {L}, {L}]
number_density = 3.0
kT = 1.0
seed = 1
[[types]]
name = "fluid"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 0.0, s_par = 2.0 }}
[integrator]
kind = "dpd-vv"
timestep = 0.04
lambda = 0.5
[run]
steps = {steps}
equilibration = 0
thermo_every = {steps}
trajectory_every = 0
checkpoint_every = {steps}
"""

# Doubles per ghost record (tag, type, 3 image counters, position, velocity, spin,
# force, torque; 3D) and per colour-exchange item (force and torque).
GHOST_DOUBLES = 5 + 3 * 3 + 2 * 3
EXCHANGE_DOUBLES = 3 + 3


def build() -> Path:
    env = dict(os.environ, MPICC="mpicc.mpich")
    subprocess.run(["cargo", "build", "--release", "-p", "fpmd", "--features", "mpi"], cwd=ROOT, env=env, check=True)
    dest = ROOT / "bench" / ".bin" / "fpmd-mpi-scaling"
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(ROOT / "target" / "release" / "fpmd", dest)
    return dest


def run(fpmd: Path, n: int, ranks: int) -> dict:
    edge = round((n / 3.0) ** (1.0 / 3.0))
    n = 3 * edge**3
    # About 3·10^7 particle-steps per run, at least 40 steps.
    steps = max(40, int(3e7 / n))
    d = WORK / f"n{n}_r{ranks}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "config.toml").write_text(CONFIG.format(L=float(edge), steps=steps))
    cmd = [str(fpmd), "run", "config.toml", "--output", "out", "--force", "--threads", "1"]
    if ranks > 1:
        cmd = ["mpirun.mpich", "-np", str(ranks)] + cmd
    subprocess.run(cmd, cwd=d, check=True, stdout=subprocess.DEVNULL)
    s = json.loads((d / "out" / "summary.json").read_text())
    perf = s["performance"]
    comm = perf.get("communication", {})
    wall = perf["wall_time_s"]
    return {
        "n": n,
        "edge": edge,
        "ranks": ranks,
        "steps": steps,
        "wall_per_step_ms": 1e3 * wall / steps,
        "rate": perf["particle_steps_per_second"],
        "comm_s_per_step_ms": 1e3 * comm.get("seconds", 0.0) / steps,
        "bytes_per_step": comm.get("bytes_sent", 0) / steps,
        "exchanges_per_step": comm.get("exchanges", 0) / steps,
    }


def model_bytes(edge: int, ranks: int) -> float:
    """Bytes rank 0 sends per step in a slab split along x (docs/parallel.md): the ghost
    layer of one face (edge² cells of ρ·(L/edge)³ = 3 particles) once as records, then
    the force and torque of each ghost forward and back in the 4 colours that touch its
    face cell."""
    if ranks == 1:
        return 0.0
    ghosts = 3.0 * edge * edge
    return 8.0 * ghosts * (GHOST_DOUBLES + 2 * 4 * EXCHANGE_DOUBLES)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fpmd", type=Path, help="an fpmd binary built with --features mpi")
    ap.add_argument("--sizes", default="3000,24000,81000,192000")
    ap.add_argument("--repeats", type=int, default=2, help="runs per point; the fastest counts")
    args = ap.parse_args()
    if shutil.which("mpirun.mpich") is None:
        sys.exit("error: mpirun.mpich not found (Debian: apt-get install mpich libmpich-dev libclang-dev)")
    fpmd = args.fpmd.resolve() if args.fpmd else build()
    rows = []
    for n in [int(x) for x in args.sizes.split(",")]:
        best = {}
        for ranks in (1, 2):
            runs = [run(fpmd, n, ranks) for _ in range(args.repeats)]
            best[ranks] = min(runs, key=lambda r: r["wall_per_step_ms"])
        one, two = best[1], best[2]
        rows.append(
            {
                **two,
                "one_rank_rate": one["rate"],
                "speedup": two["rate"] / one["rate"],
                "comm_share": two["comm_s_per_step_ms"] / two["wall_per_step_ms"],
                "model_bytes_per_step": model_bytes(two["edge"], 2),
            }
        )
        r = rows[-1]
        print(
            f"N = {r['n']:>7}: 1 rank {r['one_rank_rate'] / 1e6:.3f} M/s, 2 ranks {r['rate'] / 1e6:.3f} M/s "
            f"(×{r['speedup']:.2f}); exchange {100 * r['comm_share']:.1f}% of a step; "
            f"{r['bytes_per_step'] / 1e3:.0f} kB/step (model {r['model_bytes_per_step'] / 1e3:.0f}); "
            f"{r['exchanges_per_step']:.1f} exchanges/step",
            flush=True,
        )
    lines = [
        "# MPI scaling on this machine",
        "",
        "Generated by `python3 bench/mpi_scaling.py` (see its docstring; the model is in",
        "[docs/parallel.md](../docs/parallel.md)). Groot–Warren DPD, dt = 0.04, 1 thread per",
        "rank, 2 ranks split along x (`mpirun.mpich -np 2`); best of "
        f"{args.repeats} runs per point. \"Exchange\" is rank 0's time inside the exchanges",
        "(waiting for the other rank included) over the wall time of a step; bytes are what",
        "rank 0 sends per step, against the model's ghost layer plus colour exchange.",
        "",
        "| N | particles per rank | 1 rank (M particle-steps/s) | 2 ranks | speed-up | exchange share | kB sent per step | model kB | exchanges per step |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['n'] // 2} | {r['one_rank_rate'] / 1e6:.3f} | {r['rate'] / 1e6:.3f} | "
            f"{r['speedup']:.2f} | {100 * r['comm_share']:.1f}% | {r['bytes_per_step'] / 1e3:.0f} | "
            f"{r['model_bytes_per_step'] / 1e3:.0f} | {r['exchanges_per_step']:.1f} |"
        )
    (ROOT / "bench" / "MPI_SCALING.md").write_text("\n".join(lines) + "\n")
    (WORK / "latest.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {ROOT / 'bench' / 'MPI_SCALING.md'}")


if __name__ == "__main__":
    main()
