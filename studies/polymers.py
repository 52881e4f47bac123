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
2. Excluded volume and dynamics: Groot-Warren beads (a = 25, k = 4) in solvent, N = 5 to 40:
   nu from R_g^2 ~ (N - 1)^(2 nu), and the end-to-end relaxation time against N.
3. The cost of bonds: the Groot-Warren polymer solution of examples/polymer_solution.toml
   (1536 particles, 20 chains of 10 beads) against the same fluid without bonds, on one
   thread: particle-steps per second from summary.json (the machine is shared, so the
   ratio of the two runs, made one after the other, is what is reported).

Writes docs/polymers.md, docs/polymers.json and copies one bond-length histogram plot to
docs/polymers_bonds.png. `--quick` runs 4x shorter (a smoke test; the doc says so).
Finished runs whose configuration is unchanged are kept in studies/runs/polymers (delete it to run
everything again); the cost runs are always made again.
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


def run(name, text, threads=1, cached=True):
    """Run fpmd on `text` in studies/runs/polymers/NAME; a run whose configuration is
    unchanged and finished is kept (delete the folder to run everything again)."""
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    out = os.path.join(RUNS, name)
    summary = os.path.join(out, "summary.json")
    same = os.path.exists(path) and open(path).read() == text
    if not (cached and same and os.path.exists(summary)):
        with open(path, "w") as f:
            f.write(text)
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
        kin = s["statistics"]["temperature"]
        table.append(f"| {d}D | {n} | {integrator} | {steps} | " + " | ".join(cells)
                     + f" | {kin['mean']:.4f} ± {kin['stderr']:.4f} |")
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
        _, s = run("cost_" + name, t, cached=False)
        out[name] = s["performance"]["particle_steps_per_second"]
    with_bonds = 0.5 * (out["with_bonds"] + out["with_bonds_again"])
    out["steps"] = steps
    out["cost_ratio"] = out["without_bonds"] / with_bonds
    return out


def excluded_volume_config(n, steps, seed):
    """Groot-Warren beads (a = 25, k = 4, r0 = 0) in their own solvent, 200 beads in a
    10^3 box at rho = 3; pair-split at dt = 0.04."""
    pair = ('conservative = { kind = "dpd", a = 25.0 }\n'
            'dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0, s_par = 2.0 }')
    pairs = "".join(f'[[pairs]]\ntypes = ["{a}", "{b}"]\ncutoff = 1.0\n{pair}\n'
                    for a, b in (("solvent", "solvent"), ("solvent", "bead"), ("bead", "bead")))
    return f"""version = 1
[system]
dimension = 3
box = [10.0, 10.0, 10.0]
number_density = 3.0
kT = 1.0
seed = {seed}
[[types]]
name = "solvent"
mass = 1.0
inertia = "frozen"
[[types]]
name = "bead"
mass = 1.0
inertia = "frozen"
count = 200
{pairs}[[bond_types]]
name = "spring"
style = "harmonic"
k = 4.0
[[chains]]
count = {200 // n}
length = {n}
type = "bead"
[analysis.polymer]
every = 25
bins = 60
max_lag = {EV_LAG}
[integrator]
kind = "pair-split"
timestep = 0.04
[run]
steps = {steps}
equilibration = {steps // 10}
thermo_every = 1000
"""


EV_LAG = 150


def pm(e, digits=2):
    """mean ± stderr, or n/a where fpmd gave none (a decay that never falls to 0.1)."""
    if e["mean"] is None or e["stderr"] is None:
        return "n/a"
    return f"{e['mean']:.{digits}f} ± {e['stderr']:.{digits}f}"


def fit_line(x, y, e):
    """Weighted least squares y = a + b x; b and its standard error."""
    w = [1 / (v * v) for v in e]
    sw, sx, sy = sum(w), sum(wi * xi for wi, xi in zip(w, x)), sum(wi * yi for wi, yi in zip(w, y))
    sxx = sum(wi * xi * xi for wi, xi in zip(w, x))
    sxy = sum(wi * xi * yi for wi, xi, yi in zip(w, x, y))
    det = sw * sxx - sx * sx
    b = (sw * sxy - sx * sy) / det
    return b, math.sqrt(sw / det)


def excluded_volume(args):
    lengths = (5, 10, 20, 40)
    jobs = [(n, (20_000 if n <= 10 else 40_000) // (4 if args.quick else 1), 500 + n) for n in lengths]

    def one(job):
        n, steps, seed = job
        name = f"ev_n{n}"
        _, s = run(name, excluded_volume_config(n, steps, seed))
        print(f"done {name}", flush=True)
        return job, s

    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(one, jobs))
    rows = []
    for (n, steps, _), s in results:
        c = s["analysis"]["polymer"]["chains"][0]
        rows.append({"N": n, "chains": c["chains"], "steps": steps, "rg2": c["gyration_radius_squared"],
                     "ree2": c["end_to_end_squared"], "b2": c["bond_length_squared"],
                     "tau": c["end_to_end_fitted_decay_time"], "tau_integral": c["end_to_end_decay_time"]})
    x = [math.log(r["N"] - 1) for r in rows]
    nu2, nu2_err = fit_line(x, [math.log(r["rg2"]["mean"]) for r in rows],
                            [r["rg2"]["stderr"] / r["rg2"]["mean"] for r in rows])
    nue2, nue2_err = fit_line(x, [math.log(r["ree2"]["mean"]) for r in rows],
                              [r["ree2"]["stderr"] / r["ree2"]["mean"] for r in rows])
    ok = [r for r in rows if r["tau"]["mean"] and r["tau"]["stderr"] and r["tau"]["mean"] > 0]
    z, z_err = (fit_line([math.log(r["N"]) for r in ok], [math.log(r["tau"]["mean"]) for r in ok],
                         [r["tau"]["stderr"] / r["tau"]["mean"] for r in ok]) if len(ok) >= 2 else (float("nan"),) * 2)
    return {"rows": rows, "nu_rg": nu2 / 2, "nu_rg_err": nu2_err / 2, "nu_ree": nue2 / 2,
            "nu_ree_err": nue2_err / 2, "tau_exponent": z, "tau_exponent_err": z_err}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="4x shorter runs (a smoke test)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each (default 2)")
    ap.add_argument("--excluded-volume", action="store_true",
                    help="also part 2 (four runs of 3000 particles, 20 000 to 40 000 steps: long on a shared machine)")
    args = ap.parse_args()
    rows, table = phantom(args)
    ev = excluded_volume(args) if args.excluded_volume else None
    c = cost(args)
    passed = sum(r[k]["within_4se"] for r in rows for k in ("bond_length_squared", "end_to_end_squared",
                                                            "gyration_radius_squared"))
    with open(os.path.join(ROOT, "docs", "polymers.json"), "w") as f:
        json.dump({"phantom": rows, "excluded_volume": ev, "cost": c, "quick": args.quick}, f, indent=1)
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
        "| D | N | integrator | steps | ⟨b²⟩ | ⟨R_ee²⟩ | ⟨R_g²⟩ | kinetic kT |",
        "|---|---|---|---|---|---|---|---|",
        *table,
        "",
        f"{passed} of {3 * len(rows)} values are within 4 standard errors of the exact ones"
        + (": beyond are " + ", ".join(f"{k} of {r['dimension']}D N = {r['N']} {r['integrator']} ({r[k]['z']:+.1f}σ)"
                                     for r in rows for k in ("bond_length_squared", "end_to_end_squared",
                                                             "gyration_radius_squared") if not r[k]["within_4se"])
           if passed < 3 * len(rows) else "") + ". "
        f"The largest deviation of pair-split is {max(abs(r[k]['z']) for r in rows if r['integrator'] == 'pair-split' for k in ('bond_length_squared', 'end_to_end_squared', 'gyration_radius_squared')):.1f}σ. "
        "⟨b²⟩ = D kT_conf/k measures the configurational temperature, which a step of dpd-vv does not keep "
        "exactly: its ⟨b²⟩ lies " + ", ".join(f"{100 * (r['bond_length_squared']['mean'] / r['bond_length_squared']['exact'] - 1):+.2f} %"
                                            for r in rows if r["integrator"] == "dpd-vv")
        + " from D kT/k (3D N = 10, 40, 2D N = 10, 40), the integrator's own error at this dt "
        "([integrators.md](integrators.md); the long-tier test of crates/fpmd-core/tests/bonds.rs runs dpd-vv at "
        "dt = 0.0025 for this reason), not the bonds'. The kinetic temperature, sampled every 1000 steps only, "
        "is too noisy to show it.",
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
    ]
    if ev is None:
        ev_lines = [
            "## Excluded volume and dynamics: not measured yet",
            "",
            "`--excluded-volume` adds Groot–Warren beads (a = 25, k = 4) in their own solvent, N = 5 to 40: ν from "
            "⟨R_g²⟩ ∝ (N − 1)^(2ν) against the self-avoiding walk, and the end-to-end relaxation time against N "
            "(Rouse or Zimm). Its runs did not fit the time of the first version of this page, which was made "
            "without them.",
            "",
        ]
    else:
        ev_lines = [
        "## Excluded volume and dynamics in a good solvent",
        "",
        "Groot–Warren beads (a = 25 with each other and with the solvent, k = 4, r0 = 0, as in Groot & Warren, "
        "J. Chem. Phys. 107, 4423 (1997)) in their own solvent at ρ = 3, kT = 1, γ = 4.5: 200 beads in chains of "
        "N = 5 to 40 among 3000 particles (box 10³), pair-split at dt = 0.04, sampled every 1 time unit, the "
        f"end-to-end autocorrelation to {EV_LAG} time units. τ_ee is the exponential fitted to "
        "⟨R_ee(0)·R_ee(t)⟩/⟨R_ee²⟩ (fpmd's fit down to 0.1).",
        "",
        "| N | chains | steps | ⟨b²⟩ | ⟨R_g²⟩ | ⟨R_ee²⟩ | ⟨R_ee²⟩/⟨R_g²⟩ | τ_ee |",
        "|---|---|---|---|---|---|---|---|",
        *[f"| {r['N']} | {r['chains']} | {r['steps']} | {r['b2']['mean']:.4f} ± {r['b2']['stderr']:.4f} | "
          f"{r['rg2']['mean']:.3f} ± {r['rg2']['stderr']:.3f} | {r['ree2']['mean']:.2f} ± {r['ree2']['stderr']:.2f} | "
          f"{r['ree2']['mean'] / r['rg2']['mean']:.2f} | {pm(r['tau'])} |"
          for r in ev["rows"]],
        "",
        f"A weighted straight-line fit of ln⟨R_g²⟩ against ln(N − 1) gives ν = {ev['nu_rg']:.3f} ± "
        f"{ev['nu_rg_err']:.3f} (from ⟨R_ee²⟩: {ev['nu_ree']:.3f} ± {ev['nu_ree_err']:.3f}); the self-avoiding "
        "walk has ν = 0.5876 (Clisby, Phys. Rev. Lett. 104, 055702 (2010)), a phantom chain 1/2. The errors "
        "are statistical only (the fit's χ² is not used to scale them).",
        "",
        f"The end-to-end relaxation time grows as N^{ev['tau_exponent']:.2f} ± {ev['tau_exponent_err']:.2f} "
        "(fit of ln τ_ee against ln N). With the ν above, Rouse dynamics (no hydrodynamic interaction) "
        f"predicts τ ∝ N^(1+2ν) = N^{1 + 2 * ev['nu_rg']:.2f}, Zimm dynamics (hydrodynamics, dilute) "
        f"τ ∝ N^(3ν) = N^{3 * ev['nu_rg']:.2f}. 200 beads in 1000 volume units may overlap for the longer "
        "chains, and the box (10) is not much larger than they are: the exponent is that of this set-up.",
        "",
        ]
    cost_at = lines.index("## The cost of bonds")
    lines[cost_at:cost_at] = ev_lines
    with open(os.path.join(ROOT, "docs", "polymers.md"), "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
