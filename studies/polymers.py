#!/usr/bin/env python3
"""Bonded chains in fpmd: the exact statics of a phantom chain, and the cost of bonds (issue 33).

1. Phantom chains: beads with no conservative pair force (a = 0) but the DPD friction
   and noise of every pair (gamma = 4.5, kT = 1, rho = 3, r_c = 1, s = 2), joined into
   linear chains of N beads by harmonic springs of rest length 0, V = (k/2) b^2, k = 3.
   Their statics are exact whatever the dynamics: the bond vectors are independent
   Gaussians, so
       <b^2> = D kT / k,   <R_ee^2> = (N - 1) <b^2>,   <R_g^2> = <b^2> (N^2 - 1) / (6 N).
   Melts of 640 beads (N = 10: 64 chains, N = 40: 16 chains) in 3D (box 6^3, rho = 2.96)
   and 2D (box 14.6^2, rho = 3.0), with both integrators at dt = 0.005, measured by
   fpmd's analysis.polymer (every 0.5 time units, block-averaged errors). Each value is
   tested against the exact one within 4 standard errors.
2. The cost of bonds: the Groot-Warren polymer solution of examples/polymer_solution.toml
   (1536 particles, 20 chains of 10 beads) against the same fluid without bonds, on one
   thread: particle-steps per second from summary.json (the machine is shared, so the
   ratio of the two runs, made one after the other, is what is reported).

Writes docs/polymers.md, docs/polymers.json and copies one bond-length histogram plot to
docs/polymers_bonds.png. `--quick` runs 4x shorter (a smoke test; the doc says so).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
RUNS = os.path.join(ROOT, "studies", "runs", "polymers")

K, KT, DT = 3.0, 1.0, 0.005
BEADS = 640


def phantom_config(d, n, integrator, steps, seed):
    box = "[6.0, 6.0, 6.0]" if d == 3 else "[14.6, 14.6]"
    ig = 'kind = "dpd-vv"\nlambda = 0.5' if integrator == "dpd-vv" else 'kind = "pair-split"'
    return f"""version = 1
[system]
dimension = {d}
box = {box}
particles = {BEADS}
kT = {KT}
seed = {seed}
[[types]]
name = "bead"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["bead", "bead"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 0.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 0.0, s_par = 2.0 }}
[[bond_types]]
name = "spring"
style = "harmonic"
k = {K}
[[chains]]
count = {BEADS // n}
length = {n}
type = "bead"
[analysis.polymer]
every = {int(round(0.5 / DT))}
bins = 80
[integrator]
{ig}
timestep = {DT}
[run]
steps = {steps}
equilibration = {steps // 10}
thermo_every = 1000
"""


def run(name, text, threads=1):
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    out = os.path.join(RUNS, name)
    subprocess.run([FPMD, "run", path, "--output", out, "--force", "--threads", str(threads)], check=True,
                   stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "summary.json")) as f:
        return out, json.load(f)


def exact(d, n):
    b2 = d * KT / K
    return {"bond_length_squared": b2, "end_to_end_squared": (n - 1) * b2,
            "gyration_radius_squared": b2 * (n * n - 1) / (6 * n)}


def phantom(args):
    jobs = []
    for d in (3, 2):
        for n in (10, 40):
            for integrator in ("dpd-vv", "pair-split"):
                # Longer runs for longer chains: the end-to-end vector relaxes as N^2.
                steps = (60_000 if n == 10 else 240_000) // (4 if args.quick else 1)
                seed = 10 * d + n + (0 if integrator == "dpd-vv" else 1)
                jobs.append((d, n, integrator, steps, seed))

    def one(job):
        d, n, integrator, steps, seed = job
        name = f"phantom_{d}d_n{n}_{integrator}"
        out, s = run(name, phantom_config(d, n, integrator, steps, seed))
        print(f"done {name}", flush=True)
        return job, out, s

    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(one, jobs))
    rows, table = [], []
    for (d, n, integrator, steps, _), out, s in results:
        c = s["analysis"]["polymer"]["chains"][0]
        assert c["length"] == n
        want = exact(d, n)
        row = {"dimension": d, "N": n, "integrator": integrator, "steps": steps, "dt": DT,
               "kinetic_temperature": s["statistics"]["temperature"]["mean"]}
        cells = []
        for key, label in (("bond_length_squared", "⟨b²⟩"), ("end_to_end_squared", "⟨R_ee²⟩"),
                           ("gyration_radius_squared", "⟨R_g²⟩")):
            m, e = c[key]["mean"], c[key]["stderr"]
            z = (m - want[key]) / e
            row[key] = {"mean": m, "stderr": e, "exact": want[key], "z": z, "within_4se": abs(z) < 4}
            cells.append(f"{m:.4f} ± {e:.4f} ({want[key]:.4f}, {z:+.1f}σ)")
        rows.append(row)
        table.append(f"| {d}D | {n} | {integrator} | {steps} | " + " | ".join(cells) + " |")
        if d == 3 and n == 10 and integrator == "pair-split":
            shutil.copy(os.path.join(out, "polymer_bonds.png"), os.path.join(ROOT, "docs", "polymers_bonds.png"))
    return rows, table


def cost(args):
    with open(os.path.join(ROOT, "examples", "polymer_solution.toml")) as f:
        text = f.read()
    steps = 500 if args.quick else 2000
    text = text.replace("steps = 5000", f"steps = {steps}").replace("equilibration = 1000", "equilibration = 0")
    text = text.replace("trajectory_every = 1000", "trajectory_every = 0")
    polymer = text
    # The same fluid and particles without bonds (and without their measurement).
    plain = text.split("[[bond_types]]")[0] + "[integrator]" + text.split("[integrator]")[1]
    out = {}
    for name, t in (("with_bonds", polymer), ("without_bonds", plain), ("with_bonds_again", polymer)):
        _, s = run("cost_" + name, t)
        out[name] = s["performance"]["particle_steps_per_second"]
    with_bonds = 0.5 * (out["with_bonds"] + out["with_bonds_again"])
    out["steps"] = steps
    out["cost_ratio"] = out["without_bonds"] / with_bonds
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="4x shorter runs (a smoke test)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each (default 2)")
    args = ap.parse_args()
    rows, table = phantom(args)
    c = cost(args)
    passed = sum(r[k]["within_4se"] for r in rows for k in ("bond_length_squared", "end_to_end_squared",
                                                            "gyration_radius_squared"))
    with open(os.path.join(ROOT, "docs", "polymers.json"), "w") as f:
        json.dump({"phantom": rows, "cost": c, "quick": args.quick}, f, indent=1)
    lines = [
        "# Bonded chains: checks of the physics",
        "",
        "Made by `python3 studies/polymers.py`" + (" --quick (4x shorter runs)" if args.quick else "")
        + "; the numbers are in [polymers.json](polymers.json). The bonds and their configuration are",
        "described in [configuration.md](configuration.md#polymers).",
        "",
        "## Exact statics of a phantom chain",
        "",
        f"Beads with no conservative pair force (a = 0) but the DPD friction and noise of every pair "
        f"(γ = 4.5, s = 2, r_c = 1, kT = {KT}), joined into linear chains of N beads by harmonic springs "
        f"of rest length 0 and k = {K}: a melt of {BEADS} beads (3D: box 6³; 2D: box 14.6²). The bond vectors "
        "are independent Gaussians whatever the dynamics, so ⟨b²⟩ = D kT/k, ⟨R_ee²⟩ = (N − 1)⟨b²⟩ and "
        f"⟨R_g²⟩ = ⟨b²⟩(N² − 1)/(6N) exactly. Both integrators at dt = {DT}, the first tenth of each run "
        "discarded, `analysis.polymer` sampling every 0.5 time units, errors from block averages. "
        "Each cell: measured ± standard error (exact, deviation in standard errors).",
        "",
        "| D | N | integrator | steps | ⟨b²⟩ | ⟨R_ee²⟩ | ⟨R_g²⟩ |",
        "|---|---|---|---|---|---|---|",
        *table,
        "",
        f"{passed} of {3 * len(rows)} values are within 4 standard errors of the exact ones.",
        "The bond-length distribution of the 3D, N = 10, pair-split run (`polymer_bonds.png`):",
        "",
        "![bond lengths](polymers_bonds.png)",
        "",
        "## The cost of bonds",
        "",
        f"examples/polymer_solution.toml (1536 particles, 200 of them in 20 chains of 10), {c['steps']} steps "
        "on one thread, against the same fluid without [[bond_types]] and [[chains]]: "
        f"{c['with_bonds']:.3g} and {c['with_bonds_again']:.3g} particle-steps/s with bonds (run before and "
        f"after), {c['without_bonds']:.3g} without; the run without bonds is {c['cost_ratio']:.3f} times as fast. "
        "The bonds are evaluated on one thread after the pair loop (an index by tag, then each bond); the "
        "machine was shared while this ran, so the ratio is a rough one.",
        "",
        "## Not done yet",
        "",
        "The excluded-volume exponent ν (R_g ∝ (N − 1)^ν for Groot–Warren beads in solvent, N = 5 to 40) and "
        "the end-to-end relaxation time against N (Rouse or Zimm) are not measured here yet.",
        "",
    ]
    with open(os.path.join(ROOT, "docs", "polymers.md"), "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
