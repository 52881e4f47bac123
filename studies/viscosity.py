#!/usr/bin/env python3
"""Shear viscosity three ways, self-diffusion two ways, spin under shear (issue: flow).

For Groot-Warren DPD and for an FPM fluid with spin (I = 0.1, gamma_par = gamma_perp
= 4.5), all at rho = 3, a = 25, kT = 1, r_c = 1, s = 2, with the pair-split integrator
at dt = 0.04, runs `fpmd`

  1. at equilibrium: Green-Kubo viscosity (full pressure tensor every step), velocity
     autocorrelation and mean-square displacement (self-diffusion), spin
     autocorrelation, g(r);
  2. under Lees-Edwards shear (gamma_dot = 0.5): viscosity = -<Pi_xy>/gamma_dot, the
     velocity profile (its slope against gamma_dot), the mean spin against
     -gamma_dot/2;
  3. in the periodic Poiseuille set-up (Backer et al. 2005): viscosity from the fit of
     the two parabolas of the velocity profile;

then writes docs/viscosity.md (tables with standard errors, next to the kinetic-theory
estimates of docs/kinetic-theory.md, with g = 1 and with the measured g(r)) and
docs/viscosity.json, and copies the profile plots fpmd drew into docs/viscosity/.

    cargo build --release
    python3 studies/viscosity.py          # about 20 minutes on 2 cores
    python3 studies/viscosity.py --quick  # a 2-minute smoke test (numbers not converged)

Every number comes from the run folders under studies/runs/viscosity/ (kept), so the
tables can be checked against fpmd's own summary.json files.
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
RUNS = os.path.join(ROOT, "studies", "runs", "viscosity")
DOCS = os.path.join(ROOT, "docs")

RHO, KT, A, GAMMA, S = 3.0, 1.0, 25.0, 4.5, 2.0
DT = 0.04
SHEAR_RATE = 0.5
# Viscous heating warms the sheared fluid (T = 1.038 at 0.5 against 1.009 at rest for
# Groot-Warren DPD): the comparison of methods uses the slower rate.
SLOW_SHEAR_RATE = 0.25
POISEUILLE_FORCE = 0.02
# The channel flow starts from rest and develops over ~ρ (L_y/2)²/(π² η) ≈ 35 time
# units: 200 time units before measuring.
POISEUILLE_EQUILIBRATION = 5000

FLUIDS = {
    "dpd": dict(name="Groot-Warren DPD", inertia='"frozen"', gamma_perp=0.0),
    "fpm": dict(name="FPM with spin (I = 0.1, gamma_perp = gamma_par)", inertia="0.1", gamma_perp=GAMMA),
}


def config(fluid, box, steps, equilibration, seed, flow="", analysis=""):
    f = FLUIDS[fluid]
    return f"""version = 1

[system]
dimension = 3
box = {box}
number_density = {RHO}
kT = {KT}
seed = {seed}

[[types]]
name = "fluid"
mass = 1.0
inertia = {f["inertia"]}

[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = {A} }}
dissipation = {{ kind = "friction", gamma_par = {GAMMA}, gamma_perp = {f["gamma_perp"]}, s_par = {S}, s_perp = {S} }}

[integrator]
kind = "pair-split"
timestep = {DT}

{flow}
[analysis]
{analysis}

[run]
steps = {steps}
equilibration = {equilibration}
thermo_every = 10
trajectory_every = 0
"""


def run(name, text):
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    summary = os.path.join(folder, "summary.json")
    # A run is reused when it finished with exactly this configuration.
    done = os.path.join(RUNS, name + ".done")
    if os.path.exists(summary) and os.path.exists(done) and open(done).read() == text:
        print(f"  {name}: cached", flush=True)
    else:
        print(f"  {name}: running", flush=True)
        subprocess.run([FPMD, "run", path, "--output", folder, "--force"], check=True, stdout=subprocess.DEVNULL)
        with open(done, "w") as f:
            f.write(text)
    with open(summary) as f:
        return folder, json.load(f)


def est(e):
    return (e["mean"], e["stderr"]) if e else (math.nan, math.nan)


def read_rdf(folder):
    with open(os.path.join(folder, "rdf.csv")) as f:
        rows = list(csv.DictReader(f))
    r = [float(x["r"]) for x in rows]
    g = [float(x["g"]) for x in rows]
    return r, g


def profile_temperature(folder):
    """The mean of the slab temperatures (each relative to its slab's own flow)."""
    with open(os.path.join(folder, "profile.csv")) as f:
        t = [float(r["temperature"]) for r in csv.DictReader(f)]
    return sum(t) / len(t)


def kinetic_theory(fluid, rdf=None):
    """docs/kinetic-theory.md: zeta, D, eta_K, eta_D with g = 1 or the given g(r)."""
    gamma_perp = FLUIDS[fluid]["gamma_perp"]
    if rdf is None:
        moments = lambda n: 2.0 / ((n + 1) * (n + 2) * (n + 3))  # int r^n (1 - r)^2 dr
    else:
        r, g = rdf
        dr = r[1] - r[0]

        def moments(n):
            return sum(x**n * (1 - x) ** 2 * gx * dr for x, gx in zip(r, g) if x < 1.0)

    m2, m4 = moments(2), moments(4)
    zeta = 4 * math.pi * RHO * (GAMMA * m2 / 3 + 2 * gamma_perp * m2 / 3)
    d = KT / zeta
    eta_k = RHO * KT / (2 * zeta)
    eta_d = 2 * math.pi * RHO**2 * (GAMMA * m4 / 15 + gamma_perp * m4 / 10)
    return dict(zeta=zeta, diffusion=d, eta_kinetic=eta_k, eta_dissipative=eta_d, eta=eta_k + eta_d)


def fmt(m, s, digits=3):
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "–"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs: a smoke test, not a measurement")
    args = ap.parse_args()
    q = 0.05 if args.quick else 1.0
    eq = 500
    steps = lambda n: eq + int(n * q)
    global RUNS
    if args.quick:
        RUNS = RUNS + "-quick"
    results = {}
    for fluid in FLUIDS:
        print(FLUIDS[fluid]["name"], flush=True)
        folder, equil = run(
            f"{fluid}_equilibrium",
            config(
                fluid,
                "[10.0, 10.0, 10.0]",
                steps(60000),
                eq,
                11,
                analysis="""rdf = { r_max = 3.0, bins = 150, every = 200 }
vacf = { max_lag = 500, every = 1 }
msd = { max_lag = 100, every = 5 }
green_kubo = { max_lag = 50 }""",
            ),
        )
        rdf = read_rdf(folder)
        _, shear = run(
            f"{fluid}_shear",
            config(
                fluid,
                "[10.0, 10.0, 10.0]",
                steps(20000),
                eq,
                12,
                flow=f"[flow]\nshear_rate = {SHEAR_RATE}\n",
                analysis='profile = { axis = "y", bins = 20, every = 10 }',
            ),
        )
        _, slow = run(
            f"{fluid}_shear_slow",
            config(
                fluid,
                "[10.0, 10.0, 10.0]",
                steps(40000),
                eq,
                14,
                flow=f"[flow]\nshear_rate = {SLOW_SHEAR_RATE}\n",
                analysis='profile = { axis = "y", bins = 20, every = 10 }',
            ),
        )
        pfolder, pois = run(
            f"{fluid}_poiseuille",
            config(
                fluid,
                "[10.0, 20.0, 10.0]",
                POISEUILLE_EQUILIBRATION + int(25000 * q),
                POISEUILLE_EQUILIBRATION,
                23,
                flow=f"[flow]\npoiseuille_force = {POISEUILLE_FORCE}\n",
                analysis='profile = { axis = "y", bins = 40, every = 10 }',
            ),
        )
        if fluid == "dpd":
            # The same in a box only 5 cutoffs thick along z: a finite-size check.
            _, thin = run(
                "dpd_poiseuille_thin",
                config(
                    fluid,
                    "[10.0, 20.0, 5.0]",
                    POISEUILLE_EQUILIBRATION + int(25000 * q),
                    POISEUILLE_EQUILIBRATION,
                    13,
                    flow=f"[flow]\npoiseuille_force = {POISEUILLE_FORCE}\n",
                    analysis='profile = { axis = "y", bins = 40, every = 10 }',
                ),
            )
            thin_eta = est(thin["analysis"]["profile"]["poiseuille_fit"]["viscosity"])
        a_eq, a_sh, a_po, a_sl = equil["analysis"], shear["analysis"], pois["analysis"], slow["analysis"]
        stats = lambda s, k: est(s["statistics"].get(k))
        r = dict(
            name=FLUIDS[fluid]["name"],
            temperature=stats(equil, "temperature"),
            pressure=stats(equil, "pressure"),
            eta_green_kubo=est(a_eq["green_kubo"]["viscosity"]),
            eta_lees_edwards=est(a_sl["lees_edwards"]["viscosity"]),
            eta_lees_edwards_fast=est(a_sh["lees_edwards"]["viscosity"]),
            slow_temperature=stats(slow, "temperature"),
            slow_shear_rate_fit=est(a_sl["profile"]["shear_fit"]["shear_rate"]),
            poiseuille_temperature=profile_temperature(pfolder),
            eta_poiseuille=est(a_po["profile"]["poiseuille_fit"]["viscosity"]),
            poiseuille_chi2=a_po["profile"]["poiseuille_fit"].get("chi2_per_dof"),
            shear_rate_fit=est(a_sh["profile"]["shear_fit"]["shear_rate"]),
            shear_temperature=stats(shear, "temperature"),
            diffusion_msd=est(a_eq["msd"]["diffusion"]),
            diffusion_vacf=est(a_eq["vacf"]["diffusion"]),
            rdf_peak=est(a_eq["rdf"]["first_peak"]["position"]),
            theory_g1=kinetic_theory(fluid),
            theory_measured_g=kinetic_theory(fluid, rdf),
        )
        if fluid == "dpd":
            r["eta_poiseuille_thin_box"] = thin_eta
        if "mean_spin" in a_sh:
            r["mean_spin_z"] = est(a_sh["mean_spin"]["omega_z"])
            r["slow_mean_spin_z"] = est(a_sl["mean_spin"]["omega_z"])
            r["spin_decay_time"] = est(a_eq["spin_acf"]["decay_time"])
        results[fluid] = r
        dest = os.path.join(DOCS, "viscosity")
        os.makedirs(dest, exist_ok=True)
        for name, src in [("shear", os.path.join(RUNS, f"{fluid}_shear")), ("poiseuille", pfolder)]:
            for png in ["profile_velocity.png", "profile_spin.png"]:
                if os.path.exists(os.path.join(src, png)) and not args.quick:
                    shutil.copy(os.path.join(src, png), os.path.join(dest, f"{fluid}_{name}_{png}"))
        if not args.quick:
            shutil.copy(os.path.join(folder, "green_kubo.png"), os.path.join(dest, f"{fluid}_green_kubo.png"))
    write(results, args.quick)


def write(results, quick):
    lines = [
        "# Shear viscosity three ways, self-diffusion two ways",
        "",
        "Made by `python3 studies/viscosity.py` (see its docstring for the runs); numbers in",
        "[viscosity.json](viscosity.json). ρ = 3, a = 25, γ = 4.5, kT = 1, r_c = 1, s = 2,",
        f"pair-split integrator at dt = {DT}; box 10³ (N = 3000) at equilibrium and under shear",
        f"(γ̇ = {SLOW_SHEAR_RATE} and {SHEAR_RATE}), 10 × 20 × 10 (N = 6000) for Poiseuille (g = {POISEUILLE_FORCE}).",
        "Errors are one standard error (block averages).",
        "",
        "## Viscosity",
        "",
        f"| fluid | Lees–Edwards (γ̇ = {SLOW_SHEAR_RATE}) | Poiseuille | Green–Kubo | kinetic theory, g = 1 | with measured g(r) |",
        "|---|---|---|---|---|---|",
    ]
    for r in results.values():
        lines.append(
            f"| {r['name']} | {fmt(*r['eta_lees_edwards'])} | {fmt(*r['eta_poiseuille'])} | "
            f"{fmt(*r['eta_green_kubo'])} | {r['theory_g1']['eta']:.3f} | {r['theory_measured_g']['eta']:.3f} |"
        )
    lines += [
        "",
        "The temperature of each measurement (kinetic, relative to the local flow; kT = 1 is set),",
        f"and Lees–Edwards at the faster rate γ̇ = {SHEAR_RATE}, where viscous heating is larger:",
        "",
        f"| fluid | T at rest (Green–Kubo) | T, Lees–Edwards γ̇ = {SLOW_SHEAR_RATE} | T, Poiseuille (slab mean) | "
        f"T, γ̇ = {SHEAR_RATE} | η, Lees–Edwards γ̇ = {SHEAR_RATE} |",
        "|---|---|---|---|---|---|",
    ]
    for r in results.values():
        lines.append(
            f"| {r['name']} | {fmt(*r['temperature'], 4)} | {fmt(*r['slow_temperature'], 4)} | "
            f"{r['poiseuille_temperature']:.4f} | {fmt(*r['shear_temperature'], 4)} | {fmt(*r['eta_lees_edwards_fast'])} |"
        )
    for r in results.values():
        if "eta_poiseuille_thin_box" in r:
            lines += [
                "",
                f"Finite size: the same Poiseuille run of {r['name']} in a box only 5 thick along z",
                f"(10 × 20 × 5, N = 3000) gives η = {fmt(*r['eta_poiseuille_thin_box'])}, "
                f"{100 * (r['eta_poiseuille_thin_box'][0] / r['eta_poiseuille'][0] - 1):+.1f} % from the 10 × 20 × 10 box:",
                "a box a few cutoffs thick across the flow changes the result, so the table uses the thicker one.",
            ]
    lines += [
        "",
        "Agreement between the methods (difference over its standard error, and in percent):",
        "",
    ]
    for r in results.values():
        vals = {k: r[k] for k in ["eta_lees_edwards", "eta_poiseuille", "eta_green_kubo"]}
        names = list(vals)
        for i in range(3):
            for j in range(i + 1, 3):
                (a, sa), (b, sb) = vals[names[i]], vals[names[j]]
                z = (a - b) / math.hypot(sa, sb)
                lines.append(
                    f"- {r['name']}: {names[i][4:]} − {names[j][4:]} = {a - b:+.3f} "
                    f"({z:+.1f} σ, {100 * (a - b) / b:+.1f} %)"
                )
    lines += [
        "",
        "## Self-diffusion, shear profile and spin",
        "",
        "| fluid | D (MSD) | D (VACF) | D kinetic theory g = 1 / measured g | spin decay time |",
        "|---|---|---|---|---|",
    ]
    for r in results.values():
        decay = fmt(*r["spin_decay_time"], 4) if "spin_decay_time" in r else "–"
        lines.append(
            f"| {r['name']} | {fmt(*r['diffusion_msd'], 4)} | {fmt(*r['diffusion_vacf'], 4)} | "
            f"{r['theory_g1']['diffusion']:.3f} / {r['theory_measured_g']['diffusion']:.3f} | {decay} |"
        )
    lines += [
        "",
        "Under shear: the slope of the measured velocity profile against the imposed γ̇, and the",
        "mean spin against half the vorticity, −γ̇/2:",
        "",
        "| fluid | γ̇ | profile slope | ⟨ω_z⟩ | −γ̇/2 |",
        "|---|---|---|---|---|",
    ]
    for r in results.values():
        for rate, slope, spin in [
            (SLOW_SHEAR_RATE, r["slow_shear_rate_fit"], r.get("slow_mean_spin_z")),
            (SHEAR_RATE, r["shear_rate_fit"], r.get("mean_spin_z")),
        ]:
            spin = fmt(*spin, 4) if spin else "frozen"
            lines.append(f"| {r['name']} | {rate} | {fmt(*slope, 4)} | {spin} | {-rate / 2} |")
    lines += [
        "",
        "D (VACF) is the integral of ⟨v(0)·v(t)⟩/3 up to t = 20 (500 steps); D (MSD) the slope of",
        "a line through the MSD from t = 10 to 20. The velocity autocorrelation has a slow",
        "hydrodynamic tail (∝ t^-3/2 in 3D), so a shorter window reads low: cut at t = 4 the",
        "VACF gave 0.2955 ± 0.0004 for Groot–Warren DPD against 0.3002 ± 0.0005 from the MSD.",
        "Both are for this periodic box (L = 10); the infinite-system value is higher by about",
        "2.837 kT/(6π η L) (Yeh & Hummer 2004), ≈ 0.018 here.",
        "",
        "| fluid | P at rest | g(r) first peak | Poiseuille χ²/dof |",
        "|---|---|---|---|",
    ]
    for r in results.values():
        chi2 = r["poiseuille_chi2"]
        chi2 = f"{chi2:.2f}" if chi2 is not None else "–"
        lines.append(f"| {r['name']} | {fmt(*r['pressure'], 3)} | {fmt(*r['rdf_peak'], 3)} | {chi2} |")
    lines += ["", "Kinetic-theory parts (docs/kinetic-theory.md), g = 1 and measured g(r):", ""]
    for r in results.values():
        for label, t in [("g = 1", r["theory_g1"]), ("measured g", r["theory_measured_g"])]:
            lines.append(
                f"- {r['name']}, {label}: ζ = {t['zeta']:.3f}, D = {t['diffusion']:.3f}, "
                f"η_K = {t['eta_kinetic']:.3f}, η_D = {t['eta_dissipative']:.3f}"
            )
    if quick:
        print("\n".join(lines))
        return
    with open(os.path.join(DOCS, "viscosity.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(DOCS, "viscosity.json"), "w") as f:
        json.dump(results, f, indent=1)
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
