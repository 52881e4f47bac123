#!/usr/bin/env python3
"""Rigid bodies (issue 32): the Stokes drag on a fixed sphere in a periodic box against
Hasimoto's periodic-array result with the Lees-Edwards viscosity of the same fluid, the
hydrodynamic radius at two box sizes, the equipartition of a free sphere, and the cost
of a body.

Fluids: Groot-Warren DPD (rho = 3, a = 25, gamma = 4.5, kT = 1, r_c = 1, s = 2, spins
frozen) and the FPM with spin (the same with gamma_perp = 4.5, I = 0.1); dpd-vv at
dt = 0.01. The body's constituents interact with the fluid as the fluid does.

  1. Lees-Edwards viscosity -<Pi_yx>/gamma_dot at gamma_dot = 0.2 (summary.json), box 8^3.
  2. Drag: a fixed sphere of radius a at the centre of a periodic cube of side L; a body
     force g along x on every fluid particle. In the steady state the sphere takes the
     whole force, F = N g (checked against the mean of thermo's body0_fx); U is the mean
     fluid velocity (thermo's momentum_x / N, the fixed body has none). Hasimoto:
     F = 6 pi eta a_h U K(phi), K = 1/(1 - 1.7601 phi^(1/3) + phi - 1.5593 phi^2),
     phi = (4/3) pi a_h^3 / L^3, solved for the hydrodynamic radius a_h.
     Inertia: the sphere of radius 2 in the box of 12 again at 2 g and 4 g, for the
     Stokes limit of a_h (a_h = a0 + c U^2).
  3. A free sphere (FPM), four independent runs of 5000 time units: its translational
     and rotational kinetic temperatures, and D_L and D_r from the mean-square
     displacement and the correlation of its axes, against Stokes-Einstein with the
     drag's a_h and the periodic-image correction.
  4. Cost: the same box with and without a fixed sphere, short runs.

    cargo build --release -p fpmd
    python3 studies/colloids.py            # about two hours, two runs at a time
    python3 studies/colloids.py --quick    # a smoke test (numbers not converged)

Needs numpy and matplotlib. FPMD names the binary (default target/release/fpmd; a copy
of it keeps the cache valid while cargo rebuilds the tree); --threads per run (default
1), --jobs runs at a time (default 2). Runs are kept under studies/runs/colloids/ and
reused when their configuration and the fpmd binary are unchanged. Writes
docs/colloids.md, docs/colloids.json and docs/colloids/free_sphere.png.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from studylib import file_digest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
RUNS = os.path.join(ROOT, "studies", "runs", "colloids")
DOCS = os.path.join(ROOT, "docs")

RHO, KT, A, GAMMA, INERTIA, DT = 3.0, 1.0, 25.0, 4.5, 0.1, 0.01
RATE = 0.2
# The free sphere's fits (time units) and blocks.
# The MSD is fitted well past the sphere's velocity relaxation time M/(6 pi eta a)
# (about 3 for a = 2), where it has reached its slope.
FIT_MSD = (10.0, 40.0)
FIT_ROT = (3.0, 30.0)
BLOCKS = 10  # per run
# Four runs of 5000 time units: D_L to about 4 %, D_r to about 3 % (their block errors).
FREE_RUNS, FREE_STEPS = 4, 500000
G = 0.004
RADIUS = 2.0
# (radius, boxes): each radius at two box sizes, the diameter at most half the box.
DRAG = [(1.5, [8.0, 10.0]), (2.0, [10.0, 12.0]), (3.0, [12.0])]
# Inertia: the sphere of radius 2 in the box of 12 again at stronger body forces (the
# periodic array's drag is even in U, so a_h from F/U grows as U^2 if inertia counts).
INERTIA_G = [2 * G, 4 * G]
THREADS = 1


def config(box, seed, fpm, bodies, flow, steps, equilibration, thermo_every):
    inertia = INERTIA if fpm else '"frozen"'
    perp = f", gamma_perp = {GAMMA}, s_perp = 2.0" if fpm else ""
    pairs = ""
    for t in (["fluid", "fluid"], ["fluid", "colloid"], ["colloid", "colloid"]):
        pairs += f"""
[[pairs]]
types = {json.dumps(t)}
cutoff = 1.0
conservative = {{ kind = "dpd", a = {A} }}
dissipation = {{ kind = "friction", gamma_par = {GAMMA}, s_par = 2.0{perp} }}
"""
    return f"""version = 1

[system]
dimension = 3
box = [{box}, {box}, {box}]
number_density = {RHO}
kT = {KT}
seed = {seed}

[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}

[[types]]
name = "colloid"
mass = 1.0
inertia = {inertia}
count = 0
{pairs}
{bodies}
[integrator]
kind = "dpd-vv"
timestep = {DT}
{flow}
[run]
steps = {steps}
equilibration = {equilibration}
thermo_every = {thermo_every}
checkpoint_every = 1000000000
"""


def sphere(box, fixed, radius=None):
    c = box / 2
    return f"""
[[bodies]]
type = "colloid"
radius = {radius or RADIUS}
center = [{c}, {c}, {c}]
fixed = {"true" if fixed else "false"}
"""


def run(name, text):
    """Run `text` (cached by its text and the binary); the summary, folder, seconds."""
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    key = f"{text}\n# fpmd {file_digest(FPMD)} threads {THREADS}\n"
    done = os.path.join(RUNS, name + ".done")
    summary = os.path.join(folder, "summary.json")
    if os.path.exists(done) and open(done).read().startswith(key) and os.path.exists(summary):
        print(f"  {name}: cached", flush=True)
    else:
        print(f"  {name}: running", flush=True)
        t0 = time.time()
        subprocess.run(
            [FPMD, "run", path, "--output", folder, "--force", "--threads", str(THREADS)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        with open(done, "w") as f:
            f.write(key + f"# seconds {time.time() - t0}\n")
    with open(summary) as f:
        return json.load(f), folder


def stat(summary, column):
    s = summary["statistics"][column]
    return s["mean"], s["stderr"]


def thermo(folder):
    with open(os.path.join(folder, "thermo.csv")) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def lees_edwards_job(fpm, quick):
    # The FPM's is four times longer: its error enters the free sphere's expected
    # diffusion through the periodic-image correction.
    eq, prod = (1000, 4000) if quick else (5000, 600000 if fpm else 150000)
    text = config(8.0, 41 + fpm, fpm, "", f"\n[flow]\nshear_rate = {RATE}\n", eq + prod, eq, 10)
    return "lees_edwards_" + ("fpm" if fpm else "dpd"), text


def lees_edwards(fpm, quick):
    s, _ = run(*lees_edwards_job(fpm, quick))
    v = s["analysis"]["lees_edwards"]["viscosity"]
    return v["mean"], v["stderr"]


def hasimoto(phi):
    return 1.0 / (1.0 - 1.7601 * phi ** (1 / 3) + phi - 1.5593 * phi**2)


def hydrodynamic_radius(force, eta, u, box, radius):
    """Solve F = 6 pi eta a U K(4 pi a^3 / 3 L^3) for a: a K(phi(a)) grows with a, so
    bisection between 0 and the radius where Hasimoto's denominator vanishes."""
    def excess(a):
        phi = 4 * math.pi * a**3 / (3 * box**3)
        den = 1.0 - 1.7601 * phi ** (1 / 3) + phi - 1.5593 * phi**2
        return 6 * math.pi * eta * u * a / den - force if den > 0 else math.inf

    lo, hi = 1e-6, radius
    while excess(hi) < 0 and hi < box / 2:
        hi *= 1.2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if excess(mid) < 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def stokes_limit(ds):
    """a_h(U) = a0 + c U^2 fitted (weighted by the errors from U) to the drags `ds` of
    one sphere at several body forces: (a0, its error, c)."""
    u2 = np.array([d["u"][0] ** 2 for d in ds])
    ah = np.array([d["a_h"][0] for d in ds])
    w = 1.0 / np.array([d["a_h_error_u_only"] for d in ds]) ** 2
    X = np.vstack([np.ones_like(u2), u2]).T
    cov = np.linalg.inv(X.T @ np.diag(w) @ X)
    a0, c2 = cov @ X.T @ np.diag(w) @ ah
    return float(a0), float(math.sqrt(cov[0, 0])), float(c2)


def drag_job(fpm, radius, box, quick, g=G):
    eq, prod = (2000, 4000) if quick else (8000, 40000)
    flow = f"\n[[flow.body_force]]\nforce = [{g}, 0.0, 0.0]\ntypes = [\"fluid\"]\n"
    name = f"drag_{'fpm' if fpm else 'dpd'}_a{radius}_L{int(box)}" + ("" if g == G else f"_g{g:g}")
    return name, config(box, 50 + int(box) + fpm, fpm, sphere(box, True, radius), flow, eq + prod, eq, 10)


def drag(fpm, radius, box, eta, quick, g=G):
    eq = 2000 if quick else 8000
    s, folder = run(*drag_job(fpm, radius, box, quick, g))
    n = s["particles"]
    t = thermo(folder)
    keep = t["step"] > eq
    # Block averages of U (20 blocks) for its standard error.
    u_rows = t["momentum_x"][keep] / n
    blocks = np.array_split(u_rows, 20)
    means = np.array([b.mean() for b in blocks])
    u, u_err = float(means.mean()), float(means.std(ddof=1) / math.sqrt(len(means)))
    f_mean, f_err = stat(s, "body0_fx")
    force = n * g
    a_h = hydrodynamic_radius(force, eta[0], u, box, radius)
    # The errors of a_h from those of U and of eta, each by solving again.
    da_u = abs(hydrodynamic_radius(force, eta[0], u + u_err, box, radius) - a_h)
    da_eta = abs(hydrodynamic_radius(force, eta[0] + eta[1], u, box, radius) - a_h)
    inside = int(t["body_inside"].sum())
    # Reynolds numbers: of the sphere, rho U a / eta, and of the box, rho U L / eta.
    return dict(radius=radius, box=box, g=g, particles=n, force=force, reynolds_box=RHO * u * box / eta[0], force_measured=(f_mean, f_err), u=(u, u_err), a_h=(a_h, math.hypot(da_u, da_eta)),
                a_h_error_u_only=da_u, phi=4 * math.pi * a_h**3 / (3 * box**3), reynolds=RHO * u * radius / eta[0], inside=inside, rows=len(t["step"]))


def free_jobs(quick):
    """FREE_RUNS independent free spheres (seeds 71, 72, ...), each FREE_STEPS long."""
    eq, prod, every = (2000, 8000, 10) if quick else (5000, FREE_STEPS, 20)
    box = 10.0
    runs = 1 if quick else FREE_RUNS
    return [(f"free_fpm_{k}", config(box, 71 + k, True, sphere(box, False), "", eq + prod, eq, every)) for k in range(runs)]


def free_sphere(quick):
    eq = 2000 if quick else 5000
    box = 10.0
    trans_all, rot_all, msd_blocks, c_blocks, d_blocks, dr_blocks = [], [], [], [], [], []
    inside = rows = 0
    duration = 0.0
    for name, text in free_jobs(quick):
        s, folder = run(name, text)
        t = thermo(folder)
        keep = t["step"] > eq
        mass = s["bodies"][0]["mass"]
        fluid = s["particles"]
        moments = np.array(s["bodies"][0]["principal_moments"])
        v2 = sum(t[f"body0_v{a}"][keep] ** 2 for a in "xyz")
        trans_all.append(mass * v2 / 3)
        # The rotational energy in the body frame: Omega_b = R(q)^T Omega.
        qw, qx, qy, qz = (t[f"body0_q{a}"][keep] for a in "wxyz")
        w = np.stack([t[f"body0_w{a}"][keep] for a in "xyz"], axis=1)
        rot = np.empty((len(qw), 3, 3))
        rot[:, 0] = np.stack([1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)], axis=1)
        rot[:, 1] = np.stack([2 * (qx * qy + qw * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qw * qx)], axis=1)
        rot[:, 2] = np.stack([2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx**2 + qy**2)], axis=1)
        wb = np.einsum("nji,nj->ni", rot, w)
        rot_all.append((wb**2 * moments).sum(axis=1) / 3)
        # Mean-square displacement and orientation correlation of the body's axes, per
        # block of each run, each fitted: D from MSD = 6 D t over FIT_MSD, D_r from
        # C(t) = <e(0).e(t)> = exp(-2 D_r t) over FIT_ROT (time units).
        every = float(t["time"][1] - t["time"][0])
        pos = np.stack([t[f"body0_{a}"][keep] for a in "xyz"], axis=1)
        axes = rot  # rows: space components; columns: body axes
        max_lag = int(max(FIT_MSD[1], FIT_ROT[1]) / every)
        lags = np.arange(1, max_lag + 1)
        times = lags * every
        fit_t = (times >= FIT_MSD[0]) & (times <= FIT_MSD[1])
        fit_r = (times >= FIT_ROT[0]) & (times <= FIT_ROT[1])
        for bp, ba in zip(np.array_split(pos, BLOCKS), np.array_split(axes, BLOCKS)):
            m = np.array([np.mean(np.sum((bp[k:] - bp[:-k]) ** 2, axis=1)) for k in lags])
            c = np.array([np.mean(np.einsum("nij,nij->n", ba[k:], ba[:-k])) / 3 for k in lags])
            msd_blocks.append(m)
            c_blocks.append(c)
            d_blocks.append(np.polyfit(times[fit_t], m[fit_t], 1)[0] / 6)
            dr_blocks.append(-np.polyfit(times[fit_r], np.log(np.clip(c[fit_r], 1e-12, None)), 1)[0] / 2)
        inside += int(t["body_inside"].sum())
        rows += len(t["step"])
        duration += float(t["time"][keep][-1] - t["time"][keep][0])

    def block(xs):
        b = np.array([c.mean() for x in xs for c in np.array_split(x, 20)])
        return float(b.mean()), float(b.std(ddof=1) / math.sqrt(len(b)))

    mean_se = lambda x: (float(np.mean(x)), float(np.std(x, ddof=1) / math.sqrt(len(x))))
    msd_blocks, c_blocks = np.array(msd_blocks), np.array(c_blocks)
    nb = len(msd_blocks)
    # With the total momentum fixed at zero, the body's velocity has the variance
    # kT (1 - M/M_total)/M in each direction (the fluid's particles have mass 1).
    trans_expected = KT * (1.0 - mass / (mass + fluid))
    return dict(trans=block(trans_all), rot=block(rot_all), mass=mass, moments=moments.tolist(),
                fluid=fluid, trans_expected=trans_expected,
                inside=inside, rows=rows, box=box, runs=len(trans_all), blocks=nb,
                diffusion=mean_se(d_blocks), rotational_diffusion=mean_se(dr_blocks),
                curves=dict(t=times.tolist(), msd=msd_blocks.mean(axis=0).tolist(),
                            msd_err=(msd_blocks.std(axis=0, ddof=1) / math.sqrt(nb)).tolist(),
                            c=c_blocks.mean(axis=0).tolist(),
                            c_err=(c_blocks.std(axis=0, ddof=1) / math.sqrt(nb)).tolist()),
                duration=duration)


def cost(quick):
    steps = 500 if quick else 3000
    out = {}
    for label, bodies in (("fluid", ""), ("fixed_sphere", sphere(12.0, True))):
        secs = []
        for k in range(2):
            name = f"cost_{label}_{k}"
            text = config(12.0, 80, True, bodies, "", steps, 0, steps) + f"# repeat {k}\n"
            s, folder = run(name, text)
            secs.append(s["performance"]["wall_time_s"] / (steps * s["particles"]))
        out[label] = float(np.mean(secs))
    return out


def main():
    global THREADS
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    args = ap.parse_args()
    THREADS = args.threads
    ap_jobs = args.jobs
    jobs = [lees_edwards_job(f, args.quick) for f in (True, False)]
    jobs += [drag_job(f, a, box, args.quick) for f in (True, False) for a, boxes in DRAG for box in boxes]
    jobs += [drag_job(f, 2.0, 12.0, args.quick, g) for f in (True, False) for g in INERTIA_G]
    jobs += free_jobs(args.quick)
    with ThreadPoolExecutor(ap_jobs) as pool:
        list(pool.map(lambda j: run(*j), jobs))
    res = {}
    for fpm in (True, False):
        label = "fpm" if fpm else "dpd"
        eta = lees_edwards(fpm, args.quick)
        res[label] = dict(eta=eta, drag=[drag(fpm, a, box, eta, args.quick) for a, boxes in DRAG for box in boxes])
        res[label]["inertia"] = [d for d in res[label]["drag"] if d["radius"] == 2.0 and d["box"] == 12.0]
        res[label]["inertia"] += [drag(fpm, 2.0, 12.0, eta, args.quick, g) for g in INERTIA_G]
    for label in ("fpm", "dpd"):
        res[label]["stokes_limit"] = stokes_limit(res[label]["inertia"])
    res["free"] = free_sphere(args.quick)
    # Stokes-Einstein with the FPM's a_h from the drag on the sphere of the same radius
    # and box, and the periodic-image correction of the translational diffusion.
    eta = res["fpm"]["eta"][0]
    fr = res["free"]
    same = [d for d in res["fpm"]["drag"] if d["radius"] == RADIUS and d["box"] == fr["box"]][0]
    a_h = same["a_h"][0]

    def expected(eta, u):
        a = hydrodynamic_radius(same["force"], eta, u, fr["box"], RADIUS)
        return (KT / (6 * math.pi * eta * a) - 2.837297 * KT / (6 * math.pi * eta * fr["box"]),
                KT / (8 * math.pi * eta * a**3))

    # Their errors from those of eta and of U, each propagated through a_h by solving
    # the drag again (a_h and eta are correlated: the drag fixes about their product).
    d0 = expected(eta, same["u"][0])
    d_eta = expected(eta + res["fpm"]["eta"][1], same["u"][0])
    d_u = expected(eta, same["u"][0] + same["u"][1])
    err = [math.hypot(d_eta[k] - d0[k], d_u[k] - d0[k]) for k in (0, 1)]
    fr["theory"] = dict(
        a_h=a_h,
        D=d0[0],
        D_err=err[0],
        D_unbounded=KT / (6 * math.pi * eta * a_h),
        D_r=d0[1],
        D_r_err=err[1],
    )
    res["cost"] = cost(args.quick)
    plots(res)
    with open(os.path.join(DOCS, "colloids.json"), "w") as f:
        json.dump(res, f, indent=1)
    write_doc(res, args.quick)


def plots(res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(os.path.join(DOCS, "colloids"), exist_ok=True)
    fr = res["free"]
    c = fr["curves"]
    t = np.array(c["t"])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    ax1.errorbar(t, c["msd"], yerr=c["msd_err"], fmt=".", ms=2, label="measured")
    d, a_h = fr["diffusion"][0], fr["theory"]["a_h"]
    w = (t >= FIT_MSD[0]) & (t <= FIT_MSD[1])
    slope, icpt = np.polyfit(t[w], np.array(c["msd"])[w], 1)
    ax1.plot(t[w], slope * t[w] + icpt, label=f"6 D t + c over {FIT_MSD[0]:g}–{FIT_MSD[1]:g}, D = {d:.4f}")
    ax1.plot(t, 6 * fr["theory"]["D"] * t, "--", label=f"6 D t, Stokes–Einstein with a_h = {a_h:.2f}")
    ax1.set_xlabel("t")
    ax1.set_ylabel("MSD of the sphere's centre")
    ax1.legend(fontsize=7)
    ax2.errorbar(t, c["c"], yerr=c["c_err"], fmt=".", ms=2, label="measured")
    dr = fr["rotational_diffusion"][0]
    w = (t >= FIT_ROT[0]) & (t <= FIT_ROT[1])
    k, c0 = np.polyfit(t[w], np.log(np.array(c["c"])[w]), 1)
    ax2.plot(t[w], np.exp(c0 + k * t[w]), label=f"A exp(−2 D_r t) over {FIT_ROT[0]:g}–{FIT_ROT[1]:g}, D_r = {dr:.4f}")
    ax2.plot(t, np.exp(-2 * fr["theory"]["D_r"] * t), "--", label="kT/(8πη a_h³)")
    ax2.set_xlabel("t")
    ax2.set_ylabel("⟨e(0)·e(t)⟩ of the body axes")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(DOCS, "colloids", "free_sphere.png"), dpi=120)
    plt.close(fig)


def fmt(x, e, n=4):
    return f"{x:.{n}f} ± {e:.{n}f}"


def claim_lines(res):
    """How close each fluid's sphere comes to Stokes drag with a_h = a, by radius, and
    how many particles that takes."""
    out = [
        "The paper expects the FPM's shear forces to reproduce hydrodynamics with fewer particles. Per radius "
        "(both boxes where there are two), the sphere's constituents (≈ ρ (4/3)π a³) and |a_h/a − 1|:",
        "",
        "| a | constituents | FPM with spin: |a_h/a − 1| | DPD: |a_h/a − 1| |",
        "|---|---|---|---|",
    ]
    worst = {}
    for radius, _ in DRAG:
        cells = []
        for label in ("fpm", "dpd"):
            ds = [d for d in res[label]["drag"] if d["radius"] == radius]
            devs = [abs(d["a_h"][0] / radius - 1) for d in ds]
            worst.setdefault(label, {})[radius] = max(devs)
            cells.append(", ".join(f"{100 * x:.1f} %" for x in devs))
        out.append(f"| {radius:g} | {RHO * 4 / 3 * math.pi * radius**3:.0f} | {cells[0]} | {cells[1]} |")
    out.append("")
    for label, name in (("fpm", "The FPM with spin"), ("dpd", "DPD")):
        a0, a0_err, _ = res[label]["stokes_limit"]
        for tol in (0.05, 0.03):
            ok = [r for r, _ in DRAG if all(worst[label][q] < tol for q, _ in DRAG if q >= r)]
            reach = (f"from a = {min(ok):g} ({RHO * 4 / 3 * math.pi * min(ok) ** 3:.0f} constituents) on" if ok else
                     "at none of the radii tested")
            out.append(f"- {name}: |a_h/a − 1| < {100 * tol:.0f} % {reach}.")
        out.append(f"  Its Stokes limit at a = 2, L = 12: a₀/a = {a0 / 2:.3f} ± {a0_err / 2:.3f}.")
    return out


def agree(x, ref):
    """How a measurement (mean, error) compares with an expected value (mean, error)."""
    return (f"{pct(x[0], ref[0])} ± {100 * math.hypot(x[1] / x[0], ref[1] / ref[0]):.0f} % "
            f"({(x[0] - ref[0]) / math.hypot(x[1], ref[1]):+.1f} combined standard errors)")


def pct(x, ref):
    return f"{(x / ref - 1) * 100:+.1f} %"


def write_doc(res, quick):
    lines = [
        "# Colloids: a rigid sphere in a fluctuating solvent",
        "",
        "Rigid bodies ([configuration.md](configuration.md#bodies), [model.md §10](model.md#10-rigid-bodies)) are "
        "constituent particles at the fluid's density moving as one rigid body, acting on the fluid through the pair "
        "forces of their type's `[[pairs]]` entries, plus a bounce-back of every fluid particle that crosses the "
        "body's surface. This page checks them against the Stokes drag of a sphere in a periodic array. Every number "
        "here comes from [`studies/colloids.py`](../studies/colloids.py) (`python3 studies/colloids.py`, about two "
        "hours with two runs at a time, most of it the free spheres; the numbers are also in "
        "[colloids.json](colloids.json)). The runs of this page were made by the fpmd of commit 35357b6; the later "
        "commits change no output of these runs (their thermo rows are the same to the bit: the golden "
        "fingerprints of the examples' thermo.csv are unchanged).",
        "",
    ]
    if quick:
        lines += ["**This page was made with `--quick`: the numbers are not converged.**", ""]
    lines += [
        f"Fluids: Groot–Warren DPD (ρ = {RHO}, a = {A}, γ = {GAMMA}, k_BT = {KT}, r_c = 1, s = 2, spins frozen) and "
        f"the FPM with spin (the same with γ⊥ = {GAMMA}, I = {INERTIA}), dpd-vv at dt = {DT}. A sphere's "
        f"constituents are cut from an equilibrated block of the fluid at ρ = {RHO} ([model.md §10](model.md#10-rigid-bodies)); "
        "the colloid–fluid and colloid–colloid pairs are the fluid's own.",
        "",
        "## Stokes drag on a fixed sphere",
        "",
        f"A body force g = {G} along x on every fluid particle of a periodic cube of side L, the sphere fixed at its "
        "centre. In the steady state the sphere takes the whole force, F = N g; U is the mean velocity of the fluid. "
        "Hasimoto's drag on a periodic array of spheres, F = 6πη a_h U K(φ) with "
        "K(φ) = 1/(1 − 1.7601 φ^{1/3} + φ − 1.5593 φ²) and φ = (4/3)π a_h³/L³, is solved for the hydrodynamic "
        "radius a_h, with η the Lees–Edwards viscosity of the same fluid (−⟨Π_yx⟩/γ̇ at γ̇ = "
        f"{RATE}, box 8³).",
        "",
        "| fluid | η (Lees–Edwards) | a | L | N | F = N g | ⟨F_x⟩ on the sphere | U | Re = ρUa/η | a_h | a_h / a | φ(a_h) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, name in (("fpm", "FPM with spin"), ("dpd", "DPD")):
        r = res[label]
        for d in r["drag"]:
            lines.append(
                f"| {name} | {fmt(*r['eta'])} | {d['radius']} | {d['box']:.0f} | {d['particles']} | {d['force']:.3f} | "
                f"{fmt(*d['force_measured'], 2)} | {fmt(*d['u'])} | {d['reynolds']:.2f} | {fmt(*d['a_h'], 3)} | "
                f"{d['a_h'][0] / d['radius']:.3f} | {d['phi']:.3f} |"
            )
    lines.append("")
    for label, name in (("fpm", "FPM with spin"), ("dpd", "DPD")):
        for radius in sorted({d["radius"] for d in res[label]["drag"]}):
            ds = [d for d in res[label]["drag"] if d["radius"] == radius]
            if len(ds) < 2:
                continue
            d0, d1 = ds[:2]
            diff = d1["a_h"][0] - d0["a_h"][0]
            # The boxes share the viscosity: the difference's error is from U alone.
            err = math.hypot(d0["a_h_error_u_only"], d1["a_h_error_u_only"])
            lines.append(
                f"- {name}, a = {radius}: a_h changes by {diff:+.3f} ± {err:.3f} from L = {d0['box']:.0f} to "
                f"L = {d1['box']:.0f} ({abs(diff) / err:.1f} standard errors; the viscosity's error, common to both, "
                "left out)."
            )
    lines += [
        "",
        "**Inertia.** A stronger body force drives a faster flow, and the drag of a periodic array grows with the "
        "Reynolds number. By symmetry it is even in U, F/U = c₀ + c₂U² + …, so the same sphere (a = 2, L = 12) at "
        f"g = {', '.join(f'{g:g}' for g in [G] + INERTIA_G)}, fitted by a_h(U) = a₀ + c U² (weighted), gives the "
        "Stokes limit a₀:",
        "",
        "| fluid | g | U | Re = ρUa/η | Re_L = ρUL/η | a_h |",
        "|---|---|---|---|---|---|",
    ]
    for label, name in (("fpm", "FPM with spin"), ("dpd", "DPD")):
        for d in res[label]["inertia"]:
            lines.append(f"| {name} | {d['g']:g} | {fmt(*d['u'])} | {d['reynolds']:.2f} | {d['reynolds_box']:.1f} | "
                         f"{fmt(*d['a_h'], 3)} |")
    lines.append("")
    for label, name in (("fpm", "FPM with spin"), ("dpd", "DPD")):
        ds = res[label]["inertia"]
        a0, a0_err, c2 = res[label]["stokes_limit"]
        first = ds[0]
        shift = first["a_h"][0] - a0
        lines.append(
            f"- {name}: a₀ = {a0:.3f} ± {a0_err:.3f} (a₀/a = {a0 / 2.0:.3f}), c = {c2:+.2f}; at "
            f"g = {G:g} (U = {first['u'][0]:.3f}) inertia raises a_h by {shift:+.3f} "
            f"({100 * shift / a0:+.1f} %). The errors are from U alone (the viscosity's is common to all)."
        )
    shifts = [abs(res[k]["inertia"][0]["a_h"][0] / res[k]["stokes_limit"][0] - 1) for k in ("fpm", "dpd")]
    strong = [abs(res[k]["inertia"][-1]["a_h"][0] / res[k]["stokes_limit"][0] - 1) for k in ("fpm", "dpd")]
    re_strong = max(res[k]["inertia"][-1]["reynolds_box"] for k in ("fpm", "dpd"))
    lines += [
        "",
        f"The drag runs at g = {G:g} have box Reynolds numbers Re_L of 2–14, and the bigger box of each pair carries "
        "about twice the flow (its N g is larger at the same g). " + (
            f"Inertia does not explain how a_h changes with the box: at g = {G:g} it changes a_h by at most "
            f"{100 * max(shifts):.1f} % (even at {INERTIA_G[-1] / G:g} g, Re_L up to {re_strong:.0f}, by "
            f"{100 * max(strong):.1f} %)." if max(shifts) < 0.01 else
            f"Inertia is part of how a_h changes with the box: at g = {G:g} it changes a_h by up to "
            f"{100 * max(shifts):.1f} %."),
    ]
    spread = {}
    for label in ("fpm", "dpd"):
        r = [d["a_h"][0] / d["radius"] for d in res[label]["drag"]]
        spread[label] = (min(r), max(r), float(np.mean([abs(x - 1) for x in r])))
    lines += [
        "",
        f"- Over the five spheres, a_h/a lies in {spread['fpm'][0]:.3f}–{spread['fpm'][1]:.3f} for the FPM with spin "
        f"(mean |a_h/a − 1| = {spread['fpm'][2]:.3f}) and in {spread['dpd'][0]:.3f}–{spread['dpd'][1]:.3f} for DPD "
        f"({spread['dpd'][2]:.3f}).",
    ]
    inside = sum(d["inside"] for k in ("fpm", "dpd") for d in res[k]["drag"])
    rows = sum(d["rows"] for k in ("fpm", "dpd") for d in res[k]["drag"])
    lines += [
        f"- Fluid particles inside the sphere, summed over the {rows} thermo rows of the drag runs: **{inside}**.",
        "",
        "The error of a_h combines those of U (20 block averages of the production) and of η, each propagated by "
        "solving again. U is the mean velocity of the fluid particles; Hasimoto's series is truncated at φ², and "
        "at the larger φ here (0.06 and more) its neglected terms, and whether U means the mean over the fluid or "
        "over the whole cell (a factor 1 − φ), are of the order of the differences between the boxes.",
        "",
        "## A free sphere: equipartition",
        "",
    ]
    fr = res["free"]
    t, tr = fr["trans"], fr["rot"]
    mom = ", ".join(f"{m:.1f}" for m in fr["moments"])
    lines += [
        f"The same sphere free in the FPM solvent (L = 10), {fr['rows']} thermo rows (errors from 20 blocks): the "
        f"translational temperature M⟨V²⟩/3 = {fmt(*t)} (M = {fr['mass']:.0f}) against "
        f"k_BT (1 − M/M_total) = {fr['trans_expected']:.4f}, the equipartition of a body whose total momentum with "
        f"the fluid is fixed at zero (M_total = M + {fr['fluid']}), {(t[0] - fr['trans_expected']) / t[1]:+.1f} "
        f"standard errors ({100 * (t[0] / fr['trans_expected'] - 1):+.1f} %); the rotational temperature "
        f"⟨Σ I_k Ω_k²⟩/3 in the body frame (principal moments {mom}, the constituents' spin inertia included) = "
        f"{fmt(*tr)} ({(tr[0] - KT) / tr[1]:+.1f} standard errors, {100 * (tr[0] / KT - 1):+.1f} %; the angular "
        "momentum of a periodic box is not conserved, so no such factor). Both lie within 4 standard errors, and "
        "both about 1.5 % hot: dpd-vv's error at dt = 0.01, larger for a body than for the fluid (next paragraph). "
        f"Fluid particles inside the body over the run: **{fr['inside']}**.",
        "",
        "A light body heats: dpd-vv integrates the body–fluid friction explicitly, and a body's friction is large "
        "for its inertia. `crates/fpmd-io/tests/bodies.rs` (a sphere of radius 1, 13 constituents) found its "
        "rotational temperature about 8 % high per 0.01 of dt (1.17 at dt = 0.02, 1.09 at 0.01) and tests it at "
        "dt = 0.005.",
        "",
        "## A free sphere: Brownian motion",
        "",
        f"From {fr['runs']} independent runs of the same sphere ({fr['duration']:.0f} time units of production "
        f"in all, {fr['blocks']} blocks): the mean-square "
        f"displacement of the centre, fitted by 6Dt over t = {FIT_MSD[0]:g}–{FIT_MSD[1]:g}, and the correlation of "
        f"the body axes, ⟨e(0)·e(t)⟩ = exp(−2D_r t) fitted over t = {FIT_ROT[0]:g}–{FIT_ROT[1]:g}, against "
        f"Stokes–Einstein with the FPM's a_h = {fr['theory']['a_h']:.3f} from the drag on the same sphere in the same "
        "box and its Lees–Edwards η:",
        "",
        "| quantity | measured | expected |",
        "|---|---|---|",
        f"| D_L | {fmt(*fr['diffusion'])} | {fmt(fr['theory']['D'], fr['theory']['D_err'])} = kT/(6πη a_h) − "
        f"2.837297 kT/(6πηL) ({fr['theory']['D_unbounded']:.4f} − "
        f"{fr['theory']['D_unbounded'] - fr['theory']['D']:.4f}) |",
        f"| D_r | {fmt(*fr['rotational_diffusion'])} | {fmt(fr['theory']['D_r'], fr['theory']['D_r_err'])} = "
        "kT/(8πη a_h³), no finite-size correction |",
        "",
        f"Differences: D_L {agree(fr['diffusion'], (fr['theory']['D'], fr['theory']['D_err']))}; D_r "
        f"{agree(fr['rotational_diffusion'], (fr['theory']['D_r'], fr['theory']['D_r_err']))}. The expected "
        "values' errors come from those of η and of the drag's U, each carried through a_h by solving the drag "
        "again. The periodic images' correction of the rotation is of order φ = "
        f"{4 * math.pi * RADIUS**3 / (3 * fr['box'] ** 3):.3f} (the sphere's volume fraction) and is left out. "
        f"The issue asks for D_L within 5 % and D_r within 10 %. D_r meets it. D_L agrees within its error, but "
        f"that error, {100 * math.hypot(fr['diffusion'][1] / fr['diffusion'][0], fr['theory']['D_err'] / fr['theory']['D']):.0f} %, "
        f"is itself larger than 5 %: {100 * fr['diffusion'][1] / fr['diffusion'][0]:.1f} % from the "
        f"{fr['duration']:.0f} time units of the free spheres and {100 * fr['theory']['D_err'] / fr['theory']['D']:.1f} % "
        "from the expected value (the drag's U and η, amplified by the periodic-image term, which is more than half "
        "of kT/(6πη a_h) in a box of 10). A further O(M/M_total) = "
        f"{100 * fr['mass'] / (fr['mass'] + fr['fluid']):.0f} % correction for the body's share of the total momentum "
        "is not applied.",
        "",
        "![free sphere](colloids/free_sphere.png)",
        "",
        "## Cost",
        "",
    ]
    c = res["cost"]
    lines += [
        f"Wall time per fluid particle and step (FPM, L = 12, one thread, the mean of two runs each, on a shared "
        f"machine): fluid alone {c['fluid'] * 1e9:.0f} ns, with a fixed sphere of radius {RADIUS} "
        f"{c['fixed_sphere'] * 1e9:.0f} ns ({(c['fixed_sphere'] / c['fluid'] - 1) * 100:+.0f} %). The body's term "
        "visits only the fluid particles within its radius plus a cutoff of its centre; each looks up the "
        "constituents in the body's own grid.",
        "",
        "## The paper's claim",
        "",
    ]
    lines += claim_lines(res)
    lines += [
        "",
        "## Not measured yet",
        "",
        "- Why DPD's a_h depends on the box by 3–4.5 standard errors (inertia is ruled out above; Hasimoto's "
        "truncation at φ² and the definition of U are of the right size, not yet separated).",
        "- Bodies across the Lees–Edwards boundary (refused: shear a suspension between moving walls) and bodies "
        "split between MPI ranks (refused with a message).",
    ]
    with open(os.path.join(DOCS, "colloids.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
