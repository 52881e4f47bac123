#!/usr/bin/env python3
"""Accuracy of the two integrators against the time step (issue: pair-split).

Runs `fpmd` for three fluids, both integrators (and both pair-split orders) and a range
of time steps, then writes docs/integrators.md (a table with standard errors) and
docs/integrators.png (temperature error against dt).

    cargo build --release
    python3 studies/integrators.py            # about 20 minutes on 2 cores

Needs matplotlib for the plot (`pip install matplotlib`); without it only the table is
written.
"""
import json
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
TIMESTEPS = [0.005, 0.01, 0.02, 0.04, 0.05, 0.06, 0.08]
EQUILIBRATION_TIME = 5.0
PRODUCTION_TIME = 40.0
CACHE = os.path.join(ROOT, "docs", "integrators.json")
FLUIDS = {
    "Groot-Warren DPD (γ = 4.5)": dict(inertia='"frozen"', gamma_par=4.5, gamma_perp=0.0),
    "FPM with spin (I = 0.1, γ = 4.5)": dict(inertia="0.1", gamma_par=4.5, gamma_perp=4.5),
    "FPM, high friction (I = 0.1, γ = 45)": dict(inertia="0.1", gamma_par=45.0, gamma_perp=45.0),
}
INTEGRATORS = {
    "dpd-vv": 'kind = "dpd-vv"\nlambda = 0.5',
    "pair-split": 'kind = "pair-split"\norder = "symmetric"',
    "pair-split (before)": 'kind = "pair-split"\norder = "before"',
    "pair-split (middle)": 'kind = "pair-split"\norder = "middle"',
    "pair-split (2 substeps)": 'kind = "pair-split"\norder = "symmetric"\nsubsteps = 2',
}
# Time steps of each variant other than dpd-vv and pair-split (all time steps).
VARIANT_TIMESTEPS = {
    "pair-split (before)": [0.02, 0.04, 0.06],
    "pair-split (middle)": [0.02, 0.04, 0.06],
    "pair-split (2 substeps)": [0.04, 0.06, 0.08],
}

CONFIG = """version = 1
[system]
dimension = 3
box = [8.0, 8.0, 8.0]
number_density = 3.0
kT = 1.0
seed = {seed}
[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = {gamma_par}, gamma_perp = {gamma_perp}, s_par = 2.0, s_perp = 2.0 }}
[integrator]
{integrator}
timestep = {dt}
[run]
steps = {steps}
equilibration = {equilibration}
thermo_every = {thermo}
checkpoint_every = {steps}
"""


def run_case(tmp, name, fluid, integrator, dt, seed):
    steps = int(round((EQUILIBRATION_TIME + PRODUCTION_TIME) / dt))
    equilibration = int(round(EQUILIBRATION_TIME / dt))
    thermo = max(1, int(round(0.05 / dt)))
    text = CONFIG.format(seed=seed, integrator=INTEGRATORS[integrator], dt=dt, steps=steps,
                         equilibration=equilibration, thermo=thermo, **fluid)
    tag = f"run{len(os.listdir(tmp))}"
    cfg = os.path.join(tmp, f"{tag}.toml")
    out = os.path.join(tmp, tag)
    with open(cfg, "w") as f:
        f.write(text)
    p = subprocess.run([FPMD, "run", cfg, "--output", out, "--force"], capture_output=True, text=True)
    if p.returncode != 0:
        return {"failed": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else "failed"}
    s = json.load(open(os.path.join(out, "summary.json")))["statistics"]
    return {k: s[k] for k in ("temperature", "spin_temperature", "pressure")}


def fmt(e, digits=4):
    if e is None or e.get("mean") is None:
        return "–"
    return f"{e['mean']:.{digits}f} ± {e['stderr']:.{digits}f}"


def main():
    if not os.path.exists(FPMD):
        sys.exit(f"build first: cargo build --release ({FPMD} is missing)")
    # Results are cached in docs/integrators.json, so an interrupted study resumes;
    # delete the file to measure everything again.
    results = {}
    if os.path.exists(CACHE):
        for key, v in json.load(open(CACHE)).items():
            name, integ, dt = key.split("|")
            results[(name, integ, float(dt))] = v
    with tempfile.TemporaryDirectory() as tmp:
        for name, fluid in FLUIDS.items():
            for integ in INTEGRATORS:
                for k, dt in enumerate(TIMESTEPS):
                    if integ in VARIANT_TIMESTEPS and dt not in VARIANT_TIMESTEPS[integ]:
                        continue
                    if (name, integ, dt) in results:
                        continue
                    r = run_case(tmp, name, fluid, integ, dt, seed=100 + k)
                    results[(name, integ, dt)] = r
                    json.dump({f"{a}|{b}|{c}": v for (a, b, c), v in results.items()}, open(CACHE, "w"), indent=1)
                    print(name, integ, dt, r.get("failed") or fmt(r["temperature"]), flush=True)
    lines = [
        "# Integrator accuracy against the time step",
        "",
        "Measured with `python3 studies/integrators.py` (after `cargo build --release`): 1536",
        "particles (8 × 8 × 8 box, ρ = 3, a = 25, kT = 1, r_c = 1, s = 2), "
        f"{EQUILIBRATION_TIME:g} time units of equilibration and {PRODUCTION_TIME:g} of production",
        "per run, thermo every 0.05 time units; means ± standard errors by block averaging.",
        "`pair-split` is the symmetric splitting (half sweep, velocity Verlet, half sweep);",
        "`pair-split (before)` does one full sweep before the Verlet step; `(middle)` one sweep",
        "at mid-step (BAOAB-like); `(2 substeps)` two Verlet steps of dt/2 for the conservative",
        "force between the half sweeps. Temperatures are",
        "measured at the end of each step. \"blew up\" means the run stopped on a numerical fault.",
        "",
    ]
    for name in FLUIDS:
        lines += [f"## {name}", "",
                  "| dt | integrator | kT (translational) | kT (rotational) | pressure |",
                  "|---|---|---|---|---|"]
        for dt in TIMESTEPS:
            for integ in INTEGRATORS:
                r = results.get((name, integ, dt))
                if r is None:
                    continue
                if "failed" in r:
                    lines.append(f"| {dt} | {integ} | blew up | | |")
                else:
                    lines.append(f"| {dt} | {integ} | {fmt(r['temperature'])} | {fmt(r['spin_temperature'])} | "
                                 f"{fmt(r['pressure'], 3)} |")
        lines.append("")
    # Where dpd-vv leaves 1 %.
    lines += ["## Where dpd-vv leaves 1 %", ""]
    for name in FLUIDS:
        bad = [dt for dt in TIMESTEPS
               if "failed" in results[(name, "dpd-vv", dt)]
               or abs(results[(name, "dpd-vv", dt)]["temperature"]["mean"] - 1) > 0.01
               or (results[(name, "dpd-vv", dt)]["spin_temperature"]["mean"] is not None
                   and abs(results[(name, "dpd-vv", dt)]["spin_temperature"]["mean"] - 1) > 0.01)]
        lines.append(f"- {name}: " + (f"first at dt = {bad[0]}" if bad else "never in this range"))
    lines.append("")
    with open(os.path.join(ROOT, "docs", "integrators.md"), "w") as f:
        f.write("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: wrote the table only")
        return
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    colours = dict(zip(INTEGRATORS, ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:red"]))
    for ax, name in zip(axes, FLUIDS):
        for integ in INTEGRATORS:
            for key, marker, ls in (("temperature", "o", "-"), ("spin_temperature", "s", "--")):
                xs, ys, es = [], [], []
                for dt in TIMESTEPS:
                    r = results.get((name, integ, dt))
                    if r is None or "failed" in r or r[key]["mean"] is None:
                        continue
                    xs.append(dt)
                    ys.append(100.0 * (r[key]["mean"] - 1.0))
                    es.append(100.0 * r[key]["stderr"])
                if xs:
                    label = f"{integ}, {'translational' if key == 'temperature' else 'rotational'}"
                    ax.errorbar(xs, ys, yerr=es, marker=marker, ls=ls, color=colours[integ],
                                mfc=colours[integ] if key == "temperature" else "white", label=label, capsize=2)
            blown = [dt for dt in TIMESTEPS if "failed" in results.get((name, integ, dt), {})]
            if blown:
                ax.plot(blown, [0.0] * len(blown), "x", color=colours[integ], ms=9, mew=2,
                        label=f"{integ}: blew up")
        ax.axhline(0.0, color="black", lw=0.6)
        for y in (-1.0, 1.0):
            ax.axhline(y, color="grey", lw=0.8, ls=":")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("time step dt")
        ax.set_ylabel("kT_measured / kT − 1  (%)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(ROOT, "docs", "integrators.png"), dpi=110)
    print("wrote docs/integrators.md and docs/integrators.png")


if __name__ == "__main__":
    main()
