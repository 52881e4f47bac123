#!/usr/bin/env python3
"""Shear viscosity three ways, self-diffusion two ways, spin under shear (issues: flow, 28).

For Groot-Warren DPD, transverse DPD (spins frozen, gamma_par = gamma_perp = 4.5, as
LAMMPS dpd/ext) and an FPM fluid with spin (I = 0.1, gamma_par = gamma_perp = 4.5), all
at rho = 3, a = 25, kT = 1, r_c = 1, s = 2, with the pair-split integrator at dt = 0.04,
runs `fpmd`

  1. at equilibrium: Green-Kubo viscosities (full pressure tensor every step): eta from
     the symmetric stress, the rotational viscosity eta_r from the antisymmetric stress,
     and eta + eta_r, the viscosity a shear flow sees (docs/model.md section 6); velocity
     autocorrelation and mean-square displacement (self-diffusion), spin
     autocorrelation, g(r);
  2. under Lees-Edwards shear (gamma_dot = 0.25 and 0.5): viscosity = -<Pi_yx>/gamma_dot
     (the x-momentum flux across y-planes), the antisymmetric stress
     <(Pi_xy - Pi_yx)/2>, the velocity profile (its slope against gamma_dot), the mean
     spin against -gamma_dot/2;
  3. in the periodic Poiseuille set-up (Backer et al. 2005): viscosity from the fit of
     the two parabolas of the velocity profile;

then writes docs/viscosity.md (tables with standard errors, next to the kinetic-theory
estimates of docs/kinetic-theory.md, with g = 1 and with the measured g(r)) and
docs/viscosity.json, and copies the profile plots fpmd drew into docs/viscosity/.

    cargo build --release
    python3 studies/viscosity.py          # about 90 minutes on one thread (--threads 1)
    python3 studies/viscosity.py --quick  # a 2-minute smoke test (numbers not converged)

Every number comes from the run folders under studies/runs/viscosity/ (kept), so the
tables can be checked against fpmd's own summary.json files. A run is reused only when
both its configuration and the fpmd binary are the same as when it was made. The FPMD
environment variable names the binary; --threads (default 1) is passed to every run
(results do not depend on it).
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
from studylib import file_digest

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
# LAMMPS Mueller-Plathe viscosity of transverse DPD (dpd/ext, dt = 0.01), issue 28.
LAMMPS_TRANSVERSE = (1.296, 0.004)

THREADS = 1

FLUIDS = {
    "dpd": dict(name="Groot-Warren DPD", inertia='"frozen"', gamma_perp=0.0),
    "tdpd": dict(name="transverse DPD (spins frozen, gamma_perp = gamma_par)", inertia='"frozen"', gamma_perp=GAMMA),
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
    # A run is reused when it finished with exactly this configuration and this binary.
    done = os.path.join(RUNS, name + ".done")
    key = text + "\n# fpmd " + file_digest(FPMD) + "\n"
    if os.path.exists(summary) and os.path.exists(done) and open(done).read() == key:
        print(f"  {name}: cached", flush=True)
    else:
        print(f"  {name}: running", flush=True)
        subprocess.run(
            [FPMD, "run", path, "--output", folder, "--force", "--threads", str(THREADS)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        with open(done, "w") as f:
            f.write(key)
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


def block_stderr(x):
    """Standard error of the mean of a correlated series (Flyvbjerg-Petersen blocking:
    the largest estimate over the levels that keep at least 32 blocks)."""
    n = len(x)
    mean = sum(x) / n
    best = 0.0
    while len(x) >= 32:
        m = len(x)
        var = sum((v - mean) ** 2 for v in x) / (m - 1)
        best = max(best, math.sqrt(var / m))
        x = [0.5 * (x[2 * i] + x[2 * i + 1]) for i in range(m // 2)]
    return best


def symmetric_average_viscosity(folder, rate, equilibration):
    """-<(Pi_xy + Pi_yx)/2>/gamma_dot from the thermo rows after equilibration: the
    Lees-Edwards estimate before issue 28, right only for a symmetric stress."""
    with open(os.path.join(folder, "thermo.csv")) as f:
        rows = [r for r in csv.DictReader(f) if int(r["step"]) > equilibration]
    x = [-0.5 * (float(r["pressure_xy"]) + float(r["pressure_yx"])) / rate for r in rows]
    return (sum(x) / len(x), block_stderr(x)) if x else (math.nan, math.nan)


def profile_temperature(folder):
    """The mean of the slab temperatures (each relative to its slab's own flow)."""
    with open(os.path.join(folder, "profile.csv")) as f:
        t = [float(r["temperature"]) for r in csv.DictReader(f)]
    return sum(t) / len(t)


def kinetic_theory(fluid, rdf=None):
    """docs/kinetic-theory.md: zeta, D, eta_K, eta_D with g = 1 or the given g(r).

    eta = eta_K + eta_D is the shear viscosity of the symmetric stress (spins at half the
    vorticity). With frozen spins the perpendicular friction also acts on the rotational
    part of the shear flow, v_ij = gamma_dot y_ij x: the same mean-field integral for
    -Pi_yx / gamma_dot gives 2 pi rho^2 (M_4[f_par]/15 + 4 M_4[f_perp]/15), i.e. a
    rotational viscosity eta_r = 2 pi rho^2 M_4[f_perp]/6 on top of eta; eta_flow is the
    viscosity the flow sees (eta + eta_r frozen, eta free)."""
    gamma_perp = FLUIDS[fluid]["gamma_perp"]
    frozen = FLUIDS[fluid]["inertia"] == '"frozen"'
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
    eta_r = 2 * math.pi * RHO**2 * gamma_perp * m4 / 6 if frozen else 0.0
    return dict(
        zeta=zeta,
        diffusion=d,
        eta_kinetic=eta_k,
        eta_dissipative=eta_d,
        eta=eta_k + eta_d,
        eta_rotational=eta_r,
        eta_flow=eta_k + eta_d + eta_r,
    )


def fmt(m, s, digits=3):
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "–"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs: a smoke test, not a measurement")
    ap.add_argument("--threads", type=int, default=1, help="threads of every fpmd run (default 1)")
    args = ap.parse_args()
    global THREADS
    THREADS = args.threads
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
        shear_folder, shear = run(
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
        slow_folder, slow = run(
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
            eta_green_kubo_symmetric=est(a_eq["green_kubo"]["viscosity"]),
            eta_green_kubo_rotational=est(a_eq["green_kubo"].get("rotational_viscosity")),
            eta_green_kubo=est(a_eq["green_kubo"].get("flow_viscosity")),
            eta_lees_edwards=est(a_sl["lees_edwards"]["viscosity"]),
            eta_lees_edwards_fast=est(a_sh["lees_edwards"]["viscosity"]),
            antisymmetric_stress=est(a_sl["lees_edwards"].get("antisymmetric_stress")),
            antisymmetric_stress_fast=est(a_sh["lees_edwards"].get("antisymmetric_stress")),
            # The old estimate, -<(Pi_xy + Pi_yx)/2>/gamma_dot, from thermo.csv.
            eta_lees_edwards_symmetric=symmetric_average_viscosity(slow_folder, SLOW_SHEAR_RATE, eq),
            eta_lees_edwards_symmetric_fast=symmetric_average_viscosity(shear_folder, SHEAR_RATE, eq),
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
        "Made by `python3 studies/viscosity.py` (see its docstring for the runs; about 90 minutes",
        "on one thread, `--threads 1`, the default); numbers in",
        "[viscosity.json](viscosity.json). ρ = 3, a = 25, γ = 4.5, kT = 1, r_c = 1, s = 2,",
        f"pair-split integrator at dt = {DT}; box 10³ (N = 3000) at equilibrium and under shear",
        f"(γ̇ = {SLOW_SHEAR_RATE} and {SHEAR_RATE}), 10 × 20 × 10 (N = 6000) for Poiseuille (g = {POISEUILLE_FORCE}).",
        "Errors are one standard error (block averages). Three fluids: Groot–Warren DPD (central",
        "friction), transverse DPD (perpendicular friction γ⊥ = γ∥, spins frozen at zero, as",
        "LAMMPS `dpd/ext`) and the FPM with free spins (I = 0.1, γ⊥ = γ∥).",
        "",
        "## What changed (issue 28)",
        "",
        "The pressure tensor Π of these models is not symmetric when there is perpendicular",
        "friction: its antisymmetric part (Π − Πᵀ)/2 is minus the torque density on the spins",
        "(docs/model.md §6). The x-momentum that a shear flow carries across y-planes is Π_yx",
        "alone, so the Lees–Edwards viscosity is now −⟨Π_yx⟩/γ̇; earlier versions reported",
        "−⟨(Π_xy + Π_yx)/2⟩/γ̇, which is right only for a symmetric stress. Likewise the",
        "Green–Kubo integral of the symmetric stress gives η only; the antisymmetric stress adds",
        "the rotational viscosity η_r, and the flow sees η + η_r (Green–Kubo `flow_viscosity`).",
        "With frozen spins (transverse DPD) −⟨Π_yx⟩/γ̇ = η + η_r and −⟨Π_xy⟩/γ̇ = η − η_r: the",
        "stress is strongly non-symmetric and the symmetric average returns η, not the flow's",
        "viscosity. With free spins (FPM) the spins turn at half the vorticity, the",
        "antisymmetric stress averages to zero under shear and the flow sees η; for Groot–Warren",
        "DPD (central forces) Π is symmetric at every step. So only transverse DPD changes.",
        "",
        "## Viscosity",
        "",
        "The viscosity that a shear flow sees, three ways: Lees–Edwards −⟨Π_yx⟩/γ̇, the",
        "Poiseuille fit, and Green–Kubo η + η_r (the integral of ⟨Π_yx Π_yx⟩):",
        "",
        f"| fluid | Lees–Edwards (γ̇ = {SLOW_SHEAR_RATE}) | Poiseuille | Green–Kubo η + η_r | "
        "kinetic theory, g = 1 | with measured g(r) |",
        "|---|---|---|---|---|---|",
    ]
    for r in results.values():
        lines.append(
            f"| {r['name']} | {fmt(*r['eta_lees_edwards'])} | {fmt(*r['eta_poiseuille'])} | "
            f"{fmt(*r['eta_green_kubo'])} | {r['theory_g1']['eta_flow']:.3f} | {r['theory_measured_g']['eta_flow']:.3f} |"
        )
    t = results.get("tdpd")
    if t:
        (le, sle), (po, spo), (gk, sgk) = t["eta_lees_edwards"], t["eta_poiseuille"], t["eta_green_kubo"]
        old = t["eta_lees_edwards_symmetric"]
        lines += [
            "",
            f"For transverse DPD the three agree, {fmt(le, sle)}, {fmt(po, spo)} and {fmt(gk, sgk)}, and with",
            f"LAMMPS Müller-Plathe, {fmt(*LAMMPS_TRANSVERSE)} (`dpd/ext`, dpd-vv at dt = 0.01; issue 28). The",
            f"symmetric average that fpmd reported before gives {fmt(*old)} from the same run",
            f"({100 * (old[0] / le - 1):+.0f} %; the issue measured 0.986 ± 0.005 at dt = 0.01).",
        ]
    lines += [
        "",
        "The two Green–Kubo parts, next to what Lees–Edwards gives for them: the antisymmetric",
        "stress a = ⟨(Π_xy − Π_yx)/2⟩ under shear is η_r γ̇ where the spins are frozen, so",
        "a/γ̇ estimates η_r and −⟨(Π_xy + Π_yx)/2⟩/γ̇ (the old Lees–Edwards number) estimates η.",
        "For free spins a is zero and the old and new Lees–Edwards numbers agree. The Green–Kubo",
        "η_r of the FPM is the full integral up to the largest lag (t = 2, about four spin decay",
        "times), which returns to zero for free spins (V times the antisymmetric stress is the",
        "rate of change of the total spin, docs/model.md §6), so there η + η_r = η.",
        "",
        f"| fluid | Green–Kubo η | Green–Kubo η_r | a, γ̇ = {SLOW_SHEAR_RATE} | a/γ̇ | "
        f"−⟨(Π_xy + Π_yx)/2⟩/γ̇ | a, γ̇ = {SHEAR_RATE} |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results.values():
        a, sa = r["antisymmetric_stress"]
        lines.append(
            f"| {r['name']} | {fmt(*r['eta_green_kubo_symmetric'])} | {fmt(*r['eta_green_kubo_rotational'])} | "
            f"{fmt(a, sa, 4)} | {fmt(a / SLOW_SHEAR_RATE, sa / SLOW_SHEAR_RATE)} | "
            f"{fmt(*r['eta_lees_edwards_symmetric'])} | {fmt(*r['antisymmetric_stress_fast'], 4)} |"
        )
    lines += [
        "",
        "Kinetic theory (docs/kinetic-theory.md) gives η = η_K + η_D for spins at half the",
        "vorticity. With frozen spins the perpendicular friction also resists the rotational",
        "part of the shear flow; the same mean-field integral for −Π_yx/γ̇ gives",
        "η_D,flow = 2πρ²(M_4[f∥]/15 + 4 M_4[f⊥]/15), i.e. η_r = 2πρ² M_4[f⊥]/6 (0.404 at g = 1)",
        "on top of η; the first table lists η + η_r for transverse DPD and η for the others.",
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
                f"{100 * (r['eta_poiseuille_thin_box'][0] / r['eta_poiseuille'][0] - 1):+.1f} % from the 10 × 20 × 10 box "
                f"({(r['eta_poiseuille_thin_box'][0] - r['eta_poiseuille'][0]) / math.hypot(r['eta_poiseuille_thin_box'][1], r['eta_poiseuille'][1]):+.1f} σ).",
                "The table uses the thicker one. The box height L_y = 20 of the Poiseuille runs is itself",
                "a finite wavelength: docs/poiseuille_size.md measures the Poiseuille viscosity of",
                "Groot–Warren DPD against L_y (dpd-vv, dt = 0.01); at L_y = 20 it is 0.4 ± 0.15 % below",
                "its L_y → ∞ value, which agrees with Lees–Edwards.",
            ]
    lines += [
        "",
        "Agreement between the methods (difference over its standard error, and in percent;",
        "Green–Kubo is η + η_r):",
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
                + (f", η_r = {t['eta_rotational']:.3f}" if t["eta_rotational"] else "")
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
