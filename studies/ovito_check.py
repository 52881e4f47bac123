#!/usr/bin/env python3
"""Open fpmd's trajectories in OVITO and check that it sees every property.

OVITO's Python module (``pip install ovito``, several hundred MB with its Qt libraries)
is too heavy for CI, so this check is a study, run by hand:

    python3 -m venv /tmp/ovenv && /tmp/ovenv/bin/pip install ovito numpy
    cargo build --release -p fpmd
    /tmp/ovenv/bin/python studies/ovito_check.py        # about 10 s

It runs a two-type fluid with spin for 40 steps writing frames every 20 steps, once as
extended XYZ and once as GSD (``FPMD=path`` picks the binary), opens both with
``ovito.io.import_file``, and compares every frame OVITO reads with the numbers in the
XYZ file: positions and velocities (to 1e-14 from XYZ, to float32 from GSD), the type of
each particle by name, the spin, and the image counters. It prints what it compared and
exits non-zero at the first difference.
"""

import os
import subprocess
import sys
import tempfile

import numpy as np
from ovito.io import import_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))

CONFIG = """version = 1
[system]
dimension = 3
box = [5.0, 6.0, 7.0]
number_density = 3.0
kT = 1.0
seed = 3

[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
fraction = 0.7

[[types]]
name = "colloid"
mass = 2.0
inertia = 0.2
fraction = 0.3

[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}

[[pairs]]
types = ["fluid", "colloid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}

[[pairs]]
types = ["colloid", "colloid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}


[integrator]
kind = "dpd-vv"
timestep = 0.02

[run]
steps = 40
equilibration = 0
thermo_every = 10
trajectory_every = 20
trajectory_format = "{fmt}"
"""


def xyz_frames(path):
    """(type names, numbers) of each frame of fpmd's extended XYZ, in tag order."""
    lines = open(path).read().splitlines()
    frames, k = [], 0
    while k < len(lines):
        n = int(lines[k])
        rows = [line.split() for line in lines[k + 2 : k + 2 + n]]
        frames.append((np.array([r[-1] for r in rows]), np.array([[float(x) for x in r[1:-1]] for r in rows])))
        k += n + 2
    return frames


def names_of(data):
    types = data.particles.particle_types
    by_id = {t.id: t.name for t in types.types}
    return np.array([by_id[t] for t in types[...]])


def check(what, ok):
    print(f"  {'ok  ' if ok else 'FAIL'} {what}")
    if not ok:
        sys.exit(1)


def main():
    work = tempfile.mkdtemp(prefix="fpmd-ovito-")
    outs = {}
    for fmt in ("xyz", "gsd"):
        cfg = os.path.join(work, f"{fmt}.toml")
        with open(cfg, "w") as f:
            f.write(CONFIG.format(fmt=fmt))
        outs[fmt] = os.path.join(work, fmt)
        subprocess.run([FPMD, "run", cfg, "--output", outs[fmt], "--threads", "1"], check=True, stdout=subprocess.DEVNULL)
    want = xyz_frames(os.path.join(outs["xyz"], "trajectory.xyz"))
    half = np.array([2.5, 3.0, 3.5])
    for fmt, name in (("xyz", "trajectory.xyz"), ("gsd", "trajectory.gsd")):
        pipeline = import_file(os.path.join(outs[fmt], name))
        print(f"{name}: {pipeline.source.num_frames} frames")
        check("3 frames", pipeline.source.num_frames == len(want) == 3)
        for k in range(pipeline.source.num_frames):
            data = pipeline.compute(k)
            names, a = want[k]
            p = data.particles
            check(f"frame {k}: {p.count} particles", p.count == len(names))
            order = np.argsort(np.asarray(p.identifiers)) if p.identifiers is not None else np.arange(p.count)
            props = sorted(p.keys())
            print(f"    properties: {', '.join(props)}")
            pos = np.asarray(p.positions)[order]
            vel = np.asarray(p["Velocity"])[order]
            if fmt == "xyz":
                # OVITO's number parser is not round-trip exact: to a few units in the last place.
                same = lambda x, y: np.allclose(x, y, rtol=1e-14, atol=1e-14)  # noqa: E731
                check("positions equal (to 1e-14)", same(pos, a[:, 1:4]))
                check("velocities equal (to 1e-14)", same(vel, a[:, 4:7]))
                # Particle Type holds the species (chemical symbols, for ASE); the names
                # are the string property type_name.
                symbols = np.where(names == "fluid", "H", "He")
                check("Particle Type: H, He by type", (names_of(data)[order] == symbols).all())
                tn = p["type_name"]
                check("type_name: the names", (np.array([tn[i] for i in range(p.count)])[order] == names).all())
                check("spins as Angular Velocity (to 1e-14)", same(np.asarray(p["Angular Velocity"])[order], a[:, 7:10]))
                check("image counters", np.array_equal(np.asarray(p["image"])[order], a[:, 10:13]))
            else:
                tol = 8 * 2.0**-24 * 7
                check("positions to float32", np.allclose(pos + half, a[:, 1:4], rtol=0, atol=tol))
                check("velocities to float32", np.allclose(vel, a[:, 4:7], rtol=1e-6, atol=1e-6))
                check("types by name", (names_of(data)[order] == names).all())
                spin = [k for k in props if "spin" in k.lower()]
                check(f"a spin property ({', '.join(spin)})", len(spin) == 1)
                check("spins to float32", np.allclose(np.asarray(p[spin[0]])[order], a[:, 7:10], rtol=1e-6, atol=1e-6))
    print("OVITO sees every property of both files.")


if __name__ == "__main__":
    main()
