#!/usr/bin/env python3
"""Groot-Warren DPD viscosity: LAMMPS Mueller-Plathe and Lees-Edwards against fpmd (issue 28).

Issue 28 quoted LAMMPS Mueller-Plathe 0.866 +- 0.003 for Groot-Warren DPD (rho = 3,
a = 25, gamma = 4.5, kT = 1, r_c = 1, mass 1, velocity Verlet at dt = 0.01, 10 x 20 x 10
box), where fpmd gives 0.8518 +- 0.0020 (Poiseuille, L_y -> infinity) and 0.8493 +- 0.0027
(Lees-Edwards, shear rate 0.5; docs/poiseuille_size.md). This study measures it again
(docs/lammps_viscosity.md):

  1. LAMMPS Mueller-Plathe (`fix viscosity N x y 20 swap S`) in the 10 x 20 x 10 box
     (N = 6000) for several swap intervals N (MP_RUNS). The exchange slabs are [0, 1)
     and [10, 11). The profile v_x(y) is sampled in 40 bins 0.5 thick (fix ave/chunk,
     every 10 steps, one record per time unit). The shear rate is the slope fitted by
     least squares (one slope, an offset per half) to the bins of the two linear halves
     without the slabs next to the exchange slabs (bin centres in [2, 9] and [12, 19]);
     also with those slabs ("all", [1, 10] and [11, 20]) and without two ("inner").
     The flux is the momentum the fix exchanged (f_ID) over 2 t L_x L_z; eta = flux /
     shear rate. Each run starts from a triangle profile near the one it reaches, runs
     MP_EQ with the swaps on, and the analysis leaves out the first MP_SKIP.
  2. LAMMPS Lees-Edwards (LE_RUNS): a triclinic 10^3 box (N = 3000) under `fix deform 1
     xy erate G remap v` with `comm_modify vel yes` (the dissipative force between a
     particle and an image across the sheared boundary then sees the image's velocity
     with the shear offset), plain NVE with the DPD thermostat as in fpmd; eta =
     -<P_xy>/G with the kinetic part relative to the streaming flow (compute
     temp/deform). The last run also records v_x and the temperature in 20 slabs.
  3. Checks (diag): temperature and pressure at rest in the 10^3 box, LAMMPS and fpmd.
  4. fpmd Lees-Edwards (FPMD_LE), dpd-vv with lambda = 1/2, which is LAMMPS' scheme
     (fix nve with pair dpd: the forces at r(t + dt) with the velocities v + dt F/(2m)),
     at the MP runs' shear rate and at dt = 0.04 (LAMMPS MP and LE run at dt = 0.04 too).

Errors are one standard error from block averages of the per-time-unit records: blocks
of MP_BLOCK = 50 for MP (the slowest mode of the MP profile relaxes in
rho L_y^2 / (4 pi^2 eta) = 36), of BLOCK = 100 for Lees-Edwards (the relaxation time
is 9 there); the block-length scan of every run is in the JSON. For eta = J / G the
error combines those of J and G with their covariance. fpmd's errors are its own
(summary.json). Runs at the same settings are pooled by their weighted mean.

    python3 studies/lammps_viscosity.py          # about 70 minutes on one core
    python3 studies/lammps_viscosity.py --quick  # a 2-minute smoke test (numbers not converged)
    python3 studies/lammps_viscosity.py --only mp le   # parts: mp, le, diag, fpmd

Run times on the 2-core study machine (one core each, the other busy): LAMMPS 6000
particles at dt = 0.01 about 0.75 s per time unit (MP runs 5-10 minutes), 3000 particles
0.55 s (LE runs 9.5 minutes); fpmd 3000 particles 0.2 s per time unit at dt = 0.01.
FPMD names the fpmd binary (default target/release/fpmd); LAMMPS is the wheel in
bench/.venv (bench/compare.py installs it). Runs are kept under
studies/runs/lammps_viscosity/ and reused when their input is unchanged; the results go
to studies/runs/lammps_viscosity/results.json and are printed as Markdown tables.
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import time
from studylib import solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
VENV = os.path.join(ROOT, "bench", ".venv")
RUNS = os.path.join(ROOT, "studies", "runs", "lammps_viscosity")

RHO, KT, A, GAMMA, RC = 3.0, 1.0, 25.0, 4.5, 1.0
DT = 0.01
ETA_GUESS = 0.85
BLOCK = 100.0  # time units per block (Lees-Edwards; the slowest mode relaxes in 9)
MP_BLOCK = 50.0  # time units per block of the MP runs (1.4 relaxation times of the
                 # slowest mode, 36; longer blocks give the same error, from fewer blocks)
# Mueller-Plathe runs: (name, swap every N steps, swaps per exchange, production time,
# the shear rate of the start profile, near the one it reaches[, time step, default DT]).
MP_RUNS = [
    ("mp_n1", 1, 1, 600.0, 0.36),
    ("mp_n1_s3", 1, 3, 400.0, 0.6),
    ("mp_n2", 2, 1, 600.0, 0.22),
    ("mp_n10", 10, 1, 700.0, 0.25),
    ("mp_n1_dt0.04", 1, 1, 500.0, 0.3, 0.04),  # at the time step of bench/compare.py
]
MP_EQ = 60.0  # time units with the swaps on before the production
MP_SKIP = 100.0  # time units with the swaps on that the analysis leaves out (the
                 # start profile's shear rate is only a guess: a run started 60 % off
                 # settles within about 60)
# LAMMPS Lees-Edwards runs: (name, shear rate, time step, production time).
LE_RUNS = [
    ("le_0.5", 0.5, 0.01, 1000.0),
    ("le_0.5_b", 0.5, 0.01, 1000.0),  # another seed, with the profile (v_x, T in 20 slabs)
    ("le_0.5_dt0.04", 0.5, 0.04, 1000.0),
]
PROFILE_RUN = "le_0.5_b"
LE_EQ = 40.0
DIAG_TIME = 200.0  # the checks at rest and of the Lees-Edwards profile
# fpmd Lees-Edwards runs: (name, shear rate, time step, production time).
FPMD_LE = [
    ("fpmd_le_0.366", 0.366, 0.01, 1000.0),  # the shear rate of mp_n1
    ("fpmd_le_0.5_dt0.04", 0.5, 0.04, 1500.0),
]


# ---------------------------------------------------------------------------------------
# LAMMPS


def find_lammps():
    exes = sorted(glob.glob(os.path.join(VENV, "lib", "python3*", "site-packages", "lammps", "lmp")))
    libmpi = sorted(glob.glob(os.path.join(VENV, "lib", "**", "libmpi.so*"), recursive=True))
    if not exes or not libmpi:
        sys.exit("error: no LAMMPS in bench/.venv (run python3 bench/compare.py once, or pip install lammps mpich)")
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = ":".join(x for x in (env.get("LD_LIBRARY_PATH", ""), os.path.dirname(libmpi[0])) if x)
    env["OMP_NUM_THREADS"] = "1"
    return exes[0], env


COMMON = """units           lj
atom_style      atomic
dimension       3
boundary        p p p
{region}
create_box      1 box
create_atoms    1 random {n} {seed} box
mass            1 1.0
pair_style      dpd {kT} {rc} {seed2}
pair_coeff      * * {a} {gamma}
neighbor        0.3 bin
neigh_modify    delay 0 every 1 check yes
comm_modify     vel yes
velocity        all create {kT} {seed3} dist gaussian mom yes
fix             1 all nve
timestep        {dt}
thermo          1000
thermo_style    custom step temp press pxy
run             200
"""

MP_INPUT = """# Mueller-Plathe, written by studies/lammps_viscosity.py
{common}
# the triangle profile it is expected to reach: minimum at the bottom exchange slab
# (y = 0.5), maximum at the middle one (y = 10.5)
variable        u atom y-0.5
variable        d atom abs(v_u)-(abs(v_u)>10)*(2*abs(v_u)-20)
variable        vnew atom vx+{g0}*(v_d-5)
velocity        all set v_vnew NULL NULL
fix             mp all viscosity {every} x y 20 swap {swap}
compute         layers all chunk/atom bin/1d y lower 0.5 units box
variable        vx2 atom vx*vx
variable        vyz2 atom vy*vy+vz*vz
fix             prof all ave/chunk 10 10 100 layers vx v_vx2 v_vyz2 file profile.txt
fix             flux all ave/time 100 1 100 f_mp file flux.txt
run             {steps}
"""

LE_INPUT = """# Lees-Edwards (fix deform remap v), written by studies/lammps_viscosity.py
{common}
# the streaming flow of compute temp/deform: 0 at y = 0, G L_y at the top
velocity        all ramp vx 0 {vhi} y 0 {L} sum yes units box
fix             2 all deform 1 xy erate {g} remap v
compute         tdef all temp/deform
compute         pdef all pressure tdef
fix             pav all ave/time 1 100 100 c_pdef[4] c_tdef file stress.txt
run             {steps}
"""


EQ_INPUT = """# equilibrium, written by studies/lammps_viscosity.py
{common}
fix             tav all ave/time 1 100 100 c_thermo_temp c_thermo_press file thermo.txt
run             {steps}
"""

LE_PROFILE_INPUT = """# Lees-Edwards with the profile, written by studies/lammps_viscosity.py
{common}
velocity        all ramp vx 0 {vhi} y 0 {L} sum yes units box
fix             2 all deform 1 xy erate {g} remap v
compute         tdef all temp/deform
compute         pdef all pressure tdef
fix             pav all ave/time 1 100 100 c_pdef[4] c_tdef file stress.txt
compute         layers all chunk/atom bin/1d y lower 0.05 units reduced
variable        vx2 atom vx*vx
variable        vyz2 atom vy*vy+vz*vz
fix             prof all ave/chunk 10 10 100 layers vx v_vx2 v_vyz2 file profile.txt
run             {steps}
"""


def lammps_run(lmp, name, text):
    folder = os.path.join(RUNS, name)
    os.makedirs(folder, exist_ok=True)
    done = os.path.join(folder, "done")
    if os.path.exists(done) and open(done).read() == text:
        print(f"  {name}: cached", flush=True)
        return folder
    print(f"  {name}: running LAMMPS", flush=True)
    with open(os.path.join(folder, "in.lmp"), "w") as f:
        f.write(text)
    exe, env = lmp
    t0 = time.time()
    subprocess.run([exe, "-in", "in.lmp", "-log", "log.lammps", "-screen", "none"], cwd=folder, env=env, check=True)
    with open(os.path.join(folder, "wall_s"), "w") as f:
        f.write(f"{time.time() - t0:.1f}\n")
    with open(done, "w") as f:
        f.write(text)
    return folder


def common(region, n, seed, dt):
    return COMMON.format(region=region, n=n, seed=seed, seed2=seed + 1, seed3=seed + 2, kT=KT, rc=RC, a=A,
                         gamma=GAMMA, dt=dt)


def read_chunks(path):
    """fix ave/chunk output: list of (step, rows), rows = [coord, count, vx, vx2, vyz2]."""
    out = []
    with open(path) as f:
        lines = [l for l in f if not l.startswith("#")]
    i = 0
    while i < len(lines):
        step, nchunk, _ = lines[i].split()[:3]
        rows = [[float(x) for x in lines[i + 1 + k].split()[1:]] for k in range(int(nchunk))]
        out.append((int(step), rows))
        i += 1 + int(nchunk)
    return out


def read_time(path):
    """fix ave/time output: list of (step, values...)."""
    out = []
    with open(path) as f:
        for line in f:
            if not line.startswith("#"):
                x = line.split()
                out.append([int(x[0])] + [float(v) for v in x[1:]])
    return out


def lstsq_slope(ys, vs, halves):
    """Least squares v = c_h + G s_h (y - y_h): one slope G, one offset per half (s_h = +1
    in the lower half, -1 in the upper, y_h its centre)."""
    # Unknowns: G, c_lower, c_upper. Normal equations by hand (small).
    rows = []
    for y, v in zip(ys, vs):
        h = halves(y)
        if h is None:
            continue
        sgn, centre, k = h
        rows.append(([sgn * (y - centre), 1.0 if k == 0 else 0.0, 1.0 if k == 1 else 0.0], v))
    m = [[sum(r[i] * r[j] for r, _ in rows) for j in range(3)] for i in range(3)]
    b = [sum(r[i] * v for r, v in rows) for i in range(3)]
    return solve(m, b)[0]


def halves_for(lo_gap, hi_gap):
    """The linear halves of the MP profile: exchange slabs [0, 1) and [10, 11); keep the
    bins whose centre is at least lo_gap from the edge of an exchange slab (lo_gap = 1:
    the slabs next to them left out)."""
    def halves(y):
        if 1 + lo_gap <= y <= 10 - lo_gap:
            return (1.0, 5.5, 0)
        if 11 + lo_gap <= y <= 20 - lo_gap:
            return (-1.0, 15.5, 1)
        return None
    return halves


def block_error(series, block):
    """Standard error of the mean of `series` (records of equal length) from means of
    blocks of `block` records."""
    nb = len(series) // block
    if nb < 2:
        return math.nan, nb
    means = [sum(series[k * block:(k + 1) * block]) / block for k in range(nb)]
    m = sum(means) / nb
    return math.sqrt(sum((x - m) ** 2 for x in means) / (nb - 1) / nb), nb


def ratio_error(num, den, block):
    """eta = <num>/<den> and its error from blocks (delta method with the covariance)."""
    nb = len(num) // block
    bn = [sum(num[k * block:(k + 1) * block]) / block for k in range(nb)]
    bd = [sum(den[k * block:(k + 1) * block]) / block for k in range(nb)]
    mn, md = sum(bn) / nb, sum(bd) / nb
    r = mn / md
    dev = [(x - r * y) / md for x, y in zip(bn, bd)]
    return r, math.sqrt(sum(d * d for d in dev) / (nb - 1) / nb), nb


def paired(j, g1, g2, block):
    """eta(j, g1) - eta(j, g2) and its error from the blocks' differences."""
    nb = len(j) // block
    d = []
    for k in range(nb):
        sl = slice(k * block, (k + 1) * block)
        d.append(sum(j[sl]) / sum(g1[sl]) - sum(j[sl]) / sum(g2[sl]))
    m = sum(j) / sum(g1) - sum(j) / sum(g2)
    md = sum(d) / nb
    return m, math.sqrt(sum((x - md) ** 2 for x in d) / (nb - 1) / nb)


def mean_err(xs, block):
    return sum(xs) / len(xs), block_error(xs, block)[0]


def analyse_mp(folder, every, swap, eq_time, dt, area):
    prof = read_chunks(os.path.join(folder, "profile.txt"))
    flux = read_time(os.path.join(folder, "flux.txt"))
    rec_dt = 100 * dt  # one record per 100 steps
    first = int(round(eq_time / rec_dt))
    prof = prof[first:]
    pmap = {s: v for s, v in ((r[0], r[1]) for r in flux)}
    ys = [r[0] for r in prof[0][1]]
    fits = {"fit": halves_for(1.0, 1.0), "all": halves_for(0.0, 0.0), "inner": halves_for(2.0, 2.0)}
    g = {k: [] for k in fits}
    j = []
    for step, rows in prof:
        vs = [r[2] for r in rows]
        for k, h in fits.items():
            g[k].append(lstsq_slope(ys, vs, h))
        # momentum exchanged during this record (the fix's cumulative total)
        j.append(abs(pmap[step] - pmap[step - 100]) / (2 * rec_dt * area))
    block = int(round(MP_BLOCK / rec_dt))
    eta, eta_err, nb = ratio_error(j, g["fit"], block)
    scan = {}
    for b in (1, 5, 10, 20, 50, 100, 200):
        if b >= rec_dt and len(j) // (b / rec_dt) >= 4:
            scan[b] = ratio_error(j, g["fit"], int(round(b / rec_dt)))[1]
    # the mean profile and temperature per bin
    n = len(prof)
    mean_v = [sum(rows[i][2] for _, rows in prof) / n for i in range(len(ys))]
    mean_vx2 = [sum(rows[i][3] for _, rows in prof) / n for i in range(len(ys))]
    mean_vyz2 = [sum(rows[i][4] for _, rows in prof) / n for i in range(len(ys))]
    temp = [(a - v * v + b) / 3 for a, v, b in zip(mean_vx2, mean_v, mean_vyz2)]
    lin = [t for y, t in zip(ys, temp) if fits["fit"](y) is not None]
    exch = [t for y, t in zip(ys, temp) if y < 1 or 10 < y < 11]
    out = dict(
        every=every,
        swap=swap,
        production=n * rec_dt,
        flux=mean_err(j, block),
        shear_rate=mean_err(g["fit"], block),
        eta=(eta, eta_err),
        blocks=nb,
        error_by_block_length=scan,
        eta_all_slabs=ratio_error(j, g["all"], block)[:2],
        eta_inner=ratio_error(j, g["inner"], block)[:2],
        # the same differences block by block (their common noise cancels)
        all_minus_fit=paired(j, g["all"], g["fit"], block),
        inner_minus_fit=paired(j, g["inner"], g["fit"], block),
        temperature_linear=sum(lin) / len(lin),
        temperature_exchange=sum(exch) / len(exch),
        profile=dict(y=ys, v=mean_v, temperature=temp),
    )
    return out


def analyse_le(folder, g, eq_time, dt):
    rows = read_time(os.path.join(folder, "stress.txt"))
    rec_dt = 100 * dt
    rows = rows[int(round(eq_time / rec_dt)):]
    block = int(round(BLOCK / rec_dt))
    pxy = [r[1] for r in rows]
    t = [r[2] for r in rows]
    eta = [-p / g for p in pxy]
    scan = {b: block_error(eta, int(round(b / rec_dt)))[0] for b in (1, 5, 10, 20, 50, 100, 200)
            if b >= rec_dt and len(eta) // (b / rec_dt) >= 4}
    return dict(shear_rate=g, dt=dt, production=len(rows) * rec_dt, eta=mean_err(eta, block),
                temperature=mean_err(t, block), error_by_block_length=scan)


# ---------------------------------------------------------------------------------------
# fpmd


FPMD_CONFIG = """version = 1
[system]
dimension = 3
box = [10.0, 10.0, 10.0]
number_density = {rho}
kT = {kT}
seed = {seed}
[[types]]
name = "fluid"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["fluid", "fluid"]
cutoff = {rc}
conservative = {{ kind = "dpd", a = {a} }}
dissipation = {{ kind = "friction", gamma_par = {gamma}, gamma_perp = 0.0, s_par = 2.0 }}
[integrator]
kind = "dpd-vv"
timestep = {dt}
[flow]
shear_rate = {g}
[run]
steps = {steps}
equilibration = {eq}
thermo_every = 1
trajectory_every = 0
checkpoint_every = 1000000000
"""


def fpmd_le(name, g, dt, production, seed):
    eq = int(round(LE_EQ / dt))
    text = FPMD_CONFIG.format(rho=RHO, kT=KT, seed=seed, rc=RC, a=A, gamma=GAMMA, dt=dt, g=g,
                              steps=eq + int(round(production / dt)), eq=eq)
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    done = os.path.join(RUNS, name + ".done")
    summary = os.path.join(folder, "summary.json")
    if os.path.exists(done) and open(done).read() == text and os.path.exists(summary):
        print(f"  {name}: cached", flush=True)
    else:
        print(f"  {name}: running fpmd", flush=True)
        with open(path, "w") as f:
            f.write(text)
        subprocess.run([FPMD, "run", path, "--output", folder, "--force", "--threads", "1"], check=True,
                       stdout=subprocess.DEVNULL)
        with open(done, "w") as f:
            f.write(text)
    with open(summary) as f:
        s = json.load(f)
    v = s["analysis"]["lees_edwards"]["viscosity"]
    t = s["statistics"]["temperature"]
    return dict(shear_rate=g, dt=dt, production=production, eta=(v["mean"], v["stderr"]),
                temperature=(t["mean"], t["stderr"]), wall_s=s["performance"]["wall_time_s"])


def fpmd_eq(name, production, seed, eq_time):
    eq = int(round(eq_time / DT))
    text = FPMD_CONFIG.format(rho=RHO, kT=KT, seed=seed, rc=RC, a=A, gamma=GAMMA, dt=DT, g=0.0,
                              steps=eq + int(round(production / DT)), eq=eq).replace("[flow]\nshear_rate = 0.0\n", "")
    folder = os.path.join(RUNS, name)
    os.makedirs(RUNS, exist_ok=True)
    path = os.path.join(RUNS, name + ".toml")
    done = os.path.join(RUNS, name + ".done")
    summary = os.path.join(folder, "summary.json")
    if not (os.path.exists(done) and open(done).read() == text and os.path.exists(summary)):
        print(f"  {name}: running fpmd", flush=True)
        with open(path, "w") as f:
            f.write(text)
        subprocess.run([FPMD, "run", path, "--output", folder, "--force", "--threads", "1"], check=True,
                       stdout=subprocess.DEVNULL)
        with open(done, "w") as f:
            f.write(text)
    with open(summary) as f:
        s = json.load(f)
    st = s["statistics"]
    return dict(production=production, temperature=(st["temperature"]["mean"], st["temperature"]["stderr"]),
                pressure=(st["pressure"]["mean"], st["pressure"]["stderr"]))


# ---------------------------------------------------------------------------------------


def fmt(x, d=4):
    return f"{x[0]:.{d}f} ± {x[1]:.{d}f}"


def main():
    global RUNS
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs: a smoke test")
    ap.add_argument("--only", choices=["mp", "le", "fpmd", "diag"], nargs="+", help="run only these parts")
    args = ap.parse_args()
    mp_runs, le_runs, fpmd_runs, mp_eq, le_eq, mp_skip = MP_RUNS, LE_RUNS, FPMD_LE, MP_EQ, LE_EQ, MP_SKIP
    if args.quick:
        RUNS += "-quick"
        mp_runs = [(n, e, s, 20.0, g0) for n, e, s, _, g0, *_ in MP_RUNS[:1]]
        le_runs = [(n, g, dt, 10.0) for n, g, dt, _ in LE_RUNS if n == PROFILE_RUN]
        fpmd_runs = [(n, g, dt, 10.0) for n, g, dt, _ in FPMD_LE[:1]]
        mp_eq, le_eq, mp_skip = 5.0, 5.0, 5.0
        global BLOCK, MP_BLOCK
        BLOCK = MP_BLOCK = 2.0
    parts = set(args.only or ["mp", "le", "fpmd", "diag"])
    lmp = find_lammps() if parts & {"mp", "le", "diag"} else None
    res_path = os.path.join(RUNS, "results.json")
    results = json.load(open(res_path)) if os.path.exists(res_path) else {}
    start = time.time()
    if "mp" in parts:
        for i, (name, every, swap, production, g0, *rest) in enumerate(mp_runs):
            dt = rest[0] if rest else DT
            steps = int(round((mp_eq + production) / dt))
            text = MP_INPUT.format(common=common("region          box block 0 10 0 20 0 10 units box", 6000,
                                                 1000 + 10 * i, dt), g0=g0, every=every, swap=swap, steps=steps)
            folder = lammps_run(lmp, name, text)
            results[name] = analyse_mp(folder, every, swap, mp_skip, dt, 100.0)
            results[name]["dt"] = dt
            results[name]["wall_s"] = float(open(os.path.join(folder, "wall_s")).read())
    if "le" in parts:
        for i, (name, g, dt, production) in enumerate(le_runs):
            steps = int(round((le_eq + production) / dt))
            template = LE_PROFILE_INPUT if name == PROFILE_RUN else LE_INPUT
            text = template.format(common=common("region          box prism 0 10 0 10 0 10 0 0 0 units box", 3000,
                                                 2000 + 10 * i, dt), vhi=10 * g, L=10, g=g, steps=steps)
            folder = lammps_run(lmp, name, text)
            results[name] = analyse_le(folder, g, le_eq, dt)
            results[name]["wall_s"] = float(open(os.path.join(folder, "wall_s")).read())
    if "diag" in parts:
        # Temperature and pressure at rest (10^3 box, dt = 0.01), LAMMPS and fpmd; the
        # LAMMPS Lees-Edwards profile (v_x and the temperature in 20 slabs) of the last
        # LE run (made with the profile).
        prod = 20.0 if args.quick else DIAG_TIME
        text = EQ_INPUT.format(common=common("region          box block 0 10 0 10 0 10 units box", 3000, 3000, DT),
                               steps=int(round((le_eq + prod) / DT)))
        folder = lammps_run(lmp, "eq_lammps", text)
        rows = read_time(os.path.join(folder, "thermo.txt"))[int(round(le_eq)):]
        block = 10 if not args.quick else 2  # 10 time units: T and p decorrelate within 1
        results["eq_lammps"] = dict(production=prod, temperature=mean_err([r[1] for r in rows], block),
                                    pressure=mean_err([r[2] for r in rows], block))
        results["eq_fpmd"] = fpmd_eq("eq_fpmd", prod, 71, le_eq)
        folder = os.path.join(RUNS, PROFILE_RUN)
        prof = read_chunks(os.path.join(folder, "profile.txt"))[int(round(le_eq)):]
        n = len(prof)
        nb = len(prof[0][1])
        v = [sum(r[i][2] for _, r in prof) / n for i in range(nb)]
        t = [(sum(r[i][3] for _, r in prof) / n - v[i] ** 2 + sum(r[i][4] for _, r in prof) / n) / 3 for i in range(nb)]
        # the slab temperatures' errors from blocks
        block_t = []
        bl = int(round(BLOCK / (100 * DT))) if not args.quick else 2
        for i in range(nb):
            ts = [(r[i][3] - r[i][2] ** 2 + r[i][4]) / 3 for _, r in prof]
            block_t.append(block_error(ts, bl)[0])
        results["le_profile"] = dict(run=PROFILE_RUN, v=v, temperature=t, temperature_err=block_t)
        print("\nat rest (10^3, dt = 0.01): LAMMPS T", fmt(results["eq_lammps"]["temperature"]), "p",
              fmt(results["eq_lammps"]["pressure"], 3), "| fpmd T", fmt(results["eq_fpmd"]["temperature"]), "p",
              fmt(results["eq_fpmd"]["pressure"], 3))
        print("LAMMPS LE profile: slab T", " ".join(f"{x:.4f}" for x in t))
        print("                   slab v", " ".join(f"{x:.3f}" for x in v))
    if "fpmd" in parts:
        for i, (name, g, dt, production) in enumerate(fpmd_runs):
            results[name] = fpmd_le(name, g, dt, production, 61 + i)
    with open(res_path, "w") as f:
        json.dump(results, f, indent=1)
    print(f"\n(study took {time.time() - start:.0f} s)\n")
    print("| run | dt | swap every | swaps | time | flux j | shear rate | η = j/γ̇ | all slabs | inner | T linear | T exch. | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        if "every" in r:
            print(f"| {name} | {r.get('dt', DT)} | {r['every']} | {r['swap']} | {r['production']:.0f} | {fmt(r['flux'])} | "
                  f"{fmt(r['shear_rate'])} | {fmt(r['eta'])} | {fmt(r['eta_all_slabs'])} | {fmt(r['eta_inner'])} | "
                  f"{r['temperature_linear']:.4f} | {r['temperature_exchange']:.4f} | {r.get('wall_s', 0):.0f} |")
    print("\n| run | γ̇ | dt | time | η | T | wall s |")
    print("|---|---|---|---|---|---|---|")
    for name, r in results.items():
        if "every" not in r and "dt" in r:
            print(f"| {name} | {r['shear_rate']} | {r['dt']} | {r['production']:.0f} | {fmt(r['eta'])} | "
                  f"{fmt(r['temperature'])} | {r.get('wall_s', 0):.0f} |")
    # Runs at the same settings pooled: the weighted mean, and its error from the
    # runs' own errors and from their scatter (the larger is quoted).
    groups = {}
    for name, r in results.items():
        if "every" not in r and "dt" not in r:
            continue
        key = (f"LAMMPS MP, swaps every {r['every']} step(s), dt = {r.get('dt', DT)}" if "every" in r
               else f"{'fpmd' if name.startswith('fpmd') else 'LAMMPS'} LE, γ̇ = {r['shear_rate']}, dt = {r['dt']}")
        groups.setdefault(key, []).append(r)
    print("\n| pooled | runs | shear rate | η | scatter error | χ²/dof |")
    print("|---|---|---|---|---|---|")
    for key, rs in groups.items():
        w = [1 / r["eta"][1] ** 2 for r in rs]
        m = sum(wi * r["eta"][0] for wi, r in zip(w, rs)) / sum(w)
        e = 1 / math.sqrt(sum(w))
        g = sum(r["shear_rate"][0] if isinstance(r["shear_rate"], (list, tuple)) else r["shear_rate"] for r in rs) / len(rs)
        if len(rs) > 1:
            chi2 = sum(wi * (r["eta"][0] - m) ** 2 for wi, r in zip(w, rs)) / (len(rs) - 1)
            xs = [r["eta"][0] for r in rs]
            sc = math.sqrt(sum((x - sum(xs) / len(xs)) ** 2 for x in xs) / (len(xs) - 1) / len(xs))
            print(f"| {key} | {len(rs)} | {g:.3f} | {m:.4f} ± {max(e, e * math.sqrt(chi2)):.4f} | {sc:.4f} | {chi2:.2f} |")
        else:
            print(f"| {key} | 1 | {g:.3f} | {m:.4f} ± {e:.4f} | – | – |")
    print()
    for name, r in results.items():
        if "error_by_block_length" in r:
            print(name, "error by block length:", {k: round(v, 4) for k, v in r["error_by_block_length"].items()})


if __name__ == "__main__":
    sys.exit(main())
