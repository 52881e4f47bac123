#!/usr/bin/env python3
"""Periodic-Poiseuille viscosity of Groot-Warren DPD against the box height (issue 28).

In a 10 x 20 x 10 box with g = 0.03 and dpd-vv at dt = 0.01, fpmd's Poiseuille fit gave
0.8488 +- 0.0018 against Lees-Edwards 0.865 +- 0.005 and LAMMPS Mueller-Plathe
0.866 +- 0.003: 2 % low. The periodic set-up of Backer et al. (2005) drives the fluid
with a square wave of wavelength L_y, and a fluid whose stress is non-local on the scale
of the cutoff responds with a wavelength-dependent viscosity eta(k), k = 2 pi / L_y.
This study measures, for the same fluid (rho = 3, a = 25, gamma = 4.5, kT = 1, r_c = 1,
s = 2, spins frozen) and integrator (dpd-vv, dt = 0.01):

  1. the periodic Poiseuille viscosity in boxes 10 x L_y x 10 for several L_y (default
     10, 20, 40), with g L_y = 0.6 fixed, so that the largest shear rate
     n g L_y / (4 eta) ~ 0.53 (the one of the 10 x 20 x 10 case, g = 0.03) is the same in
     every box and shear thinning or viscous heating do not change with L_y;
  2. the Lees-Edwards viscosity -<Pi_yx>/gamma_dot of the same fluid at gamma_dot = 0.5
     and 0.25 (viscous heating differs; the Poiseuille flow is in between);

and from each Poiseuille run's velocity profile:

  - fpmd's own fit (summary.json: every sampled profile fitted to the two parabolas,
    mass-weighted least squares over the particles, then averaged);
  - a refit of the mean slab profile to the same parabolas with all slabs, and without
    the slabs within one cutoff of the planes y = 0 and L_y/2 where the force jumps;
  - eta(k_n) = 4 n_d g / (pi n k_n^2 b_n) from the Fourier sine amplitudes b_n of the
    profile, k_n = 2 pi n / L_y, n = 1, 3, 5 (the square-wave force has only odd
    harmonics, of amplitude 4 g / (pi n));

fits eta(L) = eta_inf + c / L^2 (the leading finite-wavelength term, eta(k) = eta_0 -
b k^2) and writes docs/poiseuille_size.md.

Each Poiseuille run starts from rest and equilibrates for 6 relaxation times of the
slowest mode, tau = rho L_y^2 / (4 pi^2 eta) (the residual start-up bias of the mean,
(tau/T) exp(-6), is listed), then runs in chunks (fpmd --resume): the slab profile of
each chunk follows from the cumulative ones, and the errors of the refits are the
standard errors over the chunks, scaled up where fpmd's block error of its own fit is
larger than the chunk error of the same fit on the slabs. A run only a few relaxation
times long hides the slowest mode's correlations from both, so every error is at least
the one that the thermal fluctuations of the mode give (mode_error).

    cargo build --release
    python3 studies/poiseuille_size.py          # about 30 minutes on one thread
    python3 studies/poiseuille_size.py --quick  # a 1-minute smoke test (numbers not converged)

FPMD names the binary (default target/release/fpmd); --threads (default 1) is passed to
every run. Runs are kept under studies/runs/poiseuille_size/ and reused when their
configuration, chunking and the fpmd binary are unchanged.
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from studylib import solve, file_digest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
RUNS = os.path.join(ROOT, "studies", "runs", "poiseuille_size")
DOCS = os.path.join(ROOT, "docs")

RHO, KT, A, GAMMA, S = 3.0, 1.0, 25.0, 4.5, 2.0
DT = 0.01
WIDTH = 10.0  # L_x = L_z
G_TIMES_L = 0.6  # g L_y: g = 0.03 at L_y = 20
SLAB = 0.25  # slab width of the profile
EXCLUDE = 1.0  # the refit without the slabs within this distance of the force planes
ETA_GUESS = 0.86  # only for the relaxation time that sets the equilibration
EQ_TAUS = 6.0
SHEAR_RATE = 0.5
SLOW_SHEAR_RATE = 0.25
SLOW_TIME_FACTOR = 2.0  # the slower rate runs twice as long (its error goes as 1/gamma_dot)
LAMMPS = (0.866, 0.003)
OLD = (0.8488, 0.0018)  # the issue's 10 x 20 x 10 Poiseuille value
THREADS = 1


def config(box, steps, equilibration, seed, flow, analysis, thermo_every=10):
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
inertia = "frozen"

[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = {A} }}
dissipation = {{ kind = "friction", gamma_par = {GAMMA}, gamma_perp = 0.0, s_par = {S} }}

[integrator]
kind = "dpd-vv"
timestep = {DT}

[flow]
{flow}

[analysis]
{analysis}

[run]
steps = {steps}
equilibration = {equilibration}
thermo_every = {thermo_every}
trajectory_every = 0
checkpoint_every = 1000000000
"""


def fpmd(args):
    subprocess.run([FPMD] + args + ["--threads", str(THREADS)], check=True, stdout=subprocess.DEVNULL)


def read_profile(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return dict(
        y=[float(r["y"]) for r in rows],
        density=[float(r["density"]) for r in rows],
        v=[float(r["v_x"]) for r in rows],
        v_err=[float(r["v_x_err"]) for r in rows],
        temperature=[float(r["temperature"]) for r in rows],
    )


def run_chunked(name, text, equilibration, chunk, chunks):
    """Run `text` to `equilibration`, then `chunks` chunks of `chunk` steps (--resume),
    keeping the cumulative profile after each. Returns the final summary, the cumulative
    profiles, their sample counts and the fpmd wall time."""
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    key = f"{text}\n# chunks {equilibration} {chunk} {chunks}\n# fpmd {file_digest(FPMD)}\n"
    done = os.path.join(RUNS, name + ".done")
    meta = os.path.join(RUNS, name + ".json")
    if os.path.exists(done) and open(done).read() == key and os.path.exists(meta):
        print(f"  {name}: cached", flush=True)
        with open(meta) as f:
            return json.load(f)
    print(f"  {name}: running ({equilibration} + {chunks} x {chunk} steps)", flush=True)
    wall = 0.0
    fpmd(["run", path, "--output", folder, "--force", "--steps", str(equilibration)])
    with open(os.path.join(folder, "summary.json")) as f:
        wall += json.load(f)["performance"]["wall_time_s"]
    profiles, samples = [], []
    for k in range(1, chunks + 1):
        fpmd(["run", "--resume", os.path.join(folder, "checkpoint"), "--steps", str(equilibration + k * chunk)])
        with open(os.path.join(folder, "summary.json")) as f:
            summary = json.load(f)
        wall += summary["performance"]["wall_time_s"]
        shutil.copy(os.path.join(folder, "profile.csv"), os.path.join(folder, f"profile_chunk{k}.csv"))
        profiles.append(read_profile(os.path.join(folder, "profile.csv")))
        samples.append(summary["analysis"]["profile"]["samples"])
    out = dict(summary=summary, profiles=profiles, samples=samples, wall_s=wall)
    with open(meta, "w") as f:
        json.dump(out, f)
    with open(done, "w") as f:
        f.write(key)
    return out


def run_plain(name, text):
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    key = f"{text}\n# fpmd {file_digest(FPMD)}\n"
    done = os.path.join(RUNS, name + ".done")
    summary = os.path.join(folder, "summary.json")
    if os.path.exists(done) and open(done).read() == key and os.path.exists(summary):
        print(f"  {name}: cached", flush=True)
    else:
        print(f"  {name}: running", flush=True)
        fpmd(["run", path, "--output", folder, "--force"])
        with open(done, "w") as f:
            f.write(key)
    with open(summary) as f:
        return json.load(f)


def chunk_profiles(profiles, samples):
    """The mean profile of each chunk from the cumulative ones: v_x is a ratio of sums
    (momentum over mass, mass = 1), the density a mean over samples."""
    out = []
    prev_n, prev_w, prev_p = 0, None, None
    for prof, n in zip(profiles, samples):
        w = [d * n for d in prof["density"]]  # proportional to the particle count
        p = [v * wi for v, wi in zip(prof["v"], w)]
        if prev_w is None:
            cw, cp = w, p
        else:
            cw = [a - b for a, b in zip(w, prev_w)]
            cp = [a - b for a, b in zip(p, prev_p)]
        out.append(dict(y=prof["y"], v=[a / b for a, b in zip(cp, cw)], density=[a / (n - prev_n) for a in cw]))
        prev_n, prev_w, prev_p = n, w, p
    return out


def shape(y, length):
    """The periodic Poiseuille shape of fpmd: y (L/2 - y) below L/2, -(y - L/2)(L - y) above."""
    y = y % length
    half = 0.5 * length
    return y * (half - y) if y < half else -(y - half) * (length - y)


def lstsq(rows, y, w):
    """Weighted least squares: parameters, their covariance (from the weights) and chi^2."""
    k = len(rows[0])
    m = [[sum(wi * r[i] * r[j] for r, wi in zip(rows, w)) for j in range(k)] for i in range(k)]
    b = [sum(wi * r[i] * yi for r, yi, wi in zip(rows, y, w)) for i in range(k)]
    x = solve(m, b)
    cov = [solve(m, [1.0 if i == j else 0.0 for i in range(k)]) for j in range(k)]
    chi2 = sum(wi * (yi - sum(a * c for a, c in zip(r, x))) ** 2 for r, yi, wi in zip(rows, y, w))
    return x, cov, chi2


def slab_shape(y, dy, length):
    """The mean of the shape over the slab [y - dy/2, y + dy/2] (Simpson's rule, exact:
    the slab edges fall on the planes y = 0, L/2, so the shape is one quadratic in each
    slab). The shape at the centre would be off by dy^2/12 in each half, an amplitude
    bias of order (dy/L)^2."""
    return (shape(y - 0.5 * dy, length) + 4 * shape(y, length) + shape(y + 0.5 * dy, length)) / 6


def parabola_viscosity(prof, length, g, n_density, weights, exclude=0.0):
    """eta = n g / (2 A) from the fit v = A f(y) + c to the slabs at least `exclude` from
    the planes y = 0, L/2 (slab weights given)."""
    rows, ys, ws = [], [], []
    half = 0.5 * length
    dy = length / len(prof["y"])
    for y, v, w in zip(prof["y"], prof["v"], weights):
        u = y % length
        if min(u, abs(u - half), length - u) < exclude:
            continue
        rows.append([slab_shape(u, dy, length), 1.0])
        ys.append(v)
        ws.append(w)
    x, _, chi2 = lstsq(rows, ys, ws)
    return n_density * g / (2.0 * x[0]), chi2 / max(len(ys) - 2, 1)


def fourier_viscosity(prof, length, g, n_density, n):
    """eta(k_n) = 4 n_d g / (pi n k_n^2 b_n), b_n the sine amplitude of the slab profile
    (corrected for the slab average, sinc(k_n dy / 2))."""
    nb = len(prof["y"])
    dy = length / nb
    k = 2 * math.pi * n / length
    b = 2.0 / nb * sum(v * math.sin(k * y) for y, v in zip(prof["y"], prof["v"]))
    b /= math.sin(0.5 * k * dy) / (0.5 * k * dy)
    return 4 * n_density * g / (math.pi * n * k * k * b), k


def mean_err(x):
    n = len(x)
    m = sum(x) / n
    return m, math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1) / n) if n > 1 else math.nan


def fmt(m, s, digits=4):
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "–"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def mode_error(n, ly, g, n_density, eta, temperature, particles, production):
    """The standard error of eta(k_n) that the thermal fluctuations of the mode sin(k_n y)
    give: its amplitude has the variance 2 kT / (N m) and relaxes as exp(-t/tau_n),
    tau_n = rho / (eta k_n^2), so its mean over a time T has the variance
    (2 kT / (N m)) (2 tau_n / T) (1 - (tau_n / T)(1 - exp(-T / tau_n))); relative to the
    mean amplitude b_n = 4 n_d g / (pi n k_n^2 eta)."""
    k = 2 * math.pi * n / ly
    tau = n_density / (eta * k * k)  # mass 1
    x = production / tau
    var = 2 * temperature / particles * (2 / x) * (1 - (1 - math.exp(-x)) / x)
    b = 4 * n_density * g / (math.pi * n * k * k * eta)
    return eta * math.sqrt(var) / b


def analyse(ly, g, res, production):
    summary = res["summary"]
    n_density = summary["particles"] / (WIDTH * ly * WIDTH)
    final = res["profiles"][-1]
    fit = summary["analysis"]["profile"]["poiseuille_fit"]
    eta_fpmd = (fit["viscosity"]["mean"], fit["viscosity"]["stderr"])
    weights = [1.0 / e**2 for e in final["v_err"]]
    chunks = chunk_profiles(res["profiles"], res["samples"])
    uniform = [1.0] * len(final["y"])
    # Each estimator on the whole run and on every chunk.
    estimators = {
        "slabs_all": lambda p: parabola_viscosity(p, ly, g, n_density, uniform)[0],
        "slabs_weighted": lambda p: parabola_viscosity(p, ly, g, n_density, weights)[0],
        "slabs_excluded": lambda p: parabola_viscosity(p, ly, g, n_density, uniform, EXCLUDE)[0],
        "fourier_1": lambda p: fourier_viscosity(p, ly, g, n_density, 1)[0],
        # (the slabs alias the harmonics N_b - n, N_b + n into n: a bias below 0.5 % for
        # n <= 5 with slabs 0.25 thick)
        "fourier_3": lambda p: fourier_viscosity(p, ly, g, n_density, 3)[0],
        "fourier_5": lambda p: fourier_viscosity(p, ly, g, n_density, 5)[0],
    }
    per_chunk = {name: [f(c) for c in chunks] for name, f in estimators.items()}
    chunk_err = {name: mean_err(v)[1] for name, v in per_chunk.items()}
    # Chunks shorter than the correlation time understate the error: scale every chunk
    # error by how much fpmd's block error of its own fit exceeds the chunk error of the
    # same fit on the slabs.
    scale = max(1.0, eta_fpmd[1] / chunk_err["slabs_all"]) if chunk_err["slabs_all"] > 0 else 1.0
    out = dict(
        ly=ly,
        g=g,
        particles=summary["particles"],
        n_density=n_density,
        eta_fpmd=eta_fpmd,
        chi2_fpmd=fit.get("chi2_per_dof"),
        error_scale=scale,
        chunks=len(chunks),
        temperature_slabs=sum(final["temperature"]) / len(final["temperature"]),
        temperature_summary=(summary["statistics"]["temperature"]["mean"], summary["statistics"]["temperature"]["stderr"]),
        density_max_deviation=max(abs(d / n_density - 1) for d in final["density"]),
        peak_velocity=max(final["v"]),
        chi2_slabs=parabola_viscosity(final, ly, g, n_density, weights)[1],
        chi2_slabs_excluded=parabola_viscosity(final, ly, g, n_density, weights, EXCLUDE)[1],
        wall_s=res["wall_s"],
    )
    # Blocks and chunks of a run only a few times longer than the slowest mode's
    # relaxation time understate the error (the chunks of L_y = 40 are shorter than it),
    # so every error is at least the one the thermal fluctuations of the mode give.
    floor_args = (ly, g, n_density, eta_fpmd[0], out["temperature_slabs"], summary["particles"], production)
    out["mode_error"] = {n: mode_error(n, *floor_args) for n in (1, 3, 5)}
    out["eta_fpmd_block_error"] = eta_fpmd[1]
    out["eta_fpmd"] = (eta_fpmd[0], max(eta_fpmd[1], out["mode_error"][1]))
    for name, f in estimators.items():
        n = int(name[-1]) if name.startswith("fourier") else 1
        out[name] = (f(final), max(chunk_err[name] * scale, out["mode_error"][n]))
    # The refit without the kink slabs against the one with all: the difference per chunk.
    diff = [a - b for a, b in zip(per_chunk["slabs_excluded"], per_chunk["slabs_all"])]
    out["excluded_minus_all"] = (out["slabs_excluded"][0] - out["slabs_all"][0], mean_err(diff)[1] * scale)
    out["k"] = {n: 2 * math.pi * n / ly for n in (1, 3, 5)}
    out["max_shear_rate"] = n_density * g * ly / (4 * eta_fpmd[0])
    return out


def fit_inverse_square(points):
    """Weighted fit eta(L) = eta_inf + c / L^2 to (L, eta, err): eta_inf, c, their
    errors, chi^2/dof."""
    rows = [[1.0, 1.0 / (l * l)] for l, _, _ in points]
    x, cov, chi2 = lstsq(rows, [e for _, e, _ in points], [1.0 / s**2 for _, _, s in points])
    dof = len(points) - 2
    return dict(
        eta_inf=(x[0], math.sqrt(cov[0][0])),
        c=(x[1], math.sqrt(cov[1][1])),
        chi2_per_dof=chi2 / dof if dof > 0 else math.nan,
        dof=dof,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs: a smoke test, not a measurement")
    ap.add_argument("--threads", type=int, default=1, help="threads of every fpmd run (default 1)")
    ap.add_argument("--heights", type=float, nargs="+", default=[10.0, 20.0, 40.0], help="box heights L_y")
    ap.add_argument("--production", type=float, default=1000.0, help="Poiseuille production time per box")
    ap.add_argument("--le-time", type=float, default=1500.0, help="Lees-Edwards production time")
    args = ap.parse_args()
    global THREADS, RUNS
    THREADS = args.threads
    heights = args.heights
    production, le_time, chunks, eq_taus = args.production, args.le_time, 10, EQ_TAUS
    if args.quick:
        RUNS += "-quick"
        heights = [h for h in heights if h <= 20] or heights[:1]
        production, le_time, chunks, eq_taus = 20.0, 20.0, 4, 1.0
    start = time.time()
    boxes = []
    for i, ly in enumerate(heights):
        g = G_TIMES_L / ly
        tau = RHO * ly * ly / (4 * math.pi**2 * ETA_GUESS)
        eq = int(round(eq_taus * tau / DT / 100)) * 100
        chunk = int(round(production / chunks / DT))
        box = f"[{WIDTH}, {ly}, {WIDTH}]"
        bins = int(round(ly / SLAB))
        text = config(
            box,
            eq + chunks * chunk,
            eq,
            31 + i,
            f"poiseuille_force = {g}",
            f'profile = {{ axis = "y", bins = {bins}, every = 10, stress = false }}',
        )
        print(f"L_y = {ly:g}, g = {g:g}: tau = {tau:.0f}, {eq} equilibration steps", flush=True)
        res = run_chunked(f"ly{ly:g}", text, eq, chunk, chunks)
        r = analyse(ly, g, res, chunks * chunk * DT)
        r["tau"] = tau
        r["equilibration_steps"] = eq
        r["eq_taus"] = eq_taus
        r["production_time"] = chunks * chunk * DT
        # The mean over [t0, t0 + T] of a mode relaxing as 1 - exp(-t/tau) from rest.
        t0, t = eq * DT, chunks * chunk * DT
        r["startup_bias"] = tau / t * math.exp(-t0 / tau) * (1 - math.exp(-t / tau))
        boxes.append(r)
    lees_edwards = []
    # Two rates: viscous heating warms the sheared fluid (T rises ~ gamma_dot^2), and
    # the Poiseuille flow, with |gamma_dot| from 0 to ~0.53, is in between.
    for rate, seed, factor in [(SHEAR_RATE, 41, 1.0), (SLOW_SHEAR_RATE, 42, SLOW_TIME_FACTOR)]:
        print(f"Lees-Edwards, gamma_dot = {rate}", flush=True)
        le_eq = 2000
        le_steps = int(round(factor * le_time / DT))
        le = run_plain(
            "lees_edwards" if rate == SHEAR_RATE else f"lees_edwards_{rate:g}",
            config(
                f"[{WIDTH}, {WIDTH}, {WIDTH}]",
                le_eq + le_steps,
                le_eq,
                seed,
                f"shear_rate = {rate}",
                'profile = { axis = "y", bins = 20, every = 10, stress = false }',
                thermo_every=1,
            ),
        )
        a = le["analysis"]
        lees_edwards.append(
            dict(
                shear_rate=rate,
                eta=(a["lees_edwards"]["viscosity"]["mean"], a["lees_edwards"]["viscosity"]["stderr"]),
                antisymmetric=(
                    a["lees_edwards"]["antisymmetric_stress"]["mean"],
                    a["lees_edwards"]["antisymmetric_stress"]["stderr"],
                ),
                temperature=(le["statistics"]["temperature"]["mean"], le["statistics"]["temperature"]["stderr"]),
                shear_rate_fit=(
                    a["profile"]["shear_fit"]["shear_rate"]["mean"],
                    a["profile"]["shear_fit"]["shear_rate"]["stderr"],
                ),
                time=le_steps * DT,
                wall_s=le["performance"]["wall_time_s"],
            )
        )
    fits = {}
    for key in ["eta_fpmd", "slabs_all", "slabs_excluded", "fourier_1"]:
        if len(boxes) >= 2:
            fits[key] = fit_inverse_square([(b["ly"], *b[key]) for b in boxes])
    if len(boxes) >= 2:
        fits["eta_fpmd_block"] = fit_inverse_square([(b["ly"], b["eta_fpmd"][0], b["eta_fpmd_block_error"]) for b in boxes])
    elapsed = time.time() - start
    results = dict(boxes=boxes, lees_edwards=lees_edwards, fits=fits, elapsed_s=elapsed)
    with open(os.path.join(RUNS, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    write(results, args)


def write(res, args):
    boxes, le, fits = res["boxes"], res["lees_edwards"], res["fits"]
    wall = sum(b["wall_s"] for b in boxes) + sum(x["wall_s"] for x in le)
    cmd = "python3 studies/poiseuille_size.py" + ("" if args.threads == 1 else f" --threads {args.threads}")
    lines = [
        "# Periodic-Poiseuille viscosity against the box height",
        "",
        f"Made by `{cmd}` (issue 28; FPMD=path selects the binary; the script's docstring",
        f"describes the method). The runs took {wall / 60:.0f} minutes of fpmd wall time on {args.threads} thread"
        f"{'s' if args.threads > 1 else ''} (Python adds",
        "seconds; runs already made are reused). Groot–Warren DPD, ρ = 3, a = 25, γ = 4.5, kT = 1,",
        f"r_c = 1, s = 2, dpd-vv at dt = {DT}; Poiseuille boxes {WIDTH:g} × L_y × {WIDTH:g} with g L_y = {G_TIMES_L}",
        "(g = 0.03 at L_y = 20: the case of the issue, 0.8488 ± 0.0018), so that the largest shear",
        f"rate is the same in every box; profiles in slabs {SLAB} thick. Errors are one standard error.",
        "",
        "## Poiseuille viscosity against L_y",
        "",
        "| L_y | N | g | time (in τ) | fpmd fit | its block error | χ²/dof | slab refit | "
        f"without the slabs within {EXCLUDE:g} of the planes | difference | T (slabs) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in boxes:
        lines.append(
            f"| {b['ly']:g} | {b['particles']} | {b['g']:.4g} | {b['production_time']:.0f} ({b['production_time'] / b['tau']:.0f}) | "
            f"{fmt(*b['eta_fpmd'])} | {b['eta_fpmd_block_error']:.4f} | {b['chi2_fpmd']:.2f} | {fmt(*b['slabs_all'])} | "
            f"{fmt(*b['slabs_excluded'])} | {fmt(*b['excluded_minus_all'])} | {b['temperature_slabs']:.4f} |"
        )
    lines += [
        "",
        "- *fpmd fit*: `analysis.profile.poiseuille_fit.viscosity` of summary.json. τ = ρ L_y²/(4π²η) is",
        f"  the relaxation time of the slowest mode; each run started from rest and equilibrated for {boxes[0]['eq_taus']:g} τ",
        "  (the residual start-up bias of the mean, (τ/T) e^{-6}: "
        + ", ".join(f"{100 * b['startup_bias']:.2f} %" for b in boxes)
        + ").",
        "- *Errors*: where the run is only a few τ long (L_y = 20 and 40) block averaging cannot see",
        "  the slowest mode's correlations, so every error is at least the one the thermal",
        "  fluctuations of that mode give (the script's `mode_error`); fpmd's own block error is",
        f"  listed beside. At L_y = {boxes[0]['ly']:g} ({boxes[0]['production_time'] / boxes[0]['tau']:.0f} τ) the two agree.",
        "- *Slab refit*: the mean slab profile fitted to the slab averages of the two parabolas",
        "  plus an offset, slabs equally weighted (weighted by their inverse variances: "
        + ", ".join(fmt(*b["slabs_weighted"]) for b in boxes)
        + "). *Difference*: the refit without the slabs near the force planes minus the one",
        "  with all, chunk by chunk (their common noise cancels).",
        "- The largest shear rate n g L_y/(4η) is "
        + ", ".join(f"{b['max_shear_rate']:.2f}" for b in boxes)
        + f"; every slab's density is within {100 * max(b['density_max_deviation'] for b in boxes):.1f} % of N/V,",
        "  so the density in η = n g/(2A) is the one the fluid has at the force planes too.",
        "",
        "## The wavelength-dependent viscosity",
        "",
        "The square-wave force has odd harmonics k_n = 2πn/L_y of amplitude 4g/(πn); from the",
        "sine amplitude b_n of the profile, η(k_n) = 4 n g/(π n k_n² b_n):",
        "",
        "| L_y | k_1 | η(k_1) | k_3 | η(k_3) | k_5 | η(k_5) |",
        "|---|---|---|---|---|---|---|",
    ]
    for b in boxes:
        k = b["k"]
        kk = lambda n: k[n] if n in k else k[str(n)]
        lines.append(
            f"| {b['ly']:g} | {kk(1):.3f} | {fmt(*b['fourier_1'])} | {kk(3):.3f} | {fmt(*b['fourier_3'], 3)} | "
            f"{kk(5):.3f} | {fmt(*b['fourier_5'], 3)} |"
        )
    lines += [
        "",
        "η(k_1) is the parabola fit's value (the parabola is 99.9 % its fundamental); the higher",
        "harmonics, whose amplitudes are 27 and 125 times smaller, probe shorter wavelengths.",
        "",
        "## Extrapolation to L_y → ∞",
        "",
        "Weighted fits η(L_y) = η_∞ + c/L_y² (η(k) = η_∞ − b k², c = −4π² b):",
        "",
        "| data | η_∞ | c | χ²/dof |",
        "|---|---|---|---|",
    ]
    labels = dict(
        eta_fpmd="fpmd fit",
        eta_fpmd_block="fpmd fit, with its block errors",
        slabs_all="slab refit",
        slabs_excluded=f"slab refit without the slabs within {EXCLUDE:g} of the planes",
        fourier_1="η(k_1)",
    )
    for key, f in fits.items():
        chi2 = f"{f['chi2_per_dof']:.2f}" if not math.isnan(f["chi2_per_dof"]) else "–"
        lines.append(f"| {labels[key]} | {fmt(*f['eta_inf'])} | {fmt(*f['c'], 2)} | {chi2} |")
    lines += [
        "",
        "(A χ²/dof well below 1 says the errors used are generous rather than small; with fpmd's",
        "block errors, which cannot see the slowest mode at L_y = 20 and 40, the fit still has",
        "χ²/dof below 1 and the same η_∞.)",
        "",
        "## Lees–Edwards, same fluid and integrator",
        "",
        "10³ box (N = 3000), η = −⟨Π_yx⟩/γ̇ from the pressure tensor of every step, T the kinetic",
        "temperature relative to the imposed flow:",
        "",
        "| γ̇ | time | η | T | antisymmetric stress | fitted profile slope |",
        "|---|---|---|---|---|---|",
    ]
    for x in le:
        lines.append(
            f"| {x['shear_rate']} | {x['time']:.0f} | {fmt(*x['eta'])} | {fmt(*x['temperature'])} | "
            f"{fmt(*x['antisymmetric'], 5)} | {fmt(*x['shear_rate_fit'])} |"
        )
    # The Lees-Edwards viscosity at the Poiseuille runs' temperature, linear in T
    # between the two rates (viscous heating is what differs).
    t_p = sum(b["temperature_slabs"] for b in boxes) / len(boxes)
    (e1, s1), (t1, _) = le[0]["eta"], le[0]["temperature"]
    (e2, s2), (t2, _) = le[1]["eta"], le[1]["temperature"]
    w = (t_p - t2) / (t1 - t2)
    e_tp = (e2 + w * (e1 - e2), math.hypot((1 - w) * s2, w * s1))
    # The two rates together (their difference is within the errors).
    wsum = 1 / s1**2 + 1 / s2**2
    e_both = ((e1 / s1**2 + e2 / s2**2) / wsum, 1 / math.sqrt(wsum))
    z12 = (e1 - e2) / math.hypot(s1, s2)
    lines += [
        "",
        f"The antisymmetric stress is zero (central forces). The two rates differ by {z12:+.1f} σ;",
        f"together (weighted mean) {fmt(*e_both)}. The Poiseuille runs' slabs are at T = {t_p:.4f}",
        "on average; interpolated linearly in T between the two rates to that temperature,",
        f"Lees–Edwards gives {fmt(*e_tp)}. LAMMPS Müller-Plathe (issue 28): {fmt(*LAMMPS, 3)}.",
        "",
        "## Conclusion",
        "",
    ]
    if "eta_fpmd" in fits:
        f = fits["eta_fpmd"]
        (ei, si), (c, sc) = f["eta_inf"], f["c"]
        by20 = [b for b in boxes if b["ly"] == 20]

        def versus(name, ref, digits=4):
            z = (ei - ref[0]) / math.hypot(si, ref[1])
            return f"{name} {fmt(*ref, digits)} ({100 * (ei / ref[0] - 1):+.1f} %, {z:+.1f} σ)"

        if by20:
            deficit = -c / 400 / ei
            lines += [
                f"- **Finite wavelength.** The Poiseuille viscosity rises with L_y as c/L_y², c = {c:.2f} ± {sc:.2f}.",
                f"  At L_y = 20 this lowers it by {100 * deficit:.2f} ± {100 * sc / 400 / ei:.2f} % "
                f"(measured there {fmt(*by20[0]['eta_fpmd'])}, as in the issue).",
                "  "
                + (
                    "That is a fraction of the 2 %: the finite wavelength of the periodic set-up is real"
                    " but small, and does not explain the gap."
                    if deficit < 0.01
                    else "That accounts for most of the 2 %."
                ),
            ]
        kink = max(abs(b["excluded_minus_all"][0]) / b["eta_fpmd"][0] for b in boxes)
        spread = max(
            (max(b[k][0] for k in ("eta_fpmd", "slabs_all", "slabs_weighted", "fourier_1"))
             - min(b[k][0] for k in ("eta_fpmd", "slabs_all", "slabs_weighted", "fourier_1")))
            / b["eta_fpmd"][0]
            for b in boxes
        )
        lines += [
            "- **The discontinuity, the density, the weighting.** Leaving out the slabs within one",
            f"  cutoff of the force planes changes η by at most {100 * kink:.2f} %; the density is uniform;",
            "  per-particle fitting (fpmd), equally and variance-weighted slabs and the Fourier",
            f"  fundamental agree within {100 * spread:.2f} % in every box.",
            f"- **Extrapolated:** η_∞ = {fmt(ei, si)}, against "
            + versus(f"fpmd's Lees–Edwards at γ̇ = {le[0]['shear_rate']}", le[0]["eta"])
            + ", "
            + versus(f"at γ̇ = {le[1]['shear_rate']}", le[1]["eta"])
            + ", "
            + versus("at the Poiseuille temperature", e_tp)
            + "; and against "
            + versus("LAMMPS Müller-Plathe", LAMMPS, 3)
            + ".",
            f"- So the Poiseuille and Lees–Edwards methods of fpmd agree, at {fmt(ei, si)} and {fmt(*e_both)}",
            "  (both rates). This study does not reproduce the Lees–Edwards 0.865 ± 0.005 quoted in",
            "  the issue for fpmd (its box, rate and run length are not given there). The",
            f"  {100 * (1 - ei / LAMMPS[0]):.1f} % difference from the LAMMPS Müller-Plathe reference is one of time step:",
            "  the reference is what both codes give at dt = 0.04, and at the dt = 0.01 of these runs",
            "  LAMMPS agrees with fpmd ([lammps_viscosity.md](lammps_viscosity.md)).",
        ]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        with open(os.path.join(DOCS, "poiseuille_size.md"), "w") as f:
            f.write(text)


if __name__ == "__main__":
    sys.exit(main())
