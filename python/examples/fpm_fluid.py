"""An FPM fluid from Python: set it up, run it, measure g(r) and the temperatures.

The fluid particle model of Español (Phys. Rev. E 57, 2930 (1998)) in 3D: particles of
mass m = 1 and moment of inertia I = 0.1 with a soft DPD repulsion (a = 25, r_c = 1)
and both a central friction (gamma_par) and a transverse one (gamma_perp), which
couples the particles' spins to their relative motion. Thermal noise keeps it at
kT = 1 (fluctuation-dissipation); translational and rotational temperatures should
both come out near 1.

    python examples/fpm_fluid.py                 # about 13 s of CPU time (2500 steps)
    python examples/fpm_fluid.py --steps 200 --no-plot

It writes the radial distribution function g(r) and the temperature history as
fpm_fluid.png (with matplotlib installed) and fpm_fluid_gr.csv in --out.
"""

import argparse
import math
import time
from pathlib import Path

import numpy as np

import fpmd

CONFIG = {
    "version": 1,
    "system": {"dimension": 3, "box": [8.0, 8.0, 8.0], "number_density": 3.0, "kT": 1.0, "seed": 42},
    "types": [{"name": "fluid", "mass": 1.0, "inertia": 0.1}],
    "pairs": [
        {
            "types": ["fluid", "fluid"],
            "cutoff": 1.0,
            "conservative": {"kind": "dpd", "a": 25.0},
            "dissipation": {"kind": "friction", "gamma_par": 4.5, "gamma_perp": 4.5, "s_par": 2.0, "s_perp": 2.0},
        }
    ],
    "integrator": {"kind": "dpd-vv", "timestep": 0.02},
    "run": {"steps": 2000, "thermo_every": 10},
}


def radial_distribution(positions, box, r_max, bins=100):
    """g(r) of one configuration in a periodic box (minimum image), r < r_max <= L/2.

    g(r) = <number of particles in the shell [r, r + dr] around a particle> /
    (density x shell volume): 1 for an ideal gas, the structure of the fluid around it.
    """
    n, d = positions.shape
    edges = np.linspace(0.0, r_max, bins + 1)
    counts = np.zeros(bins)
    for i in range(n - 1):  # each pair once, one row at a time: O(N) memory
        dx = positions[i + 1 :] - positions[i]
        dx -= box * np.round(dx / box)
        r = np.sqrt((dx * dx).sum(axis=1))
        counts += np.histogram(r[r < r_max], bins=edges)[0]
    density = n / np.prod(box)
    ball = math.pi ** (d / 2) / math.gamma(d / 2 + 1)  # the volume of the unit ball in D dimensions
    shells = ball * (edges[1:] ** d - edges[:-1] ** d)
    g = 2.0 * counts / (n * density * shells)
    return 0.5 * (edges[1:] + edges[:-1]), g


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--equilibration", type=int, default=500, help="steps before any measurement")
    ap.add_argument("--steps", type=int, default=2000, help="production steps after the equilibration")
    ap.add_argument("--samples", type=int, default=10, help="configurations averaged into g(r)")
    ap.add_argument("--out", type=Path, default=Path("runs/fpm_fluid"), help="output folder")
    ap.add_argument("--no-plot", action="store_true", help="do not plot even if matplotlib is installed")
    args = ap.parse_args()

    sim = fpmd.Simulation.from_dict(CONFIG)
    print(sim)
    lim = sim.timestep_limits()
    print(f"dt = {sim.timestep}; estimated stability limit {lim['limit']:.3f}")
    model = sim.resolved_model(samples=5)["fluid", "fluid"]
    print("r       V(r)     gamma T_par(r)  gamma T_perp(r)")
    for r, v, tp, tq in zip(model["r"], model["potential"], model["t_par"], model["t_perp"]):
        print(f"{r:.2f}  {v:8.4f}  {tp:12.5f}  {tq:12.5f}")

    t0 = time.perf_counter()
    sim.run(args.equilibration)
    sim.clear_thermo()
    box = sim.box
    r_max = 0.5 * box.min()
    frames = []
    every = max(1, args.steps // max(1, args.samples))
    for s in sim.iterate(args.steps, every=every):  # advance `every` steps, then sample
        r, g = radial_distribution(s.positions, box, r_max, bins=80)
        frames.append(g)
    g = np.mean(frames, axis=0)
    wall = time.perf_counter() - t0

    th = sim.thermo()
    print(
        f"{sim.step_count} steps of {len(sim)} particles in {wall:.1f} s; "
        f"<T> = {th['temperature'].mean():.3f}, <T_spin> = {th['spin_temperature'].mean():.3f}, "
        f"<p> = {th['pressure'].mean():.3f}; g(r) peaks at r = {r[np.argmax(g)]:.2f} ({g.max():.2f})"
    )

    args.out.mkdir(parents=True, exist_ok=True)
    np.savetxt(args.out / "fpm_fluid_gr.csv", np.column_stack([r, g]), delimiter=",", header="r,g", comments="")
    if args.no_plot:
        return
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(r, g)
    a.axhline(1.0, color="gray", lw=0.5)
    a.set_xlabel("r / r_c")
    a.set_ylabel("g(r)")
    a.set_title("radial distribution function")
    b.plot(th["time"], th["temperature"], label="translational T")
    b.plot(th["time"], th["spin_temperature"], label="rotational T (spins)", alpha=0.8)
    b.axhline(sim.kT, color="gray", lw=0.5)
    b.set_xlabel("time")
    b.set_ylabel("k_B T")
    b.set_title("temperature")
    b.legend()
    fig.tight_layout()
    fig.savefig(args.out / "fpm_fluid.png", dpi=120)
    print(f"wrote {args.out / 'fpm_fluid.png'} and {args.out / 'fpm_fluid_gr.csv'}")


if __name__ == "__main__":
    main()
