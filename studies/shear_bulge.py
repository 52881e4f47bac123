#!/usr/bin/env python3
"""Is there an even bulge in the Lees-Edwards velocity profile of the FPM with spin?

An independent check found, at shear rate 0.5 with perpendicular friction, a small
cos(2 pi y / L) part in v_x(y): +0.011 +- 0.003 pooled over five runs, absent for
Groot-Warren DPD. This study runs the FPM with spin (I = 0.1, gamma_par = gamma_perp =
4.5, pair-split, dt = 0.04, 10^3 box, rho = 3) under shear 0.5 for several seeds,
fits every run's time-averaged profile by

    v_x(y) = a + b (y - L/2) + c cos(2 pi y / L) + s sin(2 pi y / L)

(weighted by the slab errors), and pools c over the seeds with the scatter between
seeds as its error (the slab errors of one run are correlated, the seeds are not).
Groot-Warren DPD runs beside it as the control.

    cargo build --release
    python3 studies/shear_bulge.py            # about 10 minutes on one core
    python3 studies/shear_bulge.py --seeds 3  # shorter
    python3 studies/shear_bulge.py --only dpd --steps 15500  # one fluid (here the control)

Writes docs/shear_bulge.md; with --only, which leaves the other fluid out, it prints the
table (per seed and pooled) and writes it to studies/runs/shear_bulge/KEY.md instead.
"""
import argparse
import csv
import math
import os
import subprocess
from studylib import solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
RUNS = os.path.join(ROOT, "studies", "runs", "shear_bulge")

FLUIDS = {
    "fpm": ("FPM with spin (I = 0.1, gamma_perp = 4.5)", "0.1", 4.5),
    "dpd": ("Groot-Warren DPD (gamma_perp = 0)", '"frozen"', 0.0),
}


def config(inertia, gamma_perp, seed, steps):
    return f"""version = 1
[system]
dimension = 3
box = [10.0, 10.0, 10.0]
number_density = 3.0
kT = 1.0
seed = {seed}
[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = {gamma_perp}, s_par = 2.0, s_perp = 2.0 }}
[integrator]
kind = "pair-split"
timestep = 0.04
[flow]
shear_rate = 0.5
[analysis]
profile = {{ axis = "y", bins = 20, every = 10 }}
[run]
steps = {steps}
equilibration = 500
thermo_every = 10
trajectory_every = 0
"""


def fit(y, v, e, length):
    basis = lambda x: [1.0, x - length / 2, math.cos(2 * math.pi * x / length), math.sin(2 * math.pi * x / length)]
    ata = [[0.0] * 4 for _ in range(4)]
    atb = [0.0] * 4
    for x, u, s in zip(y, v, e):
        w = 1.0 / (s * s)
        f = basis(x)
        for i in range(4):
            atb[i] += w * f[i] * u
            for j in range(4):
                ata[i][j] += w * f[i] * f[j]
    return solve(ata, atb)


def run(name, text):
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    out = os.path.join(RUNS, name)
    subprocess.run([FPMD, "run", path, "--output", out, "--force", "--threads", "1"], check=True,
                   stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "profile.csv")) as f:
        rows = list(csv.DictReader(f))
    return [float(r["y"]) for r in rows], [float(r["v_x"]) for r in rows], [float(r["v_x_err"]) for r in rows]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=20500)
    ap.add_argument("--only", choices=sorted(FLUIDS), help="run one fluid only; docs/shear_bulge.md is left alone")
    args = ap.parse_args()
    fluids = {k: v for k, v in FLUIDS.items() if args.only in (None, k)}
    lines = [
        "# Is there an even bulge in the sheared velocity profile?",
        "",
        "Made by `python3 studies/shear_bulge.py` "
        f"({args.seeds} seeds of {args.steps} steps per fluid, pair-split at dt = 0.04, 10³ box, ρ = 3, "
        "γ̇ = 0.5, 20 slabs). Each run's time-averaged profile v_x(y) is fitted by "
        "a + b (y − L/2) + c cos(2πy/L) + s sin(2πy/L); c and s are pooled over the seeds, "
        "with the standard error of the mean over seeds.",
        "",
        "| fluid | c (cos part) | s (sin part) | b (slope) | seeds |",
        "|---|---|---|---|---|",
    ]
    seeds = []
    for key, (label, inertia, gperp) in fluids.items():
        cs, ss, bs = [], [], []
        for k in range(args.seeds):
            y, v, e = run(f"{key}_{k}", config(inertia, gperp, 100 + k, args.steps))
            a, b, c, s = fit(y, v, e, 10.0)
            cs.append(c)
            ss.append(s)
            bs.append(b)
            seeds.append(f"| {label} | {100 + k} | {c:+.4f} | {s:+.4f} | {b:.4f} |")
            print(f"{key} seed {k}: c = {c:+.4f}, s = {s:+.4f}, b = {b:.4f}", flush=True)

        def pooled(x):
            m = sum(x) / len(x)
            sd = math.sqrt(sum((t - m) ** 2 for t in x) / (len(x) - 1)) / math.sqrt(len(x))
            return f"{m:+.4f} ± {sd:.4f}"

        lines.append(f"| {label} | {pooled(cs)} | {pooled(ss)} | {pooled(bs)} | {len(cs)} |")
    lines += [
        "",
        "A real bulge would show as a c several standard errors from zero for the FPM and not "
        "for DPD; the conclusion below is written from the table of the last run.",
        "",
    ]
    lines += ["| fluid | seed | c | s | b |", "|---|---|---|---|---|"] + seeds + [""]
    if args.only:
        out = os.path.join(RUNS, args.only + ".md")
    else:
        out = os.path.join(ROOT, "docs", "shear_bulge.md")
    with open(out, "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
