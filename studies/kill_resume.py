#!/usr/bin/env python3
"""Kill a run with SIGKILL at random moments; after each kill, resume it; at the end
compare every output with an uninterrupted run, byte for byte.

    cargo build --release
    python3 studies/kill_resume.py [--kills 50] [--seed 1]

Exit status 0 when the files are identical, 1 otherwise. Each kill lands at a uniformly
random time within the run's expected duration, so kills hit every phase: stepping,
writing thermo rows and trajectory frames, writing the checkpoint, and the summary.
"""
import argparse
import filecmp
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))

CONFIG = """version = 1
[system]
dimension = 3
box = [6.0, 6.0, 6.0]
number_density = 3.0
kT = 1.0
seed = 7
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 4000
equilibration = 500
thermo_every = 10
trajectory_every = 50
checkpoint_every = 100
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kills", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    tmp = tempfile.mkdtemp(prefix="fpmd-kill-")
    cfg = os.path.join(tmp, "config.toml")
    with open(cfg, "w") as f:
        f.write(CONFIG)
    straight = os.path.join(tmp, "straight")
    t0 = time.time()
    subprocess.run([FPMD, "run", cfg, "--output", straight], check=True)
    duration = time.time() - t0
    print(f"uninterrupted run: {duration:.2f} s")
    out = os.path.join(tmp, "killed")
    ck = os.path.join(out, "checkpoint")
    kills = 0
    while kills < args.kills:
        if os.path.exists(ck):
            cmd = [FPMD, "run", "--resume", ck]
        else:
            # Killed before the first checkpoint: start again from scratch.
            cmd = [FPMD, "run", cfg, "--output", out, "--force"]
        p = subprocess.Popen(cmd, stderr=subprocess.PIPE)
        time.sleep(rng.uniform(0, duration))
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            kills += 1
        p.wait()
        if p.returncode == 0:
            # The run finished before the kill: start over to keep killing.
            shutil.rmtree(out)
    if os.path.exists(ck):
        subprocess.run([FPMD, "run", "--resume", ck], check=True)
    else:
        subprocess.run([FPMD, "run", cfg, "--output", out, "--force"], check=True)
    same = True
    for name in ["thermo.csv", "trajectory.xyz", "checkpoint"]:
        ok = filecmp.cmp(os.path.join(straight, name), os.path.join(out, name), shallow=False)
        print(f"{name}: {'identical' if ok else 'DIFFERENT'}")
        same &= ok
    print(f"{kills} kills; outputs {'identical' if same else 'differ'} (files in {tmp})")
    if same:
        shutil.rmtree(tmp)
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
