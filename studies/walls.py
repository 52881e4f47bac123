#!/usr/bin/env python3
"""Solid walls (issue 31): Couette, slit Poiseuille and pipe flow against the
Lees-Edwards viscosity of the same fluid, the structure next to the wall, the
bounce-back's penetration count, the FPM spin, and the cost of walls.

Fluids: Groot-Warren DPD (rho = 3, a = 25, gamma = 4.5, kT = 1, r_c = 1, s = 2, spins
frozen) and the FPM with spin (the same with gamma_perp = 4.5, I = 0.1); dpd-vv at
dt = 0.01 for every run. Walls are 10 cutoffs apart (y = 0 and y = 10), a pipe has
radius 5; the wall-fluid pair is the fluid's own.

  1. Couette (DPD): walls at v_x = -2.5 and +2.5 (nominal shear rate 0.5). The bulk
     profile (slabs more than one cutoff from the walls) is fitted by a line; the
     slip length b at each wall is how far beyond the surface the line reaches the
     wall's velocity; eta = (F_x / A) / (dv_x/dy) from each wall's force on the fluid
     (thermo.csv wall0_fx, wall1_fx, written every step, so that their mean is the
     time average of the momentum the walls transfer). Again with twice the
     fluid-wall friction (gamma = 9), for its slip; and with a transverse fluid-wall
     friction (gamma_perp = 4.5), four independent runs of 600 time units whose spread
     gives the errors of b and eta. The slit, pipe and rest runs of DPD are repeated
     with that wall friction too.
  2. Lees-Edwards viscosity -<Pi_yx>/gamma_dot of the same fluid at gamma_dot = 0.5
     (summary.json), for DPD and the FPM, 3000 time units each.
  3. Slit Poiseuille (FPM with spin, and DPD): walls at rest, body force g = 0.05; the
     profile outside one cutoff of the walls is fitted by
     v = (n g / 2 eta)(y - y0)(H - y0 - y) (n the bulk density); b = -y0. The mean spin
     is compared with half the vorticity, omega_z = -(1/2) dv_x/dy, of the fitted
     parabola.
  4. Pipe (DPD): radius 5 along x, g = 0.05. The slab profile along y averages v_x
     over the chord of the pipe at that height; for v = (n g / 4 eta)(R^2 - r^2) the
     chord's mean is (n g / 6 eta)(R^2 - (y - c)^2), fitted for eta and R. The radial
     profile (rings 0.25 wide about the axis, from trajectory.xyz every 100 steps) is
     fitted by v = A - (n g / 4 eta) r^2 directly, A = (n g / 4 eta)(R + b)^2 holding
     the slip b. Once with the default frozen particles (equilibrated) and once with
     structure = "random", to tell the fit, the slip and the layering apart; and
     pipes of radius 6.5 and 8 (boxes 6 x 15 x 15 and 6 x 18 x 18), for the size.
  5. At rest between still walls (DPD): the density and temperature profiles, with
     the equilibrated frozen particles and with random ones.
  6. Cost: steps of the same fluid (N = 1800) with walls and in a periodic box.

The Couette and rest runs write thermo.csv every step (the slit and pipe runs every 10th,
to halve their cost: a row computes the virial); its wall_inside column counts the
particles inside a wall at the end of that step, and the study adds them up.

    cargo build --release -p fpmd
    python3 studies/walls.py --threads 1  # about 90 minutes on one core of a busy machine
    python3 studies/walls.py --quick    # a smoke test (numbers not converged)

Needs numpy and matplotlib. FPMD names the binary (default target/release/fpmd);
--threads (default 2). Runs are kept under studies/runs/walls/ and reused when their
configuration and the fpmd binary are unchanged. Writes docs/walls.md, docs/walls.json
and the plots in docs/walls/.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
from studylib import file_digest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
RUNS = os.path.join(ROOT, "studies", "runs", "walls")
DOCS = os.path.join(ROOT, "docs")
PLOTS = os.path.join(DOCS, "walls")

RHO, KT, A, GAMMA = 3.0, 1.0, 25.0, 4.5
INERTIA = 0.1
DT = 0.01
LX, H, LZ = 10.0, 10.0, 6.0
V_WALL = 2.5
RATE = 2 * V_WALL / H
G = 0.05
RADIUS = 5.0
PIPE_BOX = [6.0, 12.0, 12.0]
BINS = 40
THREADS = 2
# The fluid-wall friction that holds DPD's slip under 0.1 r_c: transverse DPD at the
# wall (the spins still frozen). Measured beside the fluid's own central friction.
TRANSVERSE = f"gamma_par = {GAMMA}, gamma_perp = {GAMMA}"
# Lees-Edwards production (steps): long enough for its viscosity to about 0.5 %.
LE_PROD = 300000
# The long Couette flow with the transverse wall friction: independent runs (seeds),
# each this many production steps; their spread gives the errors of b and eta.
LONG_RUNS, LONG_PROD = 4, 60000
# The DPD slit: independent runs, for an error of its eta from their spread.
SLIT_RUNS = 4


def pairs(fpm):
    perp = f", gamma_perp = {GAMMA}" if fpm else ""
    text = ""
    for t in (["fluid", "fluid"], ["fluid", "wall"]):
        text += f"""
[[pairs]]
types = {json.dumps(t)}
cutoff = 1.0
conservative = {{ kind = "dpd", a = {A} }}
dissipation = {{ kind = "friction", gamma_par = {GAMMA}{perp} }}
"""
    return text + """
[[pairs]]
types = ["wall", "wall"]
cutoff = 1.0
conservative = { kind = "none" }
dissipation = { kind = "none" }
"""


def config(box, boundary, seed, fpm, walls, flow, steps, equilibration, thermo_every, profile_axis="y"):
    inertia = INERTIA if fpm else '"frozen"'
    return f"""version = 1

[system]
dimension = 3
box = {json.dumps(box)}
boundary = {json.dumps(boundary)}
number_density = {RHO}
kT = {KT}
seed = {seed}

[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}

[[types]]
name = "wall"
mass = 1.0
inertia = "frozen"
count = 0
{pairs(fpm)}
{walls}
[integrator]
kind = "dpd-vv"
timestep = {DT}
{flow}
[analysis]
profile = {{ axis = "{profile_axis}", bins = {BINS}, every = 10 }}

[run]
steps = {steps}
equilibration = {equilibration}
thermo_every = {thermo_every}
checkpoint_every = 1000000000
"""


def plane_walls(v_lower, v_upper):
    return f"""
[[walls]]
axis = "y"
side = "lower"
type = "wall"
velocity = [{v_lower}, 0.0, 0.0]

[[walls]]
axis = "y"
side = "upper"
type = "wall"
velocity = [{v_upper}, 0.0, 0.0]
"""


PIPE = f"""
[[walls]]
shape = "pipe"
axis = "x"
radius = {RADIUS}
type = "wall"
"""

BODY = f"""
[[flow.body_force]]
force = [{G}, 0.0, 0.0]
types = ["fluid"]
"""


def run(name, text):
    """Run `text` (cached by its text and the binary); the summary and the folder."""
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    key = f"{text}\n# fpmd {file_digest(FPMD)} threads {THREADS}\n"
    done = os.path.join(RUNS, name + ".done")
    summary = os.path.join(folder, "summary.json")
    if os.path.exists(done) and open(done).read() == key and os.path.exists(summary):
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
        return json.load(f), folder


def profile(folder):
    with open(os.path.join(folder, "profile.csv")) as f:
        rows = list(csv.DictReader(f))
    axis = list(rows[0].keys())[0]
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}, axis


def inside_total(folder):
    """The particles inside a wall, added up over every step (thermo every step)."""
    total, rows = 0, 0
    with open(os.path.join(folder, "thermo.csv")) as f:
        for r in csv.DictReader(f):
            total += int(float(r["wall_inside"]))
            rows += 1
    return total, rows


def stat(summary, column):
    s = summary["statistics"][column]
    return s["mean"], s["stderr"]


def bulk(p, lo, hi):
    return (p["y"] > lo) & (p["y"] < hi)


def fit_line(y, v, w):
    """Weighted line v = s y + c; (s, c) and their covariance."""
    X = np.vstack([y, np.ones_like(y)]).T
    W = np.diag(w)
    cov = np.linalg.inv(X.T @ W @ X)
    s, c = cov @ X.T @ W @ v
    return s, c, cov


def with_wall_friction(text, wall_friction):
    """`text` with the friction of the fluid-wall pair (DPD) replaced by `wall_friction`
    (e.g. "gamma_par = 9.0"); unchanged for None."""
    if not wall_friction:
        return text
    old = f'types = ["fluid", "wall"]\ncutoff = 1.0\nconservative = {{ kind = "dpd", a = {A} }}\n' \
          f'dissipation = {{ kind = "friction", gamma_par = {GAMMA} }}'
    assert old in text
    return text.replace(old, old.replace(f"gamma_par = {GAMMA}", wall_friction))


def couette(quick, wall_friction=None, name="couette_dpd", runs=1, prod=30000):
    """The Couette flow; `wall_friction` replaces the friction of the fluid-wall pair.
    With `runs` > 1, that many independent runs (seeds 311, 312, ...) of `prod` steps
    each, combined: means over the runs, and errors from their spread."""
    if runs == 1:
        return couette_run(quick, wall_friction, name, 311, prod)
    rs = [couette_run(quick, wall_friction, f"{name}_{k}", 311 + k, prod) for k in range(runs)]
    mean_se = lambda x: (float(np.mean(x)), float(np.std(x, ddof=1) / math.sqrt(len(x))))
    p = dict(rs[0]["profile"])
    for key in ("v_x", "density", "temperature", "stress"):
        p[key] = np.mean([r["profile"][key] for r in rs], axis=0)
    for key in ("v_x_err", "density_err", "temperature_err", "stress_err"):
        p[key] = np.sqrt(np.mean([r["profile"][key] ** 2 for r in rs], axis=0) / len(rs))
    b = [mean_se([r["b"][w] for r in rs]) for w in (0, 1)]
    return dict(
        runs=len(rs), eta_bulk=mean_se([r["eta_bulk"][0] for r in rs]), profile=p,
        slope=mean_se([r["slope"][0] for r in rs]), chi2=float(np.mean([r["chi2"] for r in rs])),
        b=(b[0][0], b[1][0]), b_err=(b[0][1], b[1][1]), b_runs=[r["b"] for r in rs],
        wall_fx=tuple(mean_se([r["wall_fx"][w][0] for r in rs]) for w in (0, 1)),
        stress=mean_se([r["stress"][0] for r in rs]), eta=mean_se([r["eta"][0] for r in rs]),
        eta_runs=[r["eta"] for r in rs], inside=sum(r["inside"] for r in rs), rows=sum(r["rows"] for r in rs),
        particles=rs[0]["particles"], temperature=mean_se([r["temperature"][0] for r in rs]),
        duration=sum(r["duration"] for r in rs),
    )


def couette_run(quick, wall_friction, name, seed, prod):
    eq, prod = (2000, 3000) if quick else (18000, prod)
    text = config([LX, H, LZ], ["periodic", "open", "periodic"], seed, False, plane_walls(-V_WALL, V_WALL), "",
                  eq + prod, eq, 1)
    text = with_wall_friction(text, wall_friction)
    s, folder = run(name, text)
    p, _ = profile(folder)
    m = bulk(p, 1.0, H - 1.0)
    slope, c, cov = fit_line(p["y"][m], p["v_x"][m], 1.0 / p["v_x_err"][m] ** 2)
    slope_err = math.sqrt(cov[0, 0])
    resid = p["v_x"][m] - (slope * p["y"][m] + c)
    chi2 = float(np.sum((resid / p["v_x_err"][m]) ** 2) / (m.sum() - 2))
    b_lower = (c - (-V_WALL)) / slope  # the line reaches -V_WALL at y = -b_lower
    b_upper = (V_WALL - c) / slope - H
    # Their errors from the fit's covariance, as if the slabs were independent (they
    # are not: the slowest shear mode moves them together; see `couette`'s runs).
    grads = (np.array([-(c + V_WALL) / slope**2, 1.0 / slope]), np.array([-(V_WALL - c) / slope**2, -1.0 / slope]))
    b_err_fit = tuple(float(math.sqrt(g @ cov @ g)) for g in grads)
    area = LX * LZ
    f0, e0 = stat(s, "wall0_fx")
    f1, e1 = stat(s, "wall1_fx")
    stress = 0.5 * (f1 - f0) / area
    stress_err = 0.5 * math.hypot(e0, e1) / area
    eta = stress / slope
    eta_err = abs(eta) * math.hypot(stress_err / stress, slope_err / slope)
    inside, rows = inside_total(folder)
    # The bulk's own stress: Pi_yx of the slabs (fluid pairs and kinetic part), whose
    # errors are correlated between slabs (the same flux): their mean error is kept.
    pyx = float(np.mean(p["stress"][m]))
    pyx_err = float(np.mean(p["stress_err"][m]))
    eta_bulk = (-pyx / slope, abs(pyx_err / slope))
    return dict(
        eta_bulk=eta_bulk,
        profile=p, slope=(slope, slope_err), intercept=c, chi2=chi2, b=(b_lower, b_upper), b_err_fit=b_err_fit,
        wall_fx=((f0, e0), (f1, e1)), stress=(stress, stress_err), eta=(eta, eta_err), inside=inside, rows=rows,
        particles=s["particles"], temperature=stat(s, "temperature"), duration=prod * DT,
    )


def lees_edwards(fpm, quick):
    eq, prod = (1000, 3000) if quick else (4000, LE_PROD)
    text = config([LX, H, LZ], "periodic", 312 + fpm, fpm, "", f"\n[flow]\nshear_rate = {RATE}\n", eq + prod, eq, 10)
    s, _ = run("lees_edwards_" + ("fpm" if fpm else "dpd"), text)
    v = s["analysis"]["lees_edwards"]["viscosity"]
    return v["mean"], v["stderr"]


def fit_parabola(y, v, w, y0s, h=H):
    """v = K (y - y0)(h - y0 - y), least squares in K for each y0 of a grid and its
    refinement; the best (K, y0) and K's standard error."""
    best = None
    for _ in range(3):
        for y0 in y0s:
            f = (y - y0) * (h - y0 - y)
            k = np.sum(w * f * v) / np.sum(w * f * f)
            r = np.sum(w * (v - k * f) ** 2)
            if best is None or r < best[0]:
                best = (r, k, y0, math.sqrt(1.0 / np.sum(w * f * f)))
        step = y0s[1] - y0s[0]
        y0s = np.linspace(best[2] - step, best[2] + step, 41)
    return best[1], best[2], best[3], best[0] / (len(y) - 2)


def poiseuille_runs(quick, runs, wall_friction=None):
    """The DPD slit, `runs` independent runs (seeds 318, 319, ...): eta and b as the
    means over the runs, with errors from their spread (the fit of one run treats the
    slabs as independent and understates its error)."""
    rs = [poiseuille(quick, fpm=False, wall_friction=wall_friction, seed=318 + k) for k in range(runs)]
    if runs == 1:
        return rs[0]
    mean_se = lambda x: (float(np.mean(x)), float(np.std(x, ddof=1) / math.sqrt(len(x))))
    out = dict(rs[0])
    out.update(runs=runs, eta=mean_se([r["eta"][0] for r in rs]), b=float(np.mean([r["b"] for r in rs])),
               b_err=mean_se([r["b"] for r in rs])[1], eta_runs=[r["eta"][0] for r in rs], b_runs=[r["b"] for r in rs],
               inside=sum(r["inside"] for r in rs), rows=sum(r["rows"] for r in rs),
               density=float(np.mean([r["density"] for r in rs])), chi2=float(np.mean([r["chi2"] for r in rs])))
    return out


def poiseuille(quick, fpm=True, wall_friction=None, h=H, seed=None):
    """The slit of width `h`; a wider one than H has its equilibration scaled by
    (h/H)^2 (the slowest shear mode) and its body force by H/h (the same largest
    shear rate)."""
    eq, prod = (2000, 3000) if quick else (int(18000 * (h / H) ** 2), 30000)
    seed = seed or (314 if fpm else 318)
    g = G * H / h
    body = BODY.replace(f"force = [{G}, 0.0, 0.0]", f"force = [{g}, 0.0, 0.0]")
    text = config([LX, h, LZ], ["periodic", "open", "periodic"], seed, fpm, plane_walls(0.0, 0.0),
                  body, eq + prod, eq, 10)
    text = with_wall_friction(text, wall_friction)
    name = "poiseuille_" + ("fpm" if fpm else "dpd") + ("_perp" if wall_friction else "") + ("" if h == H else f"_h{h:g}")
    name += "" if seed in (314, 318) else f"_seed{seed}"
    s, folder = run(name, text)
    p, _ = profile(folder)
    m = bulk(p, 1.0, h - 1.0)
    n = float(np.mean(p["density"][m]))
    w = 1.0 / p["v_x_err"][m] ** 2
    k, y0, k_err, chi2 = fit_parabola(p["y"][m], p["v_x"][m], w, np.linspace(-1.0, 1.0, 41), h)
    eta = n * g / (2 * k)
    eta_err = eta * k_err / k
    # Half the vorticity of the fitted parabola, and the spin.
    half_vorticity = -0.5 * k * (h - 2 * p["y"])
    inside, rows = inside_total(folder)
    return dict(
        profile=p, density=n, k=k, y0=y0, chi2=chi2, eta=(eta, eta_err), b=-y0, half_vorticity=half_vorticity,
        inside=inside, rows=rows, wall_fx=(stat(s, "wall0_fx"), stat(s, "wall1_fx")), particles=s["particles"],
    )


def radial_profile(folder, equilibration, radius, box, blocks=10):
    """v_x and the density in rings 0.25 wide about the pipe's axis, from the frames of
    trajectory.xyz after `equilibration` (one per time unit: nearly independent); the
    errors from the spread of `blocks` block means. (r, n, n_err, v, v_err)."""
    edges = np.arange(0.0, radius + 1e-9, 0.25)
    c = 0.5 * box[1]
    sums, counts = [], []
    with open(os.path.join(folder, "trajectory.xyz")) as f:
        while True:
            line = f.readline()
            if not line:
                break
            n = int(line)
            head = f.readline()
            step = int(head.split("Step=")[1].split()[0])
            rows = [f.readline().split() for _ in range(n)]
            if step <= equilibration:
                continue
            a = np.array([[float(r[3]), float(r[4]), float(r[5])] for r in rows])
            r = np.hypot(a[:, 0] - c, a[:, 1] - c)
            k = np.digitize(r, edges) - 1
            ok = (k >= 0) & (k < len(edges) - 1)
            sums.append(np.bincount(k[ok], weights=a[ok, 2], minlength=len(edges) - 1))
            counts.append(np.bincount(k[ok], minlength=len(edges) - 1).astype(float))
    sums, counts = np.array(sums), np.array(counts)
    ring = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2) * box[0]
    per = len(sums) // blocks
    bs = np.array([sums[b * per:(b + 1) * per].sum(0) for b in range(blocks)])
    bc = np.array([counts[b * per:(b + 1) * per].sum(0) for b in range(blocks)])
    v_b, n_b = bs / bc, bc / (per * ring)
    v = sums.sum(0) / counts.sum(0)
    n = counts.sum(0) / (len(sums) * ring)
    err = lambda x: x.std(0, ddof=1) / math.sqrt(blocks)
    return 0.5 * (edges[1:] + edges[:-1]), n, err(n_b), v, err(v_b), len(sums)


def fit_radial(r, v, v_err, n, limit):
    """v = A - K r^2 fitted for r < limit: K = n g / (4 eta), n the density there; eta,
    its error, the radius where v vanishes (R + slip) and chi^2/dof."""
    m = r < limit
    w = 1.0 / v_err[m] ** 2
    X = np.vstack([np.ones(m.sum()), -(r[m] ** 2)]).T
    cov = np.linalg.inv(X.T @ np.diag(w) @ X)
    a0, k = cov @ X.T @ np.diag(w) @ v[m]
    eta = n * G / (4 * k)
    resid = v[m] - X @ np.array([a0, k])
    return eta, eta * math.sqrt(cov[1, 1]) / k, math.sqrt(a0 / k), float(np.sum(w * resid**2) / (m.sum() - 2))


def pipe(quick, structure="equilibrated", radius=RADIUS, wall_friction=None):
    eq, prod = (2000, 3000) if quick else (18000, 30000)
    box = [PIPE_BOX[0], 2 * radius + 2, 2 * radius + 2]
    walls = PIPE.replace('type = "wall"\n', f'type = "wall"\nstructure = "{structure}"\n')
    walls = walls.replace(f"radius = {RADIUS}\n", f"radius = {radius}\n")
    text = config(box, ["periodic", "open", "open"], 315, False, walls, BODY, eq + prod, eq, 10)
    text = with_wall_friction(text, wall_friction)
    text = text.replace("thermo_every = 10\n", "thermo_every = 10\ntrajectory_every = 100\n")
    name = "pipe_dpd" + ("" if structure == "equilibrated" else "_" + structure) + ("_perp" if wall_friction else "")
    s, folder = run(name + ("" if radius == RADIUS else f"_r{radius:g}"), text)
    p, _ = profile(folder)
    c = 0.5 * box[1]
    m = np.abs(p["y"] - c) < radius - 1.0
    n = s["particles"] / (math.pi * radius**2 * box[0])
    w = 1.0 / p["v_x_err"][m] ** 2
    # v = K R^2 - K (y - c)^2: linear in (K R^2, K).
    X = np.vstack([np.ones(m.sum()), -((p["y"][m] - c) ** 2)]).T
    cov = np.linalg.inv(X.T @ np.diag(w) @ X)
    a0, k = cov @ X.T @ np.diag(w) @ p["v_x"][m]
    k_err = math.sqrt(cov[1, 1])
    eta = n * G / (6 * k)
    r_eff = math.sqrt(a0 / k)
    inside, rows = inside_total(folder)
    resid = p["v_x"][m] - X @ np.array([a0, k])
    chi2 = float(np.sum(w * resid**2) / (m.sum() - 2))
    # The same fit within other distances of the axis.
    ranges = {}
    for lim in (3.0, radius - 0.5):
        mm = np.abs(p["y"] - c) < lim
        ww = 1.0 / p["v_x_err"][mm] ** 2
        XX = np.vstack([np.ones(mm.sum()), -((p["y"][mm] - c) ** 2)]).T
        cc = np.linalg.inv(XX.T @ np.diag(ww) @ XX)
        kk = (cc @ XX.T @ np.diag(ww) @ p["v_x"][mm])[1]
        ranges[lim] = (n * G / (6 * kk), n * G / (6 * kk) * math.sqrt(cc[1, 1]) / kk)
    # The radial profile: rings about the axis, from the trajectory.
    rr, nr, nr_err, vr, vr_err, frames = radial_profile(folder, eq, radius, box)
    bulk_r = rr < radius - 1.0
    ring = rr * 0.25
    n_bulk = float(np.sum(nr[bulk_r] * ring[bulk_r]) / np.sum(ring[bulk_r]))
    radial = {lim: fit_radial(rr, vr, vr_err, n_bulk, lim) for lim in (3.0, radius - 1.0, radius - 0.5)}
    near = rr > radius - 1.0
    return dict(radius=radius, profile=p, center=c, k=k, r_eff=r_eff, eta=(eta, eta * k_err / k), chi2=chi2, inside=inside,
                rows=rows, particles=s["particles"], density=n, ranges=ranges,
                radial=dict(r=rr, n=nr, n_err=nr_err, v=vr, v_err=vr_err, frames=frames, n_bulk=n_bulk, fits=radial,
                            density_dev=float(np.max(np.abs(nr[near] / n_bulk - 1))),
                            density_dev_signed=float((nr[near] / n_bulk - 1)[np.argmax(np.abs(nr[near] / n_bulk - 1))])))


def rest(quick, structure="equilibrated", wall_friction=None):
    eq, prod = (1000, 3000) if quick else (4000, 20000)
    walls = plane_walls(0.0, 0.0).replace('type = "wall"\n', f'type = "wall"\nstructure = "{structure}"\n')
    text = config([LX, H, LZ], ["periodic", "open", "periodic"], 316, False, walls, "", eq + prod, eq, 1)
    text = with_wall_friction(text, wall_friction)
    name = "rest_dpd" + ("" if structure == "equilibrated" else "_" + structure) + ("_perp" if wall_friction else "")
    s, folder = run(name, text)
    p, _ = profile(folder)
    m = bulk(p, 2.0, H - 2.0)
    n_bulk = float(np.mean(p["density"][m]))
    near = (p["y"] < 1.0) | (p["y"] > H - 1.0)
    dev = (p["density"][near] - n_bulk) / n_bulk
    worst = int(np.argmax(np.abs(dev)))
    t_dev = (p["temperature"] - KT) / KT
    inside, rows = inside_total(folder)
    t_z = np.abs(p["temperature"] - KT) / p["temperature_err"]
    return dict(profile=p, n_bulk=n_bulk, density_dev=float(dev[worst]), density_dev_y=float(p["y"][near][worst]),
                t_max_dev=float(t_dev[np.argmax(np.abs(t_dev))]), t_max_z=float(np.max(t_z)), inside=inside,
                rows=rows, temperature=stat(s, "temperature"))


def cost(quick):
    steps = 1000 if quick else 4000
    out = {}
    for k in range(2):
        for name, text in [
            ("periodic", config([LX, H, LZ], "periodic", 317, False, "", "", steps, 0, 1000)),
            ("walls", config([LX, H, LZ], ["periodic", "open", "periodic"], 317, False, plane_walls(0.0, 0.0), "",
                             steps, 0, 1000)),
        ]:
            s, _ = run(f"cost_{name}_{k}", text.replace("[analysis]\nprofile", "# [analysis]\n# profile"))
            perf = s["performance"]
            out.setdefault(name, []).append(perf["wall_time_s"] / (s["particles"] * perf["steps_this_invocation"]))
    return {k: (float(np.mean(v)) * 1e9, v) for k, v in out.items()}


def plots(c, po, pi, r, r_random):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(PLOTS, exist_ok=True)
    fig, ax = plt.subplots(1, 4, figsize=(17, 3.8))
    p = c["profile"]
    ax[0].errorbar(p["y"], p["v_x"], p["v_x_err"], fmt=".", label="fpmd")
    yy = np.linspace(-0.5, H + 0.5, 100)
    ax[0].plot(yy, c["slope"][0] * yy + c["intercept"], "-", label="bulk fit")
    ax[0].axhline(-V_WALL, ls=":", c="k")
    ax[0].axhline(V_WALL, ls=":", c="k")
    ax[0].axvline(0, c="gray")
    ax[0].axvline(H, c="gray")
    ax[0].set(xlabel="y", ylabel="v_x", title="Couette (DPD)")
    ax[0].legend()
    p = po["profile"]
    ax[1].errorbar(p["y"], p["v_x"], p["v_x_err"], fmt=".", label="fpmd")
    ax[1].plot(yy, po["k"] * (yy - po["y0"]) * (H - po["y0"] - yy), "-", label="parabola fit")
    ax[1].axvline(0, c="gray")
    ax[1].axvline(H, c="gray")
    ax[1].set(xlabel="y", ylabel="v_x", title="slit Poiseuille (FPM with spin)", ylim=(-0.1, None))
    ax[1].legend()
    p = pi["profile"]
    ax[2].errorbar(p["y"], p["v_x"], p["v_x_err"], fmt=".", label="fpmd (slab mean)")
    ax[2].plot(yy + 1, pi["k"] * (pi["r_eff"] ** 2 - (yy + 1 - pi["center"]) ** 2), "-", label="Hagen-Poiseuille")
    ax[2].set(xlabel="y", ylabel="v_x", title="pipe (DPD), R = 5: slabs", ylim=(-0.1, None))
    ax[2].legend()
    q = pi["radial"]
    ax[3].errorbar(q["r"], q["v"], q["v_err"], fmt=".", label="fpmd (rings)")
    eta_r, _, r0, _ = q["fits"][RADIUS - 1.0]
    rr = np.linspace(0, RADIUS, 50)
    ax[3].plot(rr, q["n_bulk"] * G / (4 * eta_r) * (r0**2 - rr**2), "-", label=f"fit r < {RADIUS - 1:g}")
    ax[3].axvline(RADIUS, c="gray")
    ax[3].set(xlabel="r", ylabel="v_x", title="pipe (DPD): radial profile", ylim=(-0.1, None))
    ax[3].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(PLOTS, "profiles.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    p = r["profile"]
    ax[0].errorbar(p["y"], p["density"], p["density_err"], fmt=".-", label="at rest (equilibrated wall)")
    q = r_random["profile"]
    ax[0].errorbar(q["y"], q["density"], q["density_err"], fmt=".-", label="at rest (random wall)")
    ax[0].errorbar(c["profile"]["y"], c["profile"]["density"], c["profile"]["density_err"], fmt=".-", label="Couette")
    ax[0].axhline(RHO, ls=":", c="k")
    ax[0].set(xlabel="y", ylabel="number density", title="density next to the walls")
    ax[0].legend()
    ax[1].errorbar(p["y"], p["temperature"], p["temperature_err"], fmt=".-", label="at rest")
    ax[1].axhline(KT, ls=":", c="k")
    ax[1].set(xlabel="y", ylabel="kinetic temperature", title="temperature (still walls)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(PLOTS, "structure.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    p = po["profile"]
    ax.errorbar(p["y"], p["omega_z"], p["omega_z_err"], fmt=".", label="mean spin omega_z")
    ax.plot(p["y"], po["half_vorticity"], "-", label="-(1/2) dv_x/dy of the fit")
    ax.axvline(1, c="gray", ls=":")
    ax.axvline(H - 1, c="gray", ls=":")
    ax.set(xlabel="y", ylabel="omega_z", title="FPM slit: spin and half the vorticity")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(PLOTS, "spin.png"), dpi=110)
    plt.close(fig)


def main():
    global THREADS
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=THREADS)
    args = ap.parse_args()
    THREADS = args.threads
    global RUNS
    if args.quick:
        RUNS = RUNS + "_quick"
    print("Couette (DPD)")
    c = couette(args.quick)
    c_friction = couette(args.quick, f"gamma_par = {2 * GAMMA}", "couette_dpd_gamma9")
    c_perp = couette(args.quick, TRANSVERSE, "couette_dpd_perp", 1 if args.quick else LONG_RUNS, LONG_PROD)
    print("Lees-Edwards")
    le_dpd = lees_edwards(False, args.quick)
    le_fpm = lees_edwards(True, args.quick)
    print("slit Poiseuille (FPM, DPD)")
    po = poiseuille(args.quick)
    po_dpd = poiseuille_runs(args.quick, 1 if args.quick else SLIT_RUNS)
    po_perp = poiseuille_runs(args.quick, 1 if args.quick else SLIT_RUNS, TRANSVERSE)
    po_wide = poiseuille(args.quick, fpm=False, h=16.0)
    print("pipe (DPD)")
    pi = pipe(args.quick)
    pi_random = pipe(args.quick, "random")
    pi_wide = pipe(args.quick, radius=8.0)
    pi_mid = pipe(args.quick, radius=6.5)
    pi_perp = pipe(args.quick, wall_friction=TRANSVERSE)
    print("at rest")
    r = rest(args.quick)
    r_random = rest(args.quick, "random")
    r_perp = rest(args.quick, wall_friction=TRANSVERSE)
    print("cost")
    co = cost(args.quick)
    if args.quick:
        print(json.dumps(dict(couette_eta=c["eta"], le_dpd=le_dpd, le_fpm=le_fpm, poiseuille_eta=po["eta"],
                              pipe_eta=pi["eta"], pipe_radial=pi["radial"]["fits"], slit_dpd=po_dpd["eta"],
                              density_dev=[r["density_dev"], r_random["density_dev"]],
                              inside=[c["inside"], po["inside"], pi["inside"], r["inside"]],
                              cost=co), indent=1))
        return
    plots(c, po, pi, r, r_random)
    write_doc((c, c_friction, c_perp), le_dpd, le_fpm, (po, po_dpd, po_perp, po_wide), (pi, pi_random, pi_wide, pi_mid, pi_perp),
              (r, r_random, r_perp), co)


def pct(a, b):
    return 100.0 * (a / b - 1.0)


def versus(x, y):
    """The difference of two estimates (mean, error): per cent, and in combined errors."""
    return f"{pct(x[0], y[0]):+.2f} % ({(x[0] - y[0]) / math.hypot(x[1], y[1]):+.1f} combined standard errors; the error of the ratio is {100 * math.hypot(x[1] / x[0], y[1] / y[0]):.1f} %)"


def write_doc(couettes, le_dpd, le_fpm, slits, pipes, rests, co):
    c, c_friction, c_perp = couettes
    po, po_dpd, po_perp, po_wide = slits
    pi, pi_random, pi_wide, pi_mid, pi_perp = pipes
    r, r_random, r_perp = rests
    runs = [c, c_friction, c_perp, po, po_dpd, po_perp, po_wide, pi, pi_random, pi_wide, pi_mid, pi_perp, r, r_random, r_perp]
    inside = sum(x["inside"] for x in runs)
    steps = sum(x["rows"] for x in runs)
    p = po["profile"]
    bulk_m = bulk(p, 1.0, H - 1.0)
    spin_diff = p["omega_z"][bulk_m] - po["half_vorticity"][bulk_m]
    spin_z = float(np.sqrt(np.mean((spin_diff / p["omega_z_err"][bulk_m]) ** 2)))
    # The spin's slope against half the vorticity in the bulk.
    hv = po["half_vorticity"][bulk_m]
    spin_ratio = float(np.sum(hv * p["omega_z"][bulk_m]) / np.sum(hv * hv))
    near = ~bulk_m
    near_rows = [(float(y), float(w), float(e), float(h)) for y, w, e, h in
                 zip(p["y"][near], p["omega_z"][near], p["omega_z_err"][near], po["half_vorticity"][near])]

    def pipe_data(q):
        return dict(eta=q["eta"], r_eff=q["r_eff"], chi2=q["chi2"], inside=q["inside"],
                    radial={f"{lim:g}": f for lim, f in q["radial"]["fits"].items()},
                    n_bulk=q["radial"]["n_bulk"], density_dev=q["radial"]["density_dev_signed"])

    def rest_data(q):
        return dict(n_bulk=q["n_bulk"], density_dev=q["density_dev"], density_dev_y=q["density_dev_y"],
                    t_max_dev=q["t_max_dev"], t_max_z=q["t_max_z"], temperature=q["temperature"])

    data = dict(
        couette=dict(slope=c["slope"], b=c["b"], stress=c["stress"], eta=c["eta"], eta_bulk=c["eta_bulk"],
                     chi2=c["chi2"],
                     wall_fx=c["wall_fx"], inside=c["inside"], steps=c["rows"]),
        couette_wall_friction_9=dict(slope=c_friction["slope"], b=c_friction["b"], eta=c_friction["eta"]),
        couette_wall_transverse=dict(slope=c_perp["slope"], b=c_perp["b"], b_err=c_perp["b_err"], eta=c_perp["eta"],
                                     b_runs=c_perp["b_runs"], eta_runs=c_perp["eta_runs"], runs=c_perp["runs"],
                                     duration=c_perp["duration"], eta_bulk=c_perp["eta_bulk"]),
        lees_edwards=dict(dpd=le_dpd, fpm=le_fpm),
        poiseuille=dict(eta=po["eta"], b=po["b"], density=po["density"], chi2=po["chi2"], spin_ratio=spin_ratio,
                        spin_rms_z=spin_z, inside=po["inside"]),
        poiseuille_dpd=dict(eta=po_dpd["eta"], b=po_dpd["b"], density=po_dpd["density"], chi2=po_dpd["chi2"]),
        poiseuille_dpd_transverse=dict(eta=po_perp["eta"], b=po_perp["b"], density=po_perp["density"],
                                       chi2=po_perp["chi2"]),
        poiseuille_dpd_h16=dict(eta=po_wide["eta"], b=po_wide["b"], density=po_wide["density"], chi2=po_wide["chi2"]),
        pipe=pipe_data(pi), pipe_random=pipe_data(pi_random), pipe_r8=pipe_data(pi_wide),
        pipe_r6_5=pipe_data(pi_mid), pipe_transverse=pipe_data(pi_perp),
        rest=rest_data(r), rest_random=rest_data(r_random), rest_transverse=rest_data(r_perp),
        cost_ns=dict(periodic=co["periodic"][0], walls=co["walls"][0]),
        penetrations=inside, steps_checked=steps,
    )
    with open(os.path.join(DOCS, "walls.json"), "w") as f:
        json.dump(data, f, indent=1)
    e, le = c["eta"], le_dpd
    ep, lf = po["eta"], le_fpm
    ed = po_dpd["eta"]
    eh = pi["eta"]
    q, qr = pi["radial"], pi_random["radial"]
    eta_rad, eta_rad_err, r0, chi2_rad = q["fits"][RADIUS - 1.0]
    eta_wide, eta_wide_err, _, _ = pi_wide["radial"]["fits"][pi_wide["radius"] - 1.0]
    eta_mid, eta_mid_err, _, _ = pi_mid["radial"]["fits"][pi_mid["radius"] - 1.0]
    eta_perp_pipe, eta_perp_pipe_err, r0_perp, _ = pi_perp["radial"]["fits"][RADIUS - 1.0]
    ec = c_perp["eta"]
    b_perp = max(abs(c_perp["b"][0]), abs(c_perp["b"][1]), abs(po_perp["b"]), abs(r0_perp - RADIUS))
    # Whether the deficit shrinks in the wider pipe beyond the errors of the two.
    shrink = (eta_wide - eta_rad) / math.hypot(eta_wide_err, eta_rad_err)
    if shrink > 2.0:
        # A deficit in a layer of fixed width next to the wall would fall as 1/R.
        layer = pct(eta_rad, le[0]) * RADIUS / pi_wide["radius"]
        wide_clause = (f"The two differ by {shrink:+.1f} combined standard errors; a deficit from a layer of fixed "
                       f"width next to the wall would fall as 1/R, to {layer:+.1f} % at R = {pi_wide['radius']:g}, so "
                       "the narrow pipe's is more than such a layer. What in a cross-section 10 cutoffs across makes "
                       "the flow faster is open.")
    else:
        wide_clause = (f"The wider pipe does not remove it ({shrink:+.1f} combined standard errors between the two "
                       "radii): it is not a boundary layer whose share falls as 1/R.")
    b_max = max(abs(c["b"][0]), abs(c["b"][1]), abs(po["b"]), abs(po_dpd["b"]), abs(r0 - RADIUS))

    def first_slabs(q):
        d = q["profile"]["density"]
        return f"{100 * (d[0] / q['n_bulk'] - 1):+.1f} % (lower), {100 * (d[-1] / q['n_bulk'] - 1):+.1f} % (upper)"

    def pipe_row(name, x):
        y = x["radial"]
        rows = f"| {name}, slabs along y (chord means), fitted within {x['radius'] - 1:g} of the axis | " \
               f"{x['eta'][0]:.4f} ± {x['eta'][1]:.4f} | {pct(x['eta'][0], le[0]):+.1f} % | R where v = 0: {x['r_eff']:.3f} |\n"
        for lim, (et, er, rz, ch) in y["fits"].items():
            rows += f"| {name}, rings, fitted for r < {lim:g} | {et:.4f} ± {er:.4f} | {pct(et, le[0]):+.1f} % | " \
                    f"R + b = {rz:.3f} (χ²/dof {ch:.2f}) |\n"
        return rows

    text = f"""# Solid walls: Couette, slit and pipe flow

Solid walls ([configuration.md](configuration.md#walls), [model.md §9](model.md#9-walls)) are
frozen particles at the fluid's density in a layer one cutoff thick beyond each surface,
acting on the fluid through the pair forces of the `[[pairs]]` entry of their type, plus a
bounce-back of every fluid particle that crosses a surface. By default the frozen
particles are cut from an equilibrated block of the fluid itself (`structure =
"equilibrated"`, generated by a short run of the fluid at the start of each run); the
uniformly random frozen particles of before (`structure = "random"`) are measured beside
them where they differ. This page checks the walls against the Lees–Edwards viscosity of
the same fluid. Every number here comes from [`studies/walls.py`](../studies/walls.py)
(`python3 studies/walls.py --threads 1`, about 90 minutes on one core of a shared
machine; the numbers are also in [walls.json](walls.json)).

Fluids: Groot–Warren DPD (ρ = 3, a = 25, γ = 4.5, k_BT = 1, r_c = 1, s = 2, spins frozen)
and the FPM with spin (the same with γ⊥ = 4.5, I = 0.1), dpd-vv at dt = 0.01 for every run.
The walls are at y = 0 and y = {H:g} (10 cutoffs apart) in a box {LX:g} × {H:g} × {LZ:g}
({c["particles"]} particles); the wall–fluid pair is the fluid's own. Each run starts at
rest, equilibrates for 180 time units (5 times the slowest shear mode's relaxation time,
H²/(π²ν)) and then runs 300 time units (the runs at rest: 40 and 200; the Lees–Edwards
runs {LE_PROD * DT:g}; the long Couette flow {LONG_RUNS} independent runs of {LONG_PROD * DT:g}). The Couette run
writes thermo.csv every step, so that the mean of each wall's force over its rows is the
time average of the momentum it transfers; its `wall_inside` column counts the particles
inside a wall at the end of the step of each row.

## Summary against issue 31

| criterion | asked | measured here |
|---|---|---|
| frozen particles | at the fluid's density and structure, say which | cut from an equilibrated block of the fluid (generated at the start of the run, [model.md §9](model.md#9-walls)) |
| largest density deviation within 1 r_c of a wall | ≤ 10 % | {100 * r["density_dev"]:+.1f} % (random frozen particles: {100 * r_random["density_dev"]:+.1f} %) |
| slip length \\|b\\|, the fluid's own friction at the wall | ≤ 0.1 r_c | FPM slit {po["b"]:+.3f}; DPD at most {b_max:.3f} r_c (Couette {c["b"][0]:+.3f} / {c["b"][1]:+.3f}, slit {po_dpd["b"]:+.3f}, pipe {r0 - RADIUS:+.3f}) |
| slip length \\|b\\|, DPD with a transverse fluid–wall friction (γ⊥ = {GAMMA:g}) | ≤ 0.1 r_c | at most {b_perp:.3f} r_c (Couette {c_perp["b"][0]:+.3f} ± {c_perp["b_err"][0]:.3f} / {c_perp["b"][1]:+.3f} ± {c_perp["b_err"][1]:.3f} over {c_perp["runs"]} runs, slit {po_perp["b"]:+.3f}, pipe {r0_perp - RADIUS:+.3f}) |
| Couette η from the wall force against Lees–Edwards | within 2 % | DPD with γ⊥ at the wall, {c_perp["duration"]:.0f} time units: {pct(ec[0], le[0]):+.1f} % ± {100 * math.hypot(ec[1] / ec[0], le[1] / le[0]):.1f} %; the fluid's own wall friction, {c["duration"]:.0f} time units: {pct(e[0], le[0]):+.1f} % ± {100 * math.hypot(e[1] / e[0], le[1] / le[0]):.1f} % |
| slit η against Lees–Edwards | within 2 % | FPM {pct(ep[0], lf[0]):+.1f} % ± {100 * math.hypot(ep[1] / ep[0], lf[1] / lf[0]):.1f} %, DPD {pct(ed[0], le[0]):+.1f} % ± {100 * math.hypot(ed[1] / ed[0], le[1] / le[0]):.1f} %, DPD with γ⊥ at the wall {pct(po_perp["eta"][0], le[0]):+.1f} % ± {100 * math.hypot(po_perp["eta"][1] / po_perp["eta"][0], le[1] / le[0]):.1f} % (DPD errors from the spread of {po_dpd["runs"]} runs each) |
| pipe η against Lees–Edwards | within 3 % | {pct(eta_wide, le[0]):+.1f} % at R = {pi_wide["radius"]:g}, {pct(eta_mid, le[0]):+.1f} % at R = {pi_mid["radius"]:g}, {pct(eta_rad, le[0]):+.1f} % at R = {RADIUS:g}; with γ⊥ at the wall {pct(eta_perp_pipe, le[0]):+.1f} % ± {100 * eta_perp_pipe_err / eta_perp_pipe:.1f} % at R = {RADIUS:g} (radial profile, r < R − 1) |
| temperature | flat within 2 % | slabs within {100 * abs(r["t_max_dev"]):.2f} % of k_BT |
| penetration | none | {inside} particles inside a wall over {steps} checked rows |

![velocity profiles](walls/profiles.png)

## Couette flow (DPD)

Walls moving at v_x = ∓{V_WALL:g} (nominal shear rate {RATE:g}).

| quantity | value |
|---|---|
| bulk shear rate dv_x/dy (line fitted to the slabs more than 1 r_c from the walls) | {c["slope"][0]:.4f} ± {c["slope"][1]:.4f} (χ²/dof {c["chi2"]:.2f}) |
| slip length b, lower / upper wall | {c["b"][0]:+.3f} / {c["b"][1]:+.3f} r_c |
| wall force F_x, lower / upper (per step, mean ± block error) | {c["wall_fx"][0][0]:.2f} ± {c["wall_fx"][0][1]:.2f} / {c["wall_fx"][1][0]:.2f} ± {c["wall_fx"][1][1]:.2f} |
| shear stress at the walls (F_x,upper − F_x,lower)/(2A) | {c["stress"][0]:.4f} ± {c["stress"][1]:.4f} |
| η from the wall force, (F_x/A)/(dv_x/dy) | {e[0]:.4f} ± {e[1]:.4f} |
| η from Lees–Edwards at γ̇ = {RATE:g}, −⟨Π_yx⟩/γ̇ | {le[0]:.4f} ± {le[1]:.4f} |
| difference | {versus(e, le)} |
| η from the bulk's own stress, −Π_yx of the slabs (profile) / (dv_x/dy) | {c["eta_bulk"][0]:.4f} ± {c["eta_bulk"][1]:.4f} ({versus(c["eta_bulk"], le)}) |

The wall-force viscosity's error comes from the noise of the walls' force per step (the
pair noise and the bounces): here {100 * e[1] / e[0]:.1f} % over {c["duration"]:.0f} time units. Resolving the
issue's 2 % needs about 1 %: the runs with the transverse wall friction below are
{c_perp["duration"] / c["duration"]:.0f} times longer.

The profile is linear in the bulk and the fitted line reaches the walls' velocities
within |b| ≤ {max(abs(c["b"][0]), abs(c["b"][1])):.3f} r_c of their surfaces (the issue asks
≤ 0.1 r_c; the fit's covariance, which treats the slabs as independent, gives errors of
±{c["b_err_fit"][0]:.3f} / ±{c["b_err_fit"][1]:.3f}).

**With a transverse fluid–wall friction** (`gamma_perp = {GAMMA:g}` added to the
fluid–wall `[[pairs]]` entry: transverse DPD at the wall, the fluid's own pairs and spins
unchanged), {c_perp["runs"]} independent runs of {LONG_PROD * DT:g} time units each, their errors
from the spread of the runs:

| quantity | value |
|---|---|
| bulk shear rate | {c_perp["slope"][0]:.4f} ± {c_perp["slope"][1]:.4f} |
| slip length b, lower / upper wall | {c_perp["b"][0]:+.3f} ± {c_perp["b_err"][0]:.3f} / {c_perp["b"][1]:+.3f} ± {c_perp["b_err"][1]:.3f} r_c |
| slip lengths of the runs | {", ".join(f"{x:+.3f} / {y:+.3f}" for x, y in c_perp["b_runs"])} |
| η from the wall force | {ec[0]:.4f} ± {ec[1]:.4f} |
| η from Lees–Edwards at γ̇ = {RATE:g} | {le[0]:.4f} ± {le[1]:.4f} |
| difference | {versus(ec, le)} |
| η from the bulk's own stress | {c_perp["eta_bulk"][0]:.4f} ± {c_perp["eta_bulk"][1]:.4f} ({versus(c_perp["eta_bulk"], le)}) |

The walls' friction changes what happens at the surface only; the bulk viscosity is the
fluid's, so the wall force must give the Lees–Edwards η whatever the wall's friction.

## Slit Poiseuille flow (FPM with spin, and DPD)

Walls at rest, body force g = {G:g} along x on the fluid. The parabola
v = (n g / 2η)(y − y₀)(H − y₀ − y), n the bulk density, fitted outside one cutoff of the
walls, gives

| quantity | FPM with spin | DPD | DPD, γ⊥ = {GAMMA:g} at the wall | DPD, H = 16 |
|---|---|---|---|---|
| bulk density n | {po["density"]:.4f} | {po_dpd["density"]:.4f} | {po_perp["density"]:.4f} | {po_wide["density"]:.4f} |
| η from the parabola (χ²/dof) | {ep[0]:.4f} ± {ep[1]:.4f} ({po["chi2"]:.2f}) | {ed[0]:.4f} ± {ed[1]:.4f} ({po_dpd["chi2"]:.2f}) | {po_perp["eta"][0]:.4f} ± {po_perp["eta"][1]:.4f} ({po_perp["chi2"]:.2f}) | {po_wide["eta"][0]:.4f} ± {po_wide["eta"][1]:.4f} ({po_wide["chi2"]:.2f}) |
| η from Lees–Edwards at γ̇ = {RATE:g} | {lf[0]:.4f} ± {lf[1]:.4f} | {le[0]:.4f} ± {le[1]:.4f} | {le[0]:.4f} ± {le[1]:.4f} | {le[0]:.4f} ± {le[1]:.4f} |
| difference | {versus(ep, lf)} | {versus(ed, le)} | {versus(po_perp["eta"], le)} | {versus(po_wide["eta"], le)} |
| slip length b = −y₀ | {po["b"]:+.3f} r_c | {po_dpd["b"]:+.3f} ± {po_dpd["b_err"]:.3f} r_c | {po_perp["b"]:+.3f} ± {po_perp["b_err"]:.3f} r_c | {po_wide["b"]:+.3f} r_c |

The two DPD columns of width 10 are means of {po_dpd["runs"]} independent runs each, their errors from
their spread (η of the runs: {", ".join(f"{x:.4f}" for x in po_dpd["eta_runs"])} with the fluid's own wall
friction, {", ".join(f"{x:.4f}" for x in po_perp["eta_runs"])} with γ⊥ at the wall; b: {", ".join(f"{x:+.3f}" for x in po_dpd["b_runs"])} and
{", ".join(f"{x:+.3f}" for x in po_perp["b_runs"])}).
The slit of width 16 has the body force g = {G * H / 16:g} (the same largest shear rate as the
others) and an equilibration (16/10)² times longer. The error of the fitted η of a single
run treats the slabs as independent; their errors are correlated (the slowest shear mode
moves them together), so it understates the true error, as the spread of the DPD runs
shows.

**Spin.** In the bulk the mean spin follows half the vorticity of the fitted parabola,
ω_z = −½ dv_x/dy: the slope of ω_z against −½ dv_x/dy is {spin_ratio:.3f}, and the RMS
deviation is {spin_z:.2f} standard errors of the slab means. Within a cutoff of the walls:

| y | ω_z | −½ dv_x/dy |
|---|---|---|
""" + "".join(f"| {y:.3f} | {w:+.4f} ± {e:.4f} | {h:+.4f} |\n" for y, w, e, h in near_rows) + f"""
![spin](walls/spin.png)

## Pipe flow (DPD)

A pipe of radius {RADIUS:g} along x in a box {PIPE_BOX[0]:g} × {PIPE_BOX[1]:g} × {PIPE_BOX[2]:g}
({pi["particles"]} particles, n = {pi["density"]:.4f}), g = {G:g}, and a wider one of radius
{pi_wide["radius"]:g} in {PIPE_BOX[0]:g} × {2 * pi_wide["radius"] + 2:g} × {2 * pi_wide["radius"] + 2:g} ({pi_wide["particles"]} particles). Two measurements of the same
runs: the slab profile along y, the mean of v_x over the chord at each height, for which
Hagen–Poiseuille v = (n g / 4η)(R² − r²) gives (n g / 6η)(R² − (y − c)²); and the radial
profile, v_x in rings 0.25 wide about the axis from {q["frames"]} frames of trajectory.xyz
(one per time unit after equilibration, errors from 10 blocks), fitted directly by
v = A − (n g / 4η) r², where A = (n g / 4η)(R + b)² holds the slip b and n is the density
of the rings within {RADIUS - 1:g} of the axis ({q["n_bulk"]:.4f}; random walls {qr["n_bulk"]:.4f}).
Lees–Edwards: {le[0]:.4f} ± {le[1]:.4f}.

| frozen particles, profile, fit | η | from Lees–Edwards | where v vanishes |
|---|---|---|---|
""" + pipe_row("equilibrated", pi) + pipe_row("random", pi_random) + pipe_row(f"γ⊥ = {GAMMA:g} at the wall", pi_perp) \
        + pipe_row(f"R = {pi_mid['radius']:g}, equilibrated", pi_mid) + pipe_row(f"R = {pi_wide['radius']:g}, equilibrated", pi_wide) + f"""
The density of the rings within one cutoff of the surface deviates from the bulk's by at
most {100 * q["density_dev"]:+.1f} % with the equilibrated wall, {100 * qr["density_dev_signed"]:+.1f} % with the random one.

**The narrow pipe with the fluid's own wall friction.** Its η is {pct(eta_rad, le[0]):+.1f} % from Lees–Edwards.
Not from the chord-mean fit: the radial profile, which needs no chord average and no
density weighting, gives the same η as the slabs, within their errors, for either frozen
structure. Not from the layering: the equilibrated wall removes it (flat density up to the
surface) and η does not move. Not from the slip as such: both fits leave the intercept
free, and a slip only shifts the profile by a constant, which does not enter the curvature
(the fitted R + b is within {abs(r0 - RADIUS):.2f} r_c of the surface). It falls with the size: η from
the rings within R − 1 of the axis is
{pct(eta_rad, le[0]):+.1f} % from Lees–Edwards at R = {RADIUS:g} ({(eta_rad - le[0]) / math.hypot(eta_rad_err, le[1]):+.1f} combined standard errors) and
{pct(eta_wide, le[0]):+.1f} % at R = {pi_wide["radius"]:g} ({(eta_wide - le[0]) / math.hypot(eta_wide_err, le[1]):+.1f}). {wide_clause} The DPD slit between plane walls
10 r_c apart, with the same fluid, body force and wall, is {pct(ed[0], le[0]):+.1f} % from Lees–Edwards
({(ed[0] - le[0]) / math.hypot(ed[1], le[1]):+.1f} combined standard errors).

**The wall's friction removes it.** With γ⊥ = {GAMMA:g} added to the fluid–wall pair, the same
pipe of radius {RADIUS:g} gives η = {eta_perp_pipe:.4f} ± {eta_perp_pipe_err:.4f} from the rings within {RADIUS - 1:g} of the
axis, {pct(eta_perp_pipe, le[0]):+.1f} % from Lees–Edwards ({(eta_perp_pipe - le[0]) / math.hypot(eta_perp_pipe_err, le[1]):+.1f} combined standard errors), against
{pct(eta_rad, le[0]):+.1f} % with the fluid's own, central friction at the wall. The fit excludes the cutoff
next to the wall, so with central friction alone what a curved wall does to the flow
reaches further into a narrow pipe than its cutoff; how, is not worked out here. DPD walls
should carry a transverse friction (below); the examples with DPD walls do.

## Next to the wall (DPD, at rest between still walls)

![density and temperature](walls/structure.png)

| frozen particles | bulk density (more than 2 r_c from the walls) | largest deviation within 1 r_c | where | first slab (0.25 wide) at each wall | slab temperatures, largest deviation from k_BT |
|---|---|---|---|---|---|
| equilibrated (default) | {r["n_bulk"]:.4f} | {100 * r["density_dev"]:+.1f} % | y = {r["density_dev_y"]:.3f} | {first_slabs(r)} | {100 * r["t_max_dev"]:+.2f} % ({r["t_max_z"]:.1f} standard errors) |
| random | {r_random["n_bulk"]:.4f} | {100 * r_random["density_dev"]:+.1f} % | y = {r_random["density_dev_y"]:.3f} | {first_slabs(r_random)} | {100 * r_random["t_max_dev"]:+.2f} % ({r_random["t_max_z"]:.1f} standard errors) |
| equilibrated, γ⊥ = {GAMMA:g} at the wall | {r_perp["n_bulk"]:.4f} | {100 * r_perp["density_dev"]:+.1f} % | y = {r_perp["density_dev_y"]:.3f} | {first_slabs(r_perp)} | {100 * r_perp["t_max_dev"]:+.2f} % ({r_perp["t_max_z"]:.1f} standard errors) |

- Density: against uniformly random frozen particles (an ideal gas, with close pairs and
  holes the DPD fluid does not have) the fluid layers, a peak at the surface and a dip
  0.4 r_c in. Cut from an equilibrated block of the fluid, the frozen particles have the
  fluid's own structure and the fluid's density stays within the issue's 10 % up to the
  surface. The choice among 32 cuts of the block ([model.md §9](model.md#9-walls)) is part
  of that: a block of a few hundred particles is one sample of the fluid, its layer under
  the surface fluctuates by 10–20 %, and the fluid's first layer follows it.
- Temperature: the whole fluid's is {r["temperature"][0]:.4f} ± {r["temperature"][1]:.4f} (dpd-vv at dt = 0.01
  runs about 0.5 % hot in a periodic box too, [viscosity.md](viscosity.md)).
  `crates/fpmd-io/tests/walls.rs` tests every slab at 4 standard errors.
- Penetration: over every thermo row of every wall run of this study ({steps} rows: every
  step of the Couette and rest runs, every 10th step of the slit and pipe runs), the
  number of particles inside a wall at the end of the step added up to **{inside}**
  (`crates/fpmd-io/tests/walls.rs` checks every step of its runs).

## Cost

Wall time per particle and step, DPD, {c["particles"]} particles, {THREADS} thread(s), the
mean of two runs each, on a shared machine that other builds kept busy (the ratio is
uncertain by several per cent):
periodic box {co["periodic"][0]:.1f} ns, between walls {co["walls"][0]:.1f} ns
({pct(co["walls"][0], co["periodic"][0]):+.0f} %). The walls' term visits only the fluid
particles within a cutoff of a surface, and the frozen particles never meet each other.
Making the frozen particles adds a run of the fluid block (20 time units, a few hundred
particles per wall) at the start: about a second here.

## Open points

- With the fluid's own, central friction at the wall, the DPD pipe's viscosity is
  {pct(eta_wide, le[0]):+.1f} % from the Lees–Edwards value at R = {pi_wide["radius"]:g}, {pct(eta_mid, le[0]):+.1f} % at R = {pi_mid["radius"]:g} and {pct(eta_rad, le[0]):+.1f} % at
  R = {RADIUS:g}; with γ⊥ at the wall the narrow pipe gives {pct(eta_perp_pipe, le[0]):+.1f} %. Why central friction at a
  curved wall speeds up the flow of a pipe 10 cutoffs across beyond its cutoff is not
  explained yet.
- DPD's slip with the fluid's own central friction at the wall exceeds the issue's
  0.1 r_c a little (Couette {c["b"][0]:+.3f} / {c["b"][1]:+.3f}, slit {po_dpd["b"]:+.3f} r_c). A stronger central
  friction does not remove it: γ = {2 * GAMMA:g} in the fluid–wall `[[pairs]]` entry gives
  b = {c_friction["b"][0]:+.3f} / {c_friction["b"][1]:+.3f} r_c (η from its wall force {c_friction["eta"][0]:.4f} ± {c_friction["eta"][1]:.4f}). A
  transverse friction does (above): central friction damps only the part of a pair's
  relative velocity along its axis, the transverse one the rest, which next to a wall is
  mostly the slip (the FPM has γ⊥ at its walls too, and its slit slips by {po["b"]:+.3f} r_c).
  For DPD walls we therefore recommend `gamma_perp` on the fluid–wall pair, as
  `examples/couette_walls.toml` and `examples/pipe_flow.toml` have it: with it every
  criterion of the summary holds for DPD too.
- The errors of the FPM slit's η and of the single DPD runs treat the slabs as
  independent and understate the true error (the spread of the four DPD runs is about
  ten times larger).
- Not yet: plane walls away from the box faces, and walls on two axes (corners). Walls
  run split between MPI ranks with the files of one process
  (`walls_give_the_files_of_one_process_on_any_rank_count` in
  `crates/fpmd-cli/tests/mpi.rs`: 1, 2 and 4 ranks, split across and along the walls,
  both integrators, a resume from 2 ranks on 4). The pair-split integrator takes walls
  (their friction and noise explicit in the kicks, [model.md §9](model.md#9-walls)); this
  study runs dpd-vv only.
"""
    with open(os.path.join(DOCS, "walls.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    sys.exit(main())
