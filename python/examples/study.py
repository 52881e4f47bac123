# %% [markdown]
# # A small study from Python: g(r) and the viscosity of a DPD fluid
#
# A Groot–Warren DPD fluid (a = 25, γ = 4.5, kT = 1, density 3) built from numpy
# arrays, equilibrated, then measured by fpmd's own accumulators: the radial
# distribution function g(r) and the Green–Kubo shear viscosity, each with its
# block-averaged standard error. The cells (`# %%`) run one by one in Jupyter or VS
# Code, or all at once as a script:
#
#     python python/examples/study.py --out runs/study          # about 40 s on 2 cores
#     python python/examples/study.py --quick --out runs/quick  # a few seconds (CI)
#
# It writes study.png (g(r) and the running viscosity η(t), with matplotlib) and the
# run's folder (thermo.csv, rdf.csv, green_kubo.csv, summary.json, ...) in --out.

# %%
import argparse
import sys
from pathlib import Path

import numpy as np

import fpmd

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--out", type=Path, default=Path("runs/study"))
parser.add_argument("--quick", action="store_true", help="a short run, for a test")
args = parser.parse_args(sys.argv[1:] if __name__ == "__main__" else [])
steps, edge = (600, 5.0) if args.quick else (6000, 6.0)

# %% [markdown]
# ## The particles, from arrays
# A simple cubic lattice of 3 particles per unit volume, each site shifted at random:
# positions are all fpmd needs; velocities are drawn at kT.

# %%
rng = np.random.default_rng(1)
per_edge = int(round((3.0 * edge**3) ** (1 / 3)))
grid = (np.arange(per_edge) + 0.5) * edge / per_edge
positions = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1).reshape(-1, 3)
positions += rng.normal(scale=0.05, size=positions.shape)
config = {
    "version": 1,
    "system": {"dimension": 3, "box": [edge] * 3, "kT": 1.0, "seed": 11},
    "types": [{"name": "fluid", "mass": 1.0, "inertia": "frozen"}],
    "pairs": [
        {
            "types": ["fluid", "fluid"],
            "cutoff": 1.0,
            "conservative": {"kind": "dpd", "a": 25.0},
            "dissipation": {"kind": "friction", "gamma_par": 4.5},
        }
    ],
    "integrator": {"kind": "dpd-vv", "timestep": 0.02},
    "run": {"steps": steps, "equilibration": steps // 6, "thermo_every": 20},
    "analysis": {
        "rdf": {"r_max": 2.0, "bins": 50, "every": 20},
        "green_kubo": {"max_lag": 100},
    },
}
sim = fpmd.Simulation.from_dict(config, state={"positions": positions}, output=args.out, force=True)
print(f"{len(sim)} particles, number density {len(sim) / edge**3:.3f}, kT {sim.observables()['temperature']:.3f}")

# %% [markdown]
# ## The run
# `run()` goes through the command's run loop: thermo rows, measurements after the
# equilibration steps, checkpoints, and at its end the files `fpmd run` writes.

# %%
sim.run()
t = sim.thermo()
late = t["step"] > config["run"]["equilibration"]
print(f"temperature {t['temperature'][late].mean():.4f}, pressure {t['pressure'][late].mean():.3f}")

# %% [markdown]
# ## The measurements
# Arrays with their errors: the tables of rdf.csv and green_kubo.csv, and the
# estimates of summary.json.

# %%
m = sim.measurements()
rdf, gk = m["rdf"], m["green_kubo"]
eta = m["summary"]["green_kubo"]["viscosity"]
peak = m["summary"]["rdf"]["first_peak"]
height, position = peak["height"], peak["position"]
print(f"g(r): first peak {height['mean']:.3f} ± {height['stderr']:.3f} at r = {position['mean']:.3f}")
print(f"Green–Kubo viscosity η = {eta['mean']:.3f} ± {eta['stderr']:.3f}")

# %%
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib is not installed: no plot (the tables are in", args.out, ")")
else:
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(rdf["r"], rdf["g"], color="C0")
    a.fill_between(rdf["r"], rdf["g"] - rdf["g_err"], rdf["g"] + rdf["g_err"], color="C0", alpha=0.3)
    a.axhline(1.0, color="grey", lw=0.5)
    a.set(xlabel="r (r_c)", ylabel="g(r)", title="Radial distribution function")
    b.plot(gk["t"], gk["eta"], color="C1")
    b.fill_between(gk["t"], gk["eta"] - gk["eta_err"], gk["eta"] + gk["eta_err"], color="C1", alpha=0.3)
    b.set(xlabel="t (τ)", ylabel="η(t) (m / (r_c τ))", title=f"Green–Kubo: η = {eta['mean']:.3f} ± {eta['stderr']:.3f}")
    fig.tight_layout()
    fig.savefig(args.out / "study.png", dpi=120)
    print("wrote", args.out / "study.png")
