#!/usr/bin/env python3
"""Benchmark fpmd against LAMMPS on the Groot-Warren DPD fluid (see bench/README.md).

One command, from the repository root:

    python3 bench/compare.py

What it does:

1. Makes the virtual environment ``bench/.venv`` if it is missing and installs LAMMPS
   and MPICH from PyPI into it (``pip install lammps mpich``). The wheel's ``lmp``
   script is a Python wrapper; the benchmark runs the real executable beside
   ``lammps/__init__.py`` directly (with ``LD_LIBRARY_PATH`` pointing at the MPICH
   wheel's ``libmpi``, as the wrapper does), so that the memory and CPU figures are
   those of LAMMPS alone. ``mpirun`` is the MPICH wheel's Hydra launcher,
   ``bench/.venv/bin/mpirun``.
2. Builds fpmd (``cargo build --release -p fpmd``) and copies the binary to
   ``bench/.bin/fpmd``, so that a concurrent rebuild of ``target/`` cannot change the
   program under test (``--fpmd PATH`` benchmarks another binary instead); then, if
   Debian's MPICH is installed (``mpicc.mpich``, ``mpirun.mpich``), the same with the
   ``mpi`` feature (``MPICC=mpicc.mpich cargo build --release -p fpmd --features
   mpi``, in the target directory's ``mpi/`` so that ``target/release/fpmd`` stays the
   default build) to ``bench/.bin/fpmd-mpi`` (``--fpmd-mpi PATH`` for another one).
   Both honour ``CARGO_TARGET_DIR``.
3. Runs the same systems in both codes: Groot-Warren DPD (rho = 3, a = 25, gamma = 4.5,
   kT = 1, rc = 1, dt = 0.04, mass 1, uniformly random start, cubic periodic box of
   edge (N/3)^(1/3); LAMMPS with a neighbour skin of 0.3 rebuilt when any particle has
   moved more than half the skin, fpmd with its cell list rebuilt every step) at N = 24 000 and 192 000; transverse DPD (LAMMPS ``dpd/ext``,
   gamma_par = gamma_perp = 4.5, s = 1, which is fpmd's s_par = s_perp = 2 with frozen
   spins) at N = 24 000; and fpmd's fluid particle model with spin (inertia 0.1,
   gamma_par = gamma_perp = 4.5) at N = 24 000, against fpmd's own DPD. Each code runs
   on 1 thread and on 2: LAMMPS serially, with OpenMP (``-sf omp -pk omp 2``) and with
   MPI (``mpirun -np 2``); fpmd with ``--threads 1`` and ``--threads 2``, and (DPD only)
   on 2 MPI ranks of 1 thread each (``mpirun.mpich -np 2 fpmd-mpi ... --threads 1``:
   Debian's launcher, as the binary links Debian's libmpich, not the wheel's).
4. Times only the steps after a warm-up (the random start relaxes over the first
   ~200 steps; at N = 192 000 the warm-up is cut to 50 steps to keep the benchmark
   short, so its temperature is still about 1% high there): LAMMPS runs ``run W``
   then ``run T`` and the figure is N T / (the "Loop time" of the second run); fpmd runs W steps once (writing a checkpoint), then
   resumes copies of that checkpoint for T more steps with each thread count
   (``fpmd run --resume DIR/checkpoint --steps W+T --threads k``) and the figure is
   N T over the resumed invocation's step loop (``wall_time_s`` of its
   ``summary.json``, as LAMMPS' loop time: start-up, reading the checkpoint and the
   first neighbour build are outside both) less the checkpoint fpmd writes at the end
   (``checkpoint_s``; LAMMPS writes no restart file). fpmd gives the same
   trajectory whatever the thread count, so the 1- and 2-thread runs time identical
   work; the MPI runs resume the same checkpoint under ``mpirun.mpich -np 2`` (their
   ``thermo.csv`` is checked to be the 1-thread run's, byte for byte).
5. Measures the peak memory of every run: ``ru_maxrss`` from ``wait4`` of the process
   (for ``mpirun``, LAMMPS' or fpmd's, the peak of the sum of the ranks' resident sets,
   sampled every 50 ms from /proc), divided by N; and the marginal memory per particle
   between N = 24 000 and N = 192 000, which leaves out the fixed cost of code and
   libraries.
6. Reads the mean temperature and pressure over the timed steps (thermo rows every 50
   steps after the warm-up) from the LAMMPS log and fpmd's ``thermo.csv``; and, for
   fpmd's MPI runs, rank 0's communication figures from ``summary.json``
   (``performance.communication``, which counts the step loop only, as its wall time
   does): the counts (exchanges, messages, bytes) and seconds over the timed steps.
   A resume of the same checkpoint for no steps is run too: its figures (zero for the
   loop; nonzero only with an fpmd older than the loop-only counters, whose figures
   counted from the start) are subtracted from the counts, and it gives the start-up's
   cell sorts.
7. Prints the tables and writes them to ``bench/results/latest.md`` (raw figures in
   ``bench/results/latest.json``, run folders in ``bench/results/work/``; a ``--quick``
   run writes ``latest-quick.md`` and ``.json`` instead).

The machine this is meant for has 2 cores. Other work on the machine disturbs the
timings, and so do the machine's other guests, through the last-level cache they
share: before every round the benchmark samples how far the cache this guest gets
reaches (the ``cache_probe`` example of fpmd-core, built with ``cargo build --release
-p fpmd-core --example cache_probe``: the ns per load of a pointer chase through 4 MB)
and how long data takes to move from one of its CPUs to the other (the
``transfer_probe`` example: ns per cache line read just after the other CPU wrote it,
about 1.0 out of the slow spells of fpmd's two threads and 2.7–3.0 in them), and prints
both ranges under the tables. Besides, every run's CPU use (CPU seconds / wall seconds; LAMMPS' own figure for the
timed run, for fpmd that of the whole resumed process) and the share of its threads'
time spent waiting for a CPU (run-queue delay from /proc/PID/task/TID/schedstat) are
reported so that a disturbed figure shows; a run that waited more than 10% of the
time is run once more and the faster try kept (``--retries``). When run as root the
benchmark also raises the priority of its runs (``--nice``, default -20; 0 leaves
priorities alone): each run gets a session of its own, and that session's scheduler
autogroup and the process get the niceness, so that background jobs disturb it less.

Options: ``--steps T --warmup W`` (24 000-particle systems, default 200 and 200),
``--big-steps --big-warmup`` (192 000, default 50 and 50), ``--quick`` (N = 3000 and
24 000, few steps: a test of the script, not a benchmark), ``--skip-lammps``,
``--skip-mpi``, ``--fpmd PATH``, ``--fpmd-mpi PATH``, ``--nice N``, ``--retries N``,
``--repeat K`` (each timed run K times, LAMMPS' and fpmd's alike, in K rounds: each
round makes one try of every timed run of a system in turn, so that a slow spell of
the machine falls on all of them alike; the FPM runs are in the rounds of the
N = 24 000 DPD system they are compared with; the try with the median rate counts,
and the note under the tables gives every try's rate).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import glob
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from statistics import median

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
VENV = BENCH / ".venv"
RESULTS = BENCH / "results"
WORK = RESULTS / "work"
BIN = BENCH / ".bin"

# The physics (Groot & Warren, J. Chem. Phys. 107, 4423 (1997)).
RHO = 3.0
A = 25.0
GAMMA = 4.5
KT = 1.0
RC = 1.0
DT = 0.04
SKIN = 0.3
THERMO_EVERY = 50
INERTIA = 0.1  # FPM with spin
SEED = 4321

# The targets of the performance issue.
TARGETS = {
    "dpd1": 4.0,  # fpmd DPD 1 thread / LAMMPS pair_style dpd serial
    "dpd2_lammps": 4.0,  # fpmd DPD 2 threads / LAMMPS' better 2-process figure
    "dpd2_scaling": 1.8,  # fpmd 2 threads / fpmd 1 thread
    "mpi2_scaling": 1.8,  # fpmd 2 MPI ranks / fpmd 1 thread
    "mpi2_lammps": 4.0,  # fpmd 2 MPI ranks / LAMMPS mpirun -np 2
    "ext1": 4.0,  # fpmd transverse DPD / LAMMPS dpd/ext
    "fpm_cost": 1.6,  # fpmd FPM with spin / fpmd DPD, cost per step (at most)
    "bytes_per_particle": 200.0,  # at most
}


def log(msg: str) -> None:
    print(msg, flush=True)


# ---------------------------------------------------------------------------------------
# Set-up: LAMMPS in a virtual environment, fpmd from cargo.


def venv_python() -> Path:
    return VENV / "bin" / "python"


def find_lammps() -> dict | None:
    """The real LAMMPS executable of the wheel, MPICH's library folder and mpirun."""
    exes = sorted(glob.glob(str(VENV / "lib" / "python3*" / "site-packages" / "lammps" / "lmp")))
    libmpi = sorted(glob.glob(str(VENV / "lib" / "**" / "libmpi.so*"), recursive=True))
    mpirun = VENV / "bin" / "mpirun"
    if not exes or not libmpi or not mpirun.exists():
        return None
    return {"lmp": exes[0], "libdir": str(Path(libmpi[0]).parent), "mpirun": str(mpirun)}


def ensure_lammps() -> dict:
    if not venv_python().exists():
        log(f"creating the virtual environment {VENV}")
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    found = find_lammps()
    if found is None:
        log("installing LAMMPS and MPICH from PyPI into bench/.venv (pip install lammps mpich)")
        subprocess.run([str(venv_python()), "-m", "pip", "install", "--quiet", "lammps", "mpich"], check=True)
        found = find_lammps()
    if found is None:
        sys.exit("error: the lammps wheel did not provide an lmp executable and the mpich wheel no mpirun")
    env = lammps_env(found, 1)
    out = subprocess.run([found["lmp"], "-h"], env=env, capture_output=True, text=True).stdout
    for need in ("DPD-BASIC", "OPENMP"):
        if need not in out:
            sys.exit(f"error: this LAMMPS lacks the {need} package")
    m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)", out)
    found["version"] = m.group(1).strip() if m else "unknown"
    return found


def lammps_env(lmp: dict, omp_threads: int) -> dict:
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = ":".join(x for x in (env.get("LD_LIBRARY_PATH", ""), lmp["libdir"]) if x)
    env["OMP_NUM_THREADS"] = str(omp_threads)
    return env


def cargo_target_dir() -> Path:
    """Where cargo puts its build: ``CARGO_TARGET_DIR`` (relative to the checkout) or ``target/``."""
    return ROOT / os.environ.get("CARGO_TARGET_DIR", "target")


def build_fpmd(features: list[str] | None = None, name: str = "fpmd", env: dict | None = None) -> Path:
    cmd = ["cargo", "build", "--release", "-p", "fpmd"] + (["--features", ",".join(features)] if features else [])
    shown = " ".join(f"{k}={v}" for k, v in (env or {}).items())
    log(f"building fpmd: {shown + ' ' if shown else ''}{' '.join(cmd)}")
    full = dict(os.environ, **(env or {}))
    subprocess.run(cmd, cwd=ROOT, check=True, env=full)
    BIN.mkdir(parents=True, exist_ok=True)
    dest = BIN / name
    tmp = BIN / f"{name}.tmp"
    shutil.copy2(ROOT / full.get("CARGO_TARGET_DIR", "target") / "release" / "fpmd", tmp)
    os.replace(tmp, dest)
    return dest


# How far the last-level cache this guest gets reaches, sampled before every round of
# timed runs: ns per load of a pointer chase through 4 MB (the cache_probe example).
CACHE_MB = 4
CACHE_NS: list[float] = []
CACHE_PROBE: Path | None = None
# The transfer probe's samples: ns per cache line read by one CPU just after the other
# wrote it (the machine's slow spells for fpmd's two threads), before each round.
TRANSFER_NS: list[float] = []
TRANSFER_PROBE: Path | None = None


def build_probe(name: str) -> Path | None:
    """The example `name` of fpmd-core, built and copied to bench/.bin; None (and a
    note) if it does not build."""
    cmd = ["cargo", "build", "--release", "-p", "fpmd-core", "--example", name]
    log(f"building {name}: {' '.join(cmd)}")
    if subprocess.run(cmd, cwd=ROOT).returncode != 0:
        log(f"note: {name} did not build; its samples are left out")
        return None
    BIN.mkdir(parents=True, exist_ok=True)
    dest = BIN / name
    shutil.copy2(cargo_target_dir() / "release" / "examples" / name, dest)
    return dest


def probe_range(xs: list[float], digits: int, unit: str) -> str:
    """A probe's samples in words: their range with `unit`, median and number."""
    lo, hi, mid = (f"{x:.{digits}f}" for x in (min(xs), max(xs), median(xs)))
    return f"{lo}–{hi} {unit}, median {mid}, over {len(xs)} samples"


def sample_probes() -> None:
    """One sample of the cache probe into CACHE_NS and one of the transfer probe into
    TRANSFER_NS (nothing of a probe that is not built)."""
    if CACHE_PROBE is not None:
        p = subprocess.run([str(CACHE_PROBE), "1", str(CACHE_MB)], capture_output=True, text=True, timeout=120)
        m = re.search(rf"{CACHE_MB} MB\s+([\d.]+) ns", p.stdout)
        if p.returncode == 0 and m:
            CACHE_NS.append(float(m.group(1)))
    if TRANSFER_PROBE is not None:
        p = subprocess.run([str(TRANSFER_PROBE), "1"], capture_output=True, text=True, timeout=120)
        m = re.search(r"across\s+([\d.]+) ns/line", p.stdout)
        if p.returncode == 0 and m:
            TRANSFER_NS.append(float(m.group(1)))


def find_mpich(build: bool) -> tuple[dict | None, str]:
    """Debian's MPICH, which fpmd's ``mpi`` feature builds against: its launcher (and,
    to `build`, its compiler wrapper), or None and what is missing."""
    mpirun, mpicc = shutil.which("mpirun.mpich"), shutil.which("mpicc.mpich")
    need = [("mpirun.mpich", mpirun)] + ([("mpicc.mpich", mpicc)] if build else [])
    missing = [name for name, path in need if not path]
    if missing:
        return None, " and ".join(missing) + " not found (Debian: apt-get install mpich libmpich-dev libclang-dev)"
    out = subprocess.run([mpirun, "--version"], capture_output=True, text=True).stdout
    m = re.search(r"Version:\s+(\S+)", out)
    return {"mpirun": mpirun, "mpicc": mpicc, "version": f"MPICH {m.group(1) if m else 'unknown'}"}, ""


def git_describe() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "crates"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        return rev.stdout.strip() + ("+uncommitted changes in crates/" if dirty.stdout.strip() else "")
    except OSError:
        return "unknown"


# ---------------------------------------------------------------------------------------
# Running a process: wall time, CPU time, peak memory.


def _children_of(root: int) -> list[int]:
    parent = {}
    for stat in glob.glob("/proc/[0-9]*/stat"):
        try:
            with open(stat) as f:
                text = f.read()
        except OSError:
            continue
        pid = int(text.split(" ", 1)[0])
        rest = text.rsplit(")", 1)[1].split()
        parent[pid] = int(rest[1])
    out, frontier = [], [root]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.extend(kids)
        frontier.extend(kids)
    return out


def _rss_kb(pid: int, comm: str) -> int:
    try:
        with open(f"/proc/{pid}/comm") as f:
            if f.read().strip() != comm:
                return 0
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def _hwm_kb(pid: int) -> int:
    """The peak resident set of the program `pid` runs now (VmHWM: since its exec)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def run_process(cmd: list[str], env: dict | None, cwd: Path, nice: int, tree_comm: str | None = None) -> dict:
    """Run `cmd`; return wall, CPU seconds, peak RSS (bytes) and the exit code.

    The peak is the program's VmHWM, sampled every 50 ms (the last sample before it
    exits counts). Not the child's `ru_maxrss`: that includes the resident set of the
    forked copy of this Python process before the exec (11–15 MB), a floor under every
    small run. With `tree_comm`, the peak is that of the sum of the resident sets of
    the descendants named `tree_comm` (the ranks under mpirun), sampled every 50 ms.
    """

    def lower_priority() -> None:
        # With the kernel's autogroup scheduling (sched_autogroup_enabled), a nice value
        # only ranks threads within their session's group; groups share the CPUs by
        # their own nice value. So the run gets a session (a group) of its own, and
        # that group the niceness.
        if nice:
            try:
                os.setsid()
                with open("/proc/self/autogroup", "w") as f:
                    f.write(str(nice))
            except OSError:
                pass
            try:
                os.nice(nice)
            except OSError:
                pass

    stdout = open(cwd / "stdout.txt", "w")
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=stdout, stderr=subprocess.STDOUT, preexec_fn=lower_priority)
    peak_tree = [0]
    peak_hwm = [0]
    done = threading.Event()

    reniced: set[int] = set()
    sched: dict[tuple[int, int], tuple[int, int]] = {}  # (pid, tid) -> (cpu ns, run-queue wait ns)

    def read_sched(pids: list[int]) -> None:
        for p in pids:
            try:
                tids = os.listdir(f"/proc/{p}/task")
            except OSError:
                continue
            for t in tids:
                try:
                    with open(f"/proc/{p}/task/{t}/schedstat") as f:
                        cpu, delay, _ = f.read().split()
                    sched[(p, int(t))] = (int(cpu), int(delay))
                except (OSError, ValueError):
                    pass

    def sample() -> None:
        while not done.wait(0.05):
            kids = _children_of(proc.pid) if tree_comm else []
            read_sched([proc.pid] + kids)
            if nice:
                # mpirun (Hydra) starts each rank in a session of its own: give those
                # sessions' autogroups the niceness too.
                for p in set(kids) - reniced:
                    reniced.add(p)
                    try:
                        with open(f"/proc/{p}/autogroup", "w") as f:
                            f.write(str(nice))
                    except OSError:
                        pass
            total = sum(_rss_kb(p, tree_comm) for p in kids)
            peak_tree[0] = max(peak_tree[0], total)
            if not tree_comm:
                peak_hwm[0] = max(peak_hwm[0], _hwm_kb(proc.pid))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    done.set()
    sampler.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    stdout.close()
    if tree_comm:
        peak = peak_tree[0] * 1024
    else:
        # Runs shorter than a sample fall back on ru_maxrss (an overestimate).
        peak = (peak_hwm[0] or ru.ru_maxrss) * 1024
    return {
        "rc": proc.returncode,
        "process_wall_s": wall,
        "cpu_s": ru.ru_utime + ru.ru_stime,
        "peak_rss_bytes": peak,
        # Time the run's threads spent runnable but waiting for a CPU (other work on
        # the machine), from /proc/PID/task/TID/schedstat, sampled every 50 ms.
        "run_queue_wait_s": sum(d for _, d in sched.values()) * 1e-9,
    }


def loadavg() -> float:
    try:
        return float(open("/proc/loadavg").read().split()[0])
    except OSError:
        return float("nan")


def mean(xs: list[float]) -> float:
    return sum(xs) / len(xs) if xs else float("nan")


def stderr(xs: list[float]) -> float:
    """The standard error of the mean of rows taken as independent (nan for one row)."""
    if len(xs) < 2:
        return float("nan")
    m = mean(xs)
    return (sum((x - m) ** 2 for x in xs) / (len(xs) - 1) / len(xs)) ** 0.5


# ---------------------------------------------------------------------------------------
# LAMMPS.

LAMMPS_INPUT = """\
# {title}, written by bench/compare.py
units           lj
atom_style      atomic
dimension       3
boundary        p p p
region          box block 0 {L!r} 0 {L!r} 0 {L!r} units box
create_box      1 box
create_atoms    1 random {N} {seed} box
mass            1 1.0
pair_style      {pair_style}
pair_coeff      * * {pair_coeff}
velocity        all create {kT} {vseed} dist gaussian mom yes
neighbor        {skin} bin
neigh_modify    delay 0 every 1 check yes
comm_modify     vel yes
fix             1 all nve
timestep        {dt}
thermo_style    custom step temp press pe ke
thermo          {thermo}
run             {warmup}
run             {steps}
"""


def lammps_input(model: str, n: int, warmup: int, steps: int) -> str:
    L = box_edge(n)
    if model == "dpd":
        style, coeff, title = f"dpd {KT} {RC} {SEED + 1}", f"{A} {GAMMA}", "Groot-Warren DPD"
    elif model == "ext":
        style = f"dpd/ext {KT} {RC} {SEED + 1}"
        coeff, title = f"{A} {GAMMA} {GAMMA} 1.0 1.0", "transverse DPD (dpd/ext)"
    else:
        raise ValueError(model)
    return LAMMPS_INPUT.format(
        title=title,
        L=L,
        N=n,
        seed=SEED,
        vseed=SEED + 2,
        pair_style=style,
        pair_coeff=coeff,
        kT=KT,
        skin=SKIN,
        dt=DT,
        thermo=THERMO_EVERY,
        warmup=warmup,
        steps=steps,
    )


def parse_lammps_log(path: Path, warmup: int) -> dict:
    text = path.read_text()
    loops = list(re.finditer(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text))
    if len(loops) < 2:
        raise RuntimeError(f"{path}: no second run found")
    last = loops[-1]
    loop_time, procs, steps, atoms = float(last.group(1)), int(last.group(2)), int(last.group(3)), int(last.group(4))
    tail = text[last.end() :]
    cpu = re.search(r"([\d.]+)% CPU use with (\d+) MPI tasks x (\d+) OpenMP threads", tail)
    builds = re.search(r"Neighbor list builds = (\d+)", tail)
    sections = {}
    for name in ("Pair", "Neigh", "Comm", "Output", "Modify", "Other"):
        m = re.search(rf"^{name}\s+\|\s+([\d.eE+-]+)\s+\|\s+([\d.eE+-]+)", tail, re.M)
        if m:
            sections[name] = float(m.group(2))  # average over ranks
    # The thermo block of the timed run: between the last "Step" header and its loop line.
    head = text[: last.start()]
    hdr = head.rfind("   Step")
    if hdr < 0:
        hdr = head.rfind("Step ")
    lines = head[hdr:].splitlines()
    cols = lines[0].split()
    rows = []
    for line in lines[1:]:
        parts = line.split()
        if len(parts) != len(cols):
            break
        try:
            rows.append(dict(zip(cols, map(float, parts))))
        except ValueError:
            break
    timed = [r for r in rows if r["Step"] > warmup]
    return {
        "loop_time_s": loop_time,
        "procs": procs,
        "steps": steps,
        "atoms": atoms,
        "particle_steps_per_s": atoms * steps / loop_time,
        # LAMMPS reports the CPU time per MPI task (all its threads) over the wall time.
        "cpu_use": float(cpu.group(1)) / 100.0 * int(cpu.group(2)) if cpu else float("nan"),
        "neighbor_builds": int(builds.group(1)) if builds else None,
        "sections_s": sections,
        "temperature": mean([r["Temp"] for r in timed]),
        "temperature_err": stderr([r["Temp"] for r in timed]),
        "pressure": mean([r["Press"] for r in timed]),
        "pressure_err": stderr([r["Press"] for r in timed]),
        "thermo_rows": len(timed),
    }


def run_lammps(lmp: dict, model: str, n: int, warmup: int, steps: int, variant: str, nice: int, t: int = 1) -> dict:
    d = WORK / (f"lammps_{model}_{n}_{variant}" + (f"_try{t}" if t > 1 else ""))
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    (d / "in.lmp").write_text(lammps_input(model, n, warmup, steps))
    base = [lmp["lmp"], "-in", "in.lmp", "-log", "log.lammps", "-screen", "none"]
    tree = None
    if variant == "serial":
        cmd, env, label, threads = base, lammps_env(lmp, 1), "1 process", 1
    elif variant == "omp2":
        cmd, env, label, threads = base + ["-sf", "omp", "-pk", "omp", "2"], lammps_env(lmp, 2), "OpenMP ×2", 2
    elif variant == "mpi2":
        cmd, env, label, threads = [lmp["mpirun"], "-np", "2"] + base, lammps_env(lmp, 1), "MPI ×2", 2
        tree = "lmp"
    else:
        raise ValueError(variant)
    load = loadavg()
    proc = run_process(cmd, env, d, nice, tree_comm=tree)
    if proc["rc"] != 0:
        raise RuntimeError(f"LAMMPS failed ({proc['rc']}) in {d}: see {d / 'stdout.txt'}")
    res = parse_lammps_log(d / "log.lammps", warmup)
    res.update(proc)
    res.update(
        {
            "code": "LAMMPS",
            "variant": label,
            "threads": threads,
            "model": model,
            "n": n,
            "load_before": load,
            "dir": str(d),
        }
    )
    return res


# ---------------------------------------------------------------------------------------
# fpmd.


def box_edge(n: int) -> float:
    # Rounded so that N = 24 000 and 192 000 give the edges 20 and 40 exactly.
    return round((n / RHO) ** (1.0 / 3.0), 10)


def fpmd_config(model: str, n: int, steps: int, dt: float) -> str:
    L = box_edge(n)
    if model == "dpd":
        inertia, dissipation = '"frozen"', f"gamma_par = {GAMMA}, gamma_perp = 0.0, s_par = 2.0"
    elif model == "ext":
        inertia = '"frozen"'
        dissipation = f"gamma_par = {GAMMA}, gamma_perp = {GAMMA}, s_par = 2.0, s_perp = 2.0"
    elif model == "fpm":
        inertia = repr(INERTIA)
        dissipation = f"gamma_par = {GAMMA}, gamma_perp = {GAMMA}, s_par = 2.0, s_perp = 2.0"
    else:
        raise ValueError(model)
    return f"""\
# {model}, N = {n}, written by bench/compare.py
version = 1

[system]
dimension = 3
box = [{L!r}, {L!r}, {L!r}]
particles = {n}
kT = {KT}
seed = {SEED}

[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}

[[pairs]]
types = ["fluid", "fluid"]
cutoff = {RC}
conservative = {{ kind = "dpd", a = {A} }}
dissipation = {{ kind = "friction", {dissipation} }}

[integrator]
kind = "dpd-vv"
timestep = {dt}
lambda = 0.5

[run]
steps = {steps}
equilibration = {steps}
thermo_every = {THERMO_EVERY}
"""


class FpmdFailed(RuntimeError):
    pass


# The fresh (warm-up) fpmd runs, for their memory: the timed runs are resumed ones.
WARMUPS: list[dict] = []


def fpmd_runners(
    fpmd: Path,
    model: str,
    n: int,
    warmup: int,
    steps: int,
    threads: list[int],
    nice: int,
    dt: float = DT,
    mpi: dict | None = None,
) -> tuple[list, object]:
    """A fresh warm-up run, made now; then its checkpoint resumed on each thread count
    and, with `mpi` (``find_mpich``'s dict with the ``fpmd`` binary of the mpi feature
    and the number of ``ranks``), on that many MPI ranks of 1 thread each, not yet made:
    `(label, run(try))` for each, and what to call on their results, in that order,
    once they are made (it checks a split run's thermo rows against the 1-thread
    run's, and returns the results)."""
    tag = f"fpmd_{model}_{n}" + ("" if dt == DT else f"_dt{dt}")
    warm = WORK / f"{tag}_warmup"
    if warm.exists():
        shutil.rmtree(warm)
    warm.mkdir(parents=True)
    (warm / "config.in.toml").write_text(fpmd_config(model, n, warmup, dt))
    out = warm / "run"
    cmd = [str(fpmd), "run", "config.in.toml", "--output", "run", "--threads", str(max(threads))]
    proc = run_process(cmd, None, warm, nice)
    if proc["rc"] != 0:
        raise FpmdFailed(f"fpmd warm-up failed ({proc['rc']}) in {warm}: {(warm / 'stdout.txt').read_text()[-800:]}")
    WARMUPS.append({"model": model, "n": n, "dt": dt, "threads": max(threads), "steps": warmup, **proc})
    runners = [
        (
            f"fpmd {model} N={n} {k} thread" + ("s" if k > 1 else ""),
            lambda t, k=k: _fpmd_timed(fpmd, tag, out, model, n, warmup, steps, k, nice, dt, t),
        )
        for k in threads
    ]
    if mpi:
        start = _fpmd_mpi_startup(mpi, tag, out, n, warmup, nice)
        runners.append(
            (
                f"fpmd {model} N={n} MPI ×{mpi['ranks']}",
                lambda t: _fpmd_timed(mpi["fpmd"], tag, out, model, n, warmup, steps, 1, nice, dt, t, mpi, start),
            )
        )

    def finish(results: list[dict]) -> list[dict]:
        if mpi:
            # A split run is bitwise one process's: the same thermo rows, to the last digit.
            r = results[-1]
            one = next((x for x in results[:-1] if x["threads"] == 1), None)
            if one:
                mine, theirs = (Path(x["dir"]) / "run" / "thermo.csv" for x in (r, one))
                r["thermo_as_1_thread"] = mine.read_bytes() == theirs.read_bytes()
        return results

    return runners, finish


def _mpi_cmd(mpi: dict, fpmd: Path, args: list[str]) -> tuple[list[str], str]:
    """The command line of fpmd under Debian's mpirun, and the ranks' process name
    (for the sum of their resident sets)."""
    return [mpi["mpirun"], "-np", str(mpi["ranks"]), str(fpmd)] + args, fpmd.name[:15]


def _fpmd_mpi_startup(mpi: dict, tag: str, out: Path, n: int, warmup: int, nice: int) -> dict:
    """The warm-up checkpoint resumed under mpirun for no steps: what the start-up
    (the distribution of the checkpoint, the first ghost exchange and sort) adds to the
    communication figures and cell sorts of a resumed split run."""
    d = WORK / f"{tag}_mpi{mpi['ranks']}_startup"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    shutil.copytree(out, d / "run")
    args = ["run", "--resume", "run/checkpoint", "--steps", str(warmup), "--threads", "1"]
    cmd, tree = _mpi_cmd(mpi, mpi["fpmd"], args)
    proc = run_process(cmd, None, d, nice, tree_comm=tree)
    if proc["rc"] != 0:
        raise FpmdFailed(f"fpmd failed ({proc['rc']}) in {d}: {(d / 'stdout.txt').read_text()[-800:]}")
    summary = json.loads((d / "run" / "summary.json").read_text())
    perf = summary["performance"]
    if summary.get("ranks") != mpi["ranks"] or "communication" not in perf:
        raise RuntimeError(f"{mpi['fpmd']} did not run split on {mpi['ranks']} ranks (built without the mpi feature?)")
    return {
        "n": n,
        "communication": perf["communication"],
        "cell_sorts": perf.get("cell_sorts", 0),
        "sections_s": {
            "Neigh": perf.get("neighbor_s", 0.0),
            "Forces": perf.get("forces_s", 0.0),
            "Integrate": perf.get("integration_s", 0.0),
        },
        "wall_time_s": perf["wall_time_s"],
        "peak_rss_bytes": proc["peak_rss_bytes"],
        "process_wall_s": proc["process_wall_s"],
        "dir": str(d),
    }


def _fpmd_timed(
    fpmd: Path,
    tag: str,
    out: Path,
    model: str,
    n: int,
    warmup: int,
    steps: int,
    k: int,
    nice: int,
    dt: float,
    t: int,
    mpi: dict | None = None,
    start: dict | None = None,
) -> dict:
    """The checkpoint `out` resumed for `steps` steps on `k` threads (on each of
    ``mpi["ranks"]`` MPI ranks with `mpi`; `start` is then ``_fpmd_mpi_startup``'s)."""
    ranks = mpi["ranks"] if mpi else 1
    d = WORK / (f"{tag}_" + (f"mpi{ranks}" if mpi else f"t{k}") + (f"_try{t}" if t > 1 else ""))
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    shutil.copytree(out, d / "run")
    args = ["run", "--resume", "run/checkpoint", "--steps", str(warmup + steps), "--threads", str(k)]
    cmd, tree = _mpi_cmd(mpi, fpmd, args) if mpi else ([str(fpmd)] + args, None)
    load = loadavg()
    proc = run_process(cmd, None, d, nice, tree_comm=tree)
    if proc["rc"] != 0:
        msg = (d / "stdout.txt").read_text()[-800:]
        raise FpmdFailed(f"fpmd failed ({proc['rc']}) in {d}: {msg}")
    summary = json.loads((d / "run" / "summary.json").read_text())
    perf = summary["performance"]
    if perf["steps_this_invocation"] != steps:
        raise RuntimeError(f"{d}: timed {perf['steps_this_invocation']} steps, not {steps}")
    if summary.get("ranks", 1) != ranks:
        raise RuntimeError(f"{d}: ran on {summary.get('ranks', 1)} ranks, not {ranks} (built without the mpi feature?)")
    with open(d / "run" / "thermo.csv") as f:
        rows = [r for r in csv.DictReader(f) if int(r["step"]) > warmup]
    checkpoint_s = perf.get("checkpoint_s", 0.0)
    wall = step_loop_s(perf)
    res = {
        "code": "fpmd",
        "variant": f"MPI ×{ranks}" if mpi else f"{k} thread" + ("s" if k > 1 else ""),
        # Threads of all ranks together (for the share of their time spent waiting).
        "threads": k * ranks,
        "ranks": ranks,
        "model": model,
        "n": n,
        "dt": dt,
        "steps": steps,
        "loop_time_s": wall,
        "checkpoint_s": checkpoint_s,
        "particle_steps_per_s": n * steps / wall,
        "neighbor_builds": perf.get("cell_sorts"),
        "sections_s": {
            "Neigh": perf.get("neighbor_s", float("nan")),
            "Forces": perf.get("forces_s", float("nan")),
            "Integrate": perf.get("integration_s", float("nan")),
        },
        "temperature": mean([float(r["temperature"]) for r in rows]),
        "temperature_err": stderr([float(r["temperature"]) for r in rows]),
        "pressure": mean([float(r["pressure"]) for r in rows]),
        "pressure_err": stderr([float(r["pressure"]) for r in rows]),
        "spin_temperature": mean([float(r["spin_temperature"]) for r in rows]),
        "thermo_rows": len(rows),
        "load_before": load,
        "dir": str(d),
    }
    res.update(proc)
    # CPU use over the step loop: the process's CPU time less what start-up cost
    # is not known, so this is CPU seconds over the process's wall time (under mpirun,
    # that of mpirun and all it started).
    res["cpu_use"] = proc["cpu_s"] / proc["process_wall_s"]
    if mpi:
        # Rank 0's figures cover the step loop (an older fpmd counted from its start:
        # less the start-up run's counts, which are deterministic, they are the timed
        # steps' either way; its seconds are not subtracted, start-up waits vary).
        comm, comm0 = perf["communication"], start["communication"]
        res["communication"] = comm
        res["communication_startup"] = comm0
        res["communication_steps"] = {x: comm[x] - comm0[x] for x in ("exchanges", "messages", "bytes_sent")}
        res["neighbor_builds_startup"] = start["cell_sorts"]
        res["startup_dir"] = start["dir"]
    return res


def step_loop_s(perf: dict) -> float:
    """The seconds of fpmd's step loop in a summary.json's `performance`, less the
    checkpoint written at its end (encoded, synced, renamed): part of the loop but not
    of stepping. LAMMPS' loop time has no restart file in it (its input writes none;
    `write_restart` after `run` would be outside the loop)."""
    return perf["wall_time_s"] - perf.get("checkpoint_s", 0.0)


RETRIES = 1  # extra tries of a run that other work disturbed (set by --retries)
REPEAT = 1  # times each timed run is made, the median kept (set by --repeat)


def disturbed(r: dict) -> bool:
    """Whether the run's threads waited for a CPU more than 10% of the time (other work
    on the machine took it). Low CPU use alone can be the program's own serial parts."""
    return r["run_queue_wait_s"] > 0.10 * r["threads"] * r["process_wall_s"]


def best_of(run) -> dict:
    """`run(try)`; run again (up to RETRIES times) while the run got less than 85% of
    its CPUs, and keep the fastest try."""
    best = run(1)
    tries = 1
    while disturbed(best) and tries <= RETRIES:
        tries += 1
        wait = 100 * best["run_queue_wait_s"] / (best["threads"] * best["process_wall_s"])
        log(f"  (waited for a CPU {wait:.0f}% of the time: disturbed by other work; try {tries})")
        r = run(tries)
        if r["particle_steps_per_s"] > best["particle_steps_per_s"]:
            best = r
    best["tries"] = tries
    return best


def interleaved(runs: list) -> list[dict]:
    """`best_of` each of `runs`, REPEAT times (``--repeat``), in rounds: round k makes
    one try of every run in turn, so that every run's tries spread over the same
    stretch of time and a slow spell of the machine falls on all of them alike, not
    on the runs that happen to come then. For each run, the try with the median rate
    (of an even number, the slower of the middle two), every try's rate in its
    "repeats". The median, not the fastest: fpmd's runs are shorter than LAMMPS' and
    vary more, so the fastest of several would favour them."""
    got: list[list[dict]] = [[] for _ in runs]
    for k in range(REPEAT):
        sample_probes()
        for tries, run in zip(got, runs):
            tries.append(best_of(lambda t, k=k, run=run: run(100 * k + t)))
    if REPEAT == 1:
        return [tries[0] for tries in got]
    out = []
    for tries in got:
        rates = sorted(r["particle_steps_per_s"] for r in tries)
        middle = sorted(tries, key=lambda r: r["particle_steps_per_s"])[(REPEAT - 1) // 2]
        middle["repeats"] = rates
        out.append(middle)
    return out


# ---------------------------------------------------------------------------------------
# Tables.


def fmt_rate(x: float) -> str:
    return f"{x / 1e6:.3f} M" if x >= 1e5 else f"{x / 1e3:.1f} k"


def pm(x: float, err: float, digits: int) -> str:
    return f"{x:.{digits}f}" + ("" if err != err else f" ± {err:.{digits}f}")


def verdict(value: float, target: float, at_most: bool = False) -> str:
    if value != value:
        return "–"
    ok = value <= target if at_most else value >= target
    return "meets" if ok else "misses"


def tables(runs: list[dict], meta: dict, notes: list[str]) -> str:
    out = []
    out.append(
        f"Measured {meta['date']} on {meta['machine']}; fpmd {meta['fpmd']}; LAMMPS {meta['lammps']}; "
        f"fpmd's MPI runs: {meta['mpi']}."
    )
    out.append(
        f"Timed steps: {meta['steps']} after {meta['warmup']} warm-up steps (N = {meta['n_small']}), "
        f"{meta['big_steps']} after {meta['big_warmup']} (N = {meta['n_big']}); dt = {DT}, thermo every "
        f"{THERMO_EVERY}. Load average before/after: {meta['load_start']:.2f}/{meta['load_end']:.2f}; "
        f"whole benchmark {meta['total_s'] / 60:.1f} min."
    )
    ns = meta.get("cache_ns") or []
    if ns:
        out.append(
            f"The last-level cache this guest got, before each round: a pointer chase through {CACHE_MB} MB "
            f"(`cache_probe`) took {probe_range(ns, 0, 'ns per load')} (about 15 ns where {CACHE_MB} MB fits in the cache this guest gets, about 130 where "
            "the other guests leave it less and the chase goes to memory; fpmd's N = 24 000 DPD step works "
            "through about 2.1 MB, FPM's about 3.3: bench/README.md, changes 55 and 56)."
        )
    tn = meta.get("transfer_ns") or []
    if tn:
        out.append(
            f"Moving data between this guest's two CPUs, before each round: a thread reading 96 kB that the "
            f"other had just written (`transfer_probe`) took {probe_range(tn, 1, 'ns per cache line')} "
            "(about 1.0 out of the machine's slow spells, "
            "2.7–3.0 in them, when fpmd's 2-thread runs lose 5–10 %: bench/README.md, change 59)."
        )
    out.append("")
    out.append(
        "| system | N | code | run on | particle-steps/s | µs/step | CPU use | waited | neigh builds/step "
        "| ⟨T⟩ | ⟨P⟩ | peak RSS (MB) | bytes/particle |"
    )
    out.append("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    names = {"dpd": "DPD", "ext": "transverse DPD", "fpm": "FPM with spin"}
    for r in runs:
        system = names[r["model"]] + ("" if r.get("dt", DT) == DT else f" (dt {r['dt']})")
        builds = r.get("neighbor_builds")
        if builds is not None and r["code"] == "fpmd":
            # The build at start-up from the checkpoint (under MPI, as many as a resume
            # for no steps makes).
            builds = builds - r.get("neighbor_builds_startup", 1)
        bps = f"{builds / r['steps']:.2f}" if builds is not None else "–"
        temp = pm(r["temperature"], r["temperature_err"], 4)
        if r["model"] == "fpm":
            temp += f" (spin {r['spin_temperature']:.4f})"
        out.append(
            f"| {system} | {r['n']} | {r['code']} | {r['variant']} | {fmt_rate(r['particle_steps_per_s'])} "
            f"| {1e6 * r['loop_time_s'] / r['steps']:.0f} | {100 * r['cpu_use']:.0f}% "
            f"| {100 * r['run_queue_wait_s'] / (r['threads'] * r['process_wall_s']):.0f}% | {bps} "
            f"| {temp} | {pm(r['pressure'], r['pressure_err'], 3)} | {r['peak_rss_bytes'] / 2**20:.1f} "
            f"| {r['peak_rss_bytes'] / r['n']:.0f} |"
        )
    out.append("")

    def find(code, model, n, threads=None, variant=None, dt=DT):
        # `threads`: those of one process (not the MPI runs).
        for r in runs:
            if (
                r["code"] == code
                and r["model"] == model
                and r["n"] == n
                and (threads is None or (r["threads"] == threads and r.get("ranks", 1) == 1))
                and (variant is None or r["variant"] == variant)
                and r.get("dt", DT) == dt
            ):
                return r
        return None

    def rate(r):
        return r["particle_steps_per_s"] if r else float("nan")

    def best2(model, n):
        cands = [find("LAMMPS", model, n, variant=v) for v in ("OpenMP ×2", "MPI ×2")]
        cands = [c for c in cands if c]
        return max(cands, key=rate) if cands else None

    out.append("| comparison | N | ratio | target | |")
    out.append("|---|---|---:|---:|---|")
    ns = [meta["n_small"], meta["n_big"]]
    for n in ns:
        x = rate(find("fpmd", "dpd", n, 1)) / rate(find("LAMMPS", "dpd", n, variant="1 process"))
        out.append(
            f"| DPD, 1 thread: fpmd / LAMMPS `dpd` | {n} | {x:.2f} | ≥ {TARGETS['dpd1']} | {verdict(x, TARGETS['dpd1'])} |"
        )
    for n in ns:
        b = best2("dpd", n)
        x = rate(find("fpmd", "dpd", n, 2)) / rate(b)
        which = f" ({b['variant']})" if b else ""
        out.append(
            f"| DPD, 2 threads: fpmd / LAMMPS' better 2-way{which} | {n} | {x:.2f} | ≥ {TARGETS['dpd2_lammps']} "
            f"| {verdict(x, TARGETS['dpd2_lammps'])} |"
        )
    for n in ns:
        x = rate(find("fpmd", "dpd", n, 2)) / rate(find("fpmd", "dpd", n, 1))
        out.append(
            f"| DPD: fpmd 2 threads / fpmd 1 thread | {n} | {x:.2f} | ≥ {TARGETS['dpd2_scaling']} "
            f"| {verdict(x, TARGETS['dpd2_scaling'])} |"
        )
    for n in ns:
        m = find("fpmd", "dpd", n, variant="MPI ×2")
        if not m:
            continue
        x = rate(m) / rate(find("fpmd", "dpd", n, 1))
        out.append(
            f"| DPD: fpmd 2 MPI ranks / fpmd 1 thread | {n} | {x:.2f} | ≥ {TARGETS['mpi2_scaling']} "
            f"| {verdict(x, TARGETS['mpi2_scaling'])} |"
        )
    for n in ns:
        m = find("fpmd", "dpd", n, variant="MPI ×2")
        if not m:
            continue
        x = rate(m) / rate(find("LAMMPS", "dpd", n, variant="MPI ×2"))
        out.append(
            f"| DPD, 2 MPI ranks: fpmd / LAMMPS `mpirun -np 2` | {n} | {x:.2f} | ≥ {TARGETS['mpi2_lammps']} "
            f"| {verdict(x, TARGETS['mpi2_lammps'])} |"
        )
    n = meta["n_small"]
    x = rate(find("fpmd", "ext", n, 1)) / rate(find("LAMMPS", "ext", n, variant="1 process"))
    out.append(
        f"| transverse DPD, 1 thread: fpmd / LAMMPS `dpd/ext` | {n} | {x:.2f} | ≥ {TARGETS['ext1']} | {verdict(x, TARGETS['ext1'])} |"
    )
    b = best2("ext", n)
    x = rate(find("fpmd", "ext", n, 2)) / rate(b)
    which = f" ({b['variant']})" if b else ""
    out.append(f"| transverse DPD, 2 threads: fpmd / LAMMPS' better 2-way{which} | {n} | {x:.2f} | – | |")
    fpm_dt = meta["fpm_dt"]
    for k in (1, 2):
        f = find("fpmd", "fpm", n, k, dt=fpm_dt)
        d = find("fpmd", "dpd", n, k, dt=fpm_dt)
        x = rate(d) / rate(f)
        out.append(
            f"| FPM with spin / DPD, cost per step, fpmd {k} thread{'s' if k > 1 else ''} (dt {fpm_dt}) | {n} | {x:.2f} "
            f"| ≤ {TARGETS['fpm_cost']} | {verdict(x, TARGETS['fpm_cost'], at_most=True)} |"
        )
    out.append("")

    out.append(
        f"Memory: peak resident set per particle, and the marginal cost per particle between "
        f"N = {meta['n_small']} and N = {meta['n_big']} (DPD), which leaves out the code and libraries; "
        f"target ≤ {TARGETS['bytes_per_particle']:.0f} bytes/particle."
    )
    out.append("")
    out.append(f"| code | run on | bytes/particle at N = {meta['n_small']} | at N = {meta['n_big']} | marginal | |")
    out.append("|---|---|---:|---:|---:|---|")
    fresh = {w["n"]: w for w in WARMUPS if w["model"] == "dpd" and w["dt"] == DT}
    if meta["n_small"] in fresh and meta["n_big"] in fresh:
        s, b = fresh[meta["n_small"]], fresh[meta["n_big"]]
        marg = (b["peak_rss_bytes"] - s["peak_rss_bytes"]) / (meta["n_big"] - meta["n_small"])
        out.append(
            f"| fpmd | {s['threads']} threads, fresh start (the warm-up run) | {s['peak_rss_bytes'] / meta['n_small']:.0f} "
            f"| {b['peak_rss_bytes'] / meta['n_big']:.0f} | {marg:.0f} "
            f"| {verdict(marg, TARGETS['bytes_per_particle'], at_most=True)} |"
        )
    for code, variants in (
        ("fpmd", ("1 thread", "2 threads", "MPI ×2")),
        ("LAMMPS", ("1 process", "OpenMP ×2", "MPI ×2")),
    ):
        for v in variants:
            s = find(code, "dpd", meta["n_small"], variant=v)
            b = find(code, "dpd", meta["n_big"], variant=v)
            if not (s and b):
                continue
            marg = (b["peak_rss_bytes"] - s["peak_rss_bytes"]) / (b["n"] - s["n"])
            v_ = verdict(marg, TARGETS["bytes_per_particle"], at_most=True) if code == "fpmd" else ""
            v = v + (", resumed (the timed run)" if code == "fpmd" else "")
            out.append(
                f"| {code} | {v} | {s['peak_rss_bytes'] / s['n']:.0f} | {b['peak_rss_bytes'] / b['n']:.0f} "
                f"| {marg:.0f} | {v_} |"
            )
    out.append("")

    split = [r for r in runs if r.get("communication_steps")]
    if split:
        out.append(
            "Communication of fpmd's MPI runs, rank 0's `performance.communication` in summary.json, over the "
            "step loop. Seconds: rank 0's time in the exchanges, waiting for the other rank included (so the "
            "share is an upper bound of the transfer time). The last column but one is what the same checkpoint "
            "resumed for no steps reports (zero: the start-up is not counted)."
        )
        out.append("")
        out.append(
            "| system | N | run on | exchanges/step | messages/step | kB sent/step | communication s | share "
            "| start-up: MB sent, s | thermo = 1 thread's |"
        )
        out.append("|---|---|---|---:|---:|---:|---:|---:|---:|---|")
        for r in split:
            c, c0, k = r["communication_steps"], r["communication_startup"], r["steps"]
            secs = r["communication"]["seconds"]
            same = {True: "yes", False: "**no**", None: "–"}[r.get("thermo_as_1_thread")]
            out.append(
                f"| {names[r['model']]} | {r['n']} | {r['variant']} | {c['exchanges'] / k:.1f} "
                f"| {c['messages'] / k:.1f} | {c['bytes_sent'] / k / 1e3:.1f} | {secs:.3f} "
                f"| {100 * secs / r['loop_time_s']:.1f}% | {c0['bytes_sent'] / 1e6:.2f}, {c0['seconds']:.3f} "
                f"| {same} |"
            )
        out.append("")

    out.append(
        "Where the time of the timed steps goes (seconds; LAMMPS from its timing breakdown, fpmd from summary.json; "
        "for fpmd's MPI runs rank 0's, whose neighbour figure includes the start-up's first sort and exchanges):"
    )
    out.append("")
    out.append("| system | N | code | run on | loop s | neighbour | pair forces | integration / other |")
    out.append("|---|---|---|---|---:|---:|---:|---:|")
    for r in runs:
        s = r["sections_s"]
        t = r["loop_time_s"]

        def pct(x):
            return f"{x:.2f} ({100 * x / t:.0f}%)"

        if r["code"] == "LAMMPS":
            other = t - s.get("Neigh", 0) - s.get("Pair", 0)
            cells = (pct(s.get("Neigh", 0)), pct(s.get("Pair", 0)), pct(other))
        else:
            cells = (pct(s["Neigh"]), pct(s["Forces"]), pct(t - s["Neigh"] - s["Forces"]))
        system = names[r["model"]] + ("" if r.get("dt", DT) == DT else f" (dt {r['dt']})")
        out.append(f"| {system} | {r['n']} | {r['code']} | {r['variant']} | {t:.2f} | " + " | ".join(cells) + " |")
    if notes:
        out.append("")
        out.extend(f"Note: {x}" for x in notes)
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=200, help="timed steps at the smaller N (default 200)")
    ap.add_argument("--warmup", type=int, default=200, help="untimed warm-up steps at the smaller N (default 200)")
    ap.add_argument("--big-steps", type=int, default=50, help="timed steps at the larger N (default 50)")
    ap.add_argument("--big-warmup", type=int, default=50, help="warm-up steps at the larger N (default 50)")
    ap.add_argument("--quick", action="store_true", help="N = 3000 and 24000, few steps: tests the script only")
    ap.add_argument("--skip-lammps", action="store_true", help="run fpmd only")
    ap.add_argument(
        "--retries",
        type=int,
        default=1,
        help="run again a run whose threads waited for a CPU > 10%% of the time, keep the faster (default 1)",
    )
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="make each timed run this many times, in rounds over a system's runs, and keep the median (default 1)",
    )
    ap.add_argument("--fpmd", type=Path, help="benchmark this fpmd binary (default: build and copy to bench/.bin)")
    ap.add_argument(
        "--fpmd-mpi",
        type=Path,
        help="run the MPI rows with this fpmd binary, built with the mpi feature against Debian's MPICH "
        "(default: build it and copy it to bench/.bin/fpmd-mpi)",
    )
    ap.add_argument("--skip-mpi", action="store_true", help="leave out fpmd's MPI runs")
    default_nice = -20 if hasattr(os, "geteuid") and os.geteuid() == 0 else 0
    ap.add_argument("--nice", type=int, default=default_nice, help="niceness of the runs (default -20 as root, else 0)")
    args = ap.parse_args()

    global RETRIES, REPEAT, CACHE_PROBE, TRANSFER_PROBE
    RETRIES = args.retries
    if args.repeat < 1:
        sys.exit(f"error: --repeat {args.repeat}: must be at least 1")
    REPEAT = args.repeat
    n_small, n_big = (3000, 24000) if args.quick else (24000, 192000)
    if args.quick:
        args.steps, args.warmup, args.big_steps, args.big_warmup = 100, 50, 50, 50
    for name in ("steps", "big_steps"):
        if getattr(args, name) < THERMO_EVERY:
            sys.exit(f"error: --{name.replace('_', '-')} must be at least {THERMO_EVERY} (one thermo row)")
    for name in ("warmup", "big_warmup"):
        if getattr(args, name) < 1:
            sys.exit(f"error: --{name.replace('_', '-')} must be at least 1")

    t_start = time.perf_counter()
    load_start = loadavg()
    if load_start > 1.5:
        log(f"warning: load average {load_start:.1f} on {os.cpu_count()} cores; timings will be disturbed")
    lmp = None if args.skip_lammps else ensure_lammps()
    notes: list[str] = []
    fpmd = args.fpmd.resolve() if args.fpmd else build_fpmd()
    CACHE_PROBE = build_probe("cache_probe")
    TRANSFER_PROBE = build_probe("transfer_probe")
    mpi = None
    if not args.skip_mpi:
        mpich, missing = find_mpich(build=args.fpmd_mpi is None)
        if mpich is None:
            notes.append(f"fpmd's MPI rows are left out: {missing}.")
            log(f"note: {notes[-1]}")
        else:
            binary = (
                args.fpmd_mpi.resolve()
                if args.fpmd_mpi
                else build_fpmd(
                    ["mpi"],
                    "fpmd-mpi",
                    # A target directory of its own, so that target/release/fpmd stays
                    # the default build (bench/scaling.py and the README use it).
                    {"MPICC": os.environ.get("MPICC", "mpicc.mpich"), "CARGO_TARGET_DIR": str(cargo_target_dir() / "mpi")},
                )
            )
            # A binary without the mpi feature would run as two whole runs in one folder.
            if b"MPI_Init" not in binary.read_bytes():
                sys.exit(f"error: {binary} does not call MPI: not built with the mpi feature (--features mpi)")
            mpi = dict(mpich, fpmd=binary, ranks=2)
    WORK.mkdir(parents=True, exist_ok=True)

    runs: list[dict] = []
    plan = [("dpd", n_small, args.warmup, args.steps), ("dpd", n_big, args.big_warmup, args.big_steps)]
    plan.append(("ext", n_small, args.warmup, args.steps))
    fpm: list[dict] = []
    fpm_dt = DT
    for model, n, w, s in plan:
        # Every timed run of this system, LAMMPS' and fpmd's, in the rounds of `interleaved`.
        labelled = []
        if lmp:
            for variant in ("serial", "omp2", "mpi2"):
                run = lambda t, variant=variant: run_lammps(lmp, model, n, w, s, variant, args.nice, t)  # noqa: E731
                labelled.append((f"LAMMPS {model} N={n} {variant}", run))
        split = mpi if model == "dpd" else None
        log(f"fpmd {model} N={n}: {w} warm-up steps")
        fpmd_runs, finish = fpmd_runners(fpmd, model, n, w, s, [1, 2], args.nice, mpi=split)
        labelled += fpmd_runs
        # FPM with spin in the same rounds as the DPD runs it is compared with, so that
        # its cost per step against theirs is measured over the same stretch of time.
        fpm_runs: list = []
        if model == "dpd" and n == n_small:
            log(f"fpmd FPM with spin N={n}: {w} warm-up steps, dt {DT}")
            try:
                fpm_runs, fpm_finish = fpmd_runners(fpmd, "fpm", n, w, s, [1, 2], args.nice)
            except FpmdFailed as e:
                fpm_dt = DT / 2
                notes.append(
                    f"FPM with spin failed at dt = {DT} ({str(e).splitlines()[0]}); the FPM/DPD row uses "
                    f"dt = {fpm_dt}."
                )
                log(f"  failed at dt {DT}; FPM and DPD at dt {fpm_dt} come after the other systems")
        log(
            f"{model} N={n}: {s} timed steps (LAMMPS: {w} + {s}), {len(labelled) + len(fpm_runs)} runs"
            + (f", in {REPEAT} rounds" if REPEAT > 1 else "")
        )
        got = interleaved([run for _, run in labelled + fpm_runs])
        if fpm_runs:
            fpm = fpm_finish(got[len(labelled) :])
            got = got[: len(labelled)]
        finish(got[len(labelled) - len(fpmd_runs) :])
        for (label, _), r in zip(labelled, got):
            comm = r.get("communication")
            log(
                f"  {label}: {fmt_rate(r['particle_steps_per_s'])} particle-steps/s, "
                f"T={r['temperature']:.4f} P={r['pressure']:.3f}"
                + (f", communication {100 * comm['seconds'] / r['loop_time_s']:.0f}% of the loop" if comm else "")
                + (f" (tries: {', '.join(fmt_rate(x) for x in r['repeats'])})" if "repeats" in r else "")
            )
            runs.append(r)

    if fpm_dt != DT:
        # FPM and the DPD it is compared with at the smaller step, in rounds of their own.
        log(f"fpmd FPM with spin and DPD N={n_small}: {args.warmup} + {args.steps} steps, dt {fpm_dt}")
        fpm_runs, fpm_finish = fpmd_runners(fpmd, "fpm", n_small, args.warmup, args.steps, [1, 2], args.nice, dt=fpm_dt)
        dpd_runs, dpd_finish = fpmd_runners(fpmd, "dpd", n_small, args.warmup, args.steps, [1, 2], args.nice, dt=fpm_dt)
        got = interleaved([run for _, run in fpm_runs + dpd_runs])
        fpm = fpm_finish(got[: len(fpm_runs)])
        runs.extend(dpd_finish(got[len(fpm_runs) :]))
    for r in fpm:
        log(
            f"  FPM with spin {r['variant']}: {fmt_rate(r['particle_steps_per_s'])} particle-steps/s, "
            f"T={r['temperature']:.4f} T_spin={r['spin_temperature']:.4f} P={r['pressure']:.3f}"
            + (f" (tries: {', '.join(fmt_rate(x) for x in r['repeats'])})" if "repeats" in r else "")
        )
        runs.append(r)

    meta = {
        "date": _dt.datetime.now().strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()} {cpu_model()}, {os.cpu_count()} cores, "
        f"{os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30:.0f} GiB",
        "fpmd": git_describe(),
        "lammps": lmp["version"] if lmp else "not run",
        "mpi": (
            f"{mpi['version']} (`{mpi['mpirun']} -np {mpi['ranks']}`, 1 thread per rank), {mpi['fpmd']}"
            if mpi
            else "not run"
        ),
        "steps": args.steps,
        "warmup": args.warmup,
        "big_steps": args.big_steps,
        "big_warmup": args.big_warmup,
        "n_small": n_small,
        "n_big": n_big,
        "fpm_dt": fpm_dt,
        "nice": args.nice,
        "load_start": load_start,
        "load_end": loadavg(),
        "total_s": time.perf_counter() - t_start,
        "cache_ns": CACHE_NS,
        "transfer_ns": TRANSFER_NS,
    }
    again = [r for r in runs if r.get("tries", 1) > 1]
    if again:
        notes.append(
            "run again because other work took CPU time (the faster try counts): "
            + ", ".join(f"{r['code']} {r['model']} N={r['n']} {r['variant']}" for r in again)
            + "."
        )
    differ = [r for r in runs if r.get("thermo_as_1_thread") is False]
    if differ:
        notes.append(
            "the thermo rows of "
            + ", ".join(f"fpmd {r['model']} N={r['n']} {r['variant']}" for r in differ)
            + " differ from those of the 1-thread run: a split run should be bitwise one process's."
        )
    saved = [r["checkpoint_s"] for r in runs if r["code"] == "fpmd" and "checkpoint_s" in r]
    if saved:
        notes.append(
            "fpmd's loop times and particle-steps/s leave out the checkpoint each fpmd run writes at its end "
            f"(encoded, synced and renamed; `checkpoint_s` in summary.json): {1e3 * min(saved):.0f}–"
            f"{1e3 * max(saved):.0f} ms per run here. LAMMPS' loop time has no restart file in it (the input "
            "writes none). `performance.particle_steps_per_second` in fpmd's summary.json counts it."
        )
    if REPEAT > 1:
        notes.append(
            f"each timed run was made {REPEAT} times, in {REPEAT} rounds over the runs of its system (each round one try "
            "of each, in turn), and the try with the median rate counts; "
            "every try's rate (M particle-steps/s, slowest first): "
            + "; ".join(
                f"{r['code']} {r['model']} N={r['n']} {r['variant']} "
                + ", ".join(f"{x / 1e6:.3f}" for x in r["repeats"])
                for r in runs
                if "repeats" in r
            )
            + "."
        )
    busy = [r for r in runs if disturbed(r)]
    if busy:
        notes.append(
            "threads waited for a CPU more than 10% of the time in "
            + ", ".join(f"{r['code']} {r['model']} N={r['n']} {r['variant']}" for r in busy)
            + ": other work on the machine took CPU time, those figures are low."
        )
    text = tables(runs, meta, notes)
    print()
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    # A --quick run (a test of the script) does not replace the benchmark's results.
    stem = "latest-quick" if args.quick else "latest"
    (RESULTS / f"{stem}.md").write_text(text)
    (RESULTS / f"{stem}.json").write_text(
        json.dumps({"meta": meta, "runs": runs, "fpmd_warmups": WARMUPS, "notes": notes}, indent=1)
    )
    log(f"wrote {RESULTS / stem}.md and {stem}.json ({meta['total_s'] / 60:.1f} min)")


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    main()
