#!/usr/bin/env python3
"""Accuracy of the two integrators against the time step (issue: pair-split; issue 28).

Runs `fpmd` for three fluids, both integrators (and the pair-split variants) and a
range of time steps, then writes docs/integrators.md (tables with standard errors: the
temperatures, the pressure, the potential energy per particle U/N and the first peak of
g(r), and the largest dt at which the structure stays within 0.5 % of its dt -> 0
value) and docs/integrators.png (the errors in kT, U/N, p and the g(r) peak against dt).

    cargo build --release
    python3 studies/integrators.py            # about 30 minutes on one thread
    python3 studies/integrators.py --report   # rewrite the page from the cache only

The binary is $FPMD (default target/release/fpmd); each run uses $FPMD_THREADS threads
(default 1; results do not depend on it). Results are cached in docs/integrators.json,
so an interrupted study resumes; entries measured with other run settings are measured
again. Needs matplotlib for the plot (`pip install matplotlib`); without it only the
tables are written.
"""
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPMD = os.environ.get("FPMD", os.path.join(ROOT, "target", "release", "fpmd"))
THREADS = os.environ.get("FPMD_THREADS", "1")
TIMESTEPS = [0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08]
# Smaller time steps where an integrator is off already at dt = 0.005 (fluid -> integrator -> dts).
EXTRA_TIMESTEPS = {"FPM, high friction (I = 0.1, γ = 45)": {"dpd-vv": [0.0025]}}
ALL_TIMESTEPS = TIMESTEPS + [0.0025]  # the seed of a run is 100 + 100 * replica + index here
# Independent runs (seeds) of each case, pooled: the mean of the replicas, its error
# from theirs.
REPLICAS = 2
EQUILIBRATION_TIME = 5.0
PRODUCTION_TIME = 40.0
# g(r) is sampled every RDF_INTERVAL time units (at least every RDF_MIN_EVERY steps).
RDF_INTERVAL = 0.2
RDF_MIN_EVERY = 2
# A cached entry is reused only if it was measured with these settings.
SETTINGS = {"equilibration": EQUILIBRATION_TIME, "production": PRODUCTION_TIME, "thermo_every": 1,
            "rdf": {"r_max": 2.0, "bins": 100, "interval": RDF_INTERVAL}}
TOLERANCE = 0.005  # "structure within 0.5 %"
CACHE = os.path.join(ROOT, "docs", "integrators.json")
FLUIDS = {
    "Groot-Warren DPD (γ = 4.5)": dict(inertia='"frozen"', gamma_par=4.5, gamma_perp=0.0),
    "FPM with spin (I = 0.1, γ = 4.5)": dict(inertia="0.1", gamma_par=4.5, gamma_perp=4.5),
    "FPM, high friction (I = 0.1, γ = 45)": dict(inertia="0.1", gamma_par=45.0, gamma_perp=45.0),
}
LOW_FRICTION = [name for name, f in FLUIDS.items() if f["gamma_par"] < 10]
INTEGRATORS = {
    "dpd-vv": 'kind = "dpd-vv"\nlambda = 0.5',
    "pair-split": 'kind = "pair-split"\norder = "symmetric"',
    "pair-split (before)": 'kind = "pair-split"\norder = "before"',
    "pair-split (middle)": 'kind = "pair-split"\norder = "middle"',
    "pair-split (2 substeps)": 'kind = "pair-split"\norder = "symmetric"\nsubsteps = 2',
}
# Time steps of each variant other than dpd-vv and pair-split (all of TIMESTEPS).
VARIANT_TIMESTEPS = {
    "pair-split (before)": [0.01, 0.02, 0.04, 0.06],
    "pair-split (middle)": [0.01, 0.02, 0.04, 0.06],
    "pair-split (2 substeps)": [0.02, 0.04, 0.06, 0.08],
}
# The independent check of issue 28 (dt -> 0, and Monte Carlo), for comparison.
INDEPENDENT = {"pressure": (23.658, 0.008), "potential_energy": (4.5459, 0.0009)}
STRUCTURE = [("potential_energy", "U/N"), ("pressure", "p"), ("rdf_peak_height", "g(r) peak")]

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
[analysis]
rdf = {{ r_max = {r_max}, bins = {bins}, every = {rdf_every} }}
"""


def run_case(tmp, fluid, integrator, dt, replica):
    seed = 100 + 100 * replica + ALL_TIMESTEPS.index(dt)
    steps = int(round((EQUILIBRATION_TIME + PRODUCTION_TIME) / dt))
    equilibration = int(round(EQUILIBRATION_TIME / dt))
    rdf_every = max(RDF_MIN_EVERY, int(round(RDF_INTERVAL / dt)))
    text = CONFIG.format(seed=seed, integrator=INTEGRATORS[integrator], dt=dt, steps=steps,
                         equilibration=equilibration, thermo=SETTINGS["thermo_every"],
                         r_max=SETTINGS["rdf"]["r_max"], bins=SETTINGS["rdf"]["bins"],
                         rdf_every=rdf_every, **fluid)
    cfg = os.path.join(tmp, "run.toml")
    out = os.path.join(tmp, "run")
    with open(cfg, "w") as f:
        f.write(text)
    start = time.time()
    p = subprocess.run([FPMD, "run", cfg, "--output", out, "--force", "--threads", THREADS],
                       capture_output=True, text=True)
    wall = time.time() - start
    if p.returncode != 0:
        shutil.rmtree(out, ignore_errors=True)
        return {"failed": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else "failed",
                "settings": SETTINGS, "seed": seed, "wall_s": wall}
    summary = json.load(open(os.path.join(out, "summary.json")))
    shutil.rmtree(out, ignore_errors=True)
    s = summary["statistics"]
    r = {k: s[k] for k in ("temperature", "spin_temperature", "pressure", "potential_energy",
                           "pressure_kinetic", "pressure_conservative", "pressure_dissipative",
                           "pressure_random")}
    peak = summary["analysis"]["rdf"]["first_peak"]
    r["rdf_peak_height"] = peak["height"]
    r["rdf_peak_position"] = peak["position"]
    r["settings"] = SETTINGS
    r["seed"] = seed
    r["wall_s"] = wall
    return r


def fmt(e, digits=4):
    if e is None or e.get("mean") is None:
        return "–"
    if e.get("stderr") is None:  # too few samples for an error
        return f"{e['mean']:.{digits}f}"
    return f"{e['mean']:.{digits}f} ± {e['stderr']:.{digits}f}"


def pooled(estimates):
    """Inverse-variance weighted mean of independent estimates (mean, stderr)."""
    if any(not e["stderr"] for e in estimates):  # no errors: the plain mean
        return {"mean": sum(e["mean"] for e in estimates) / len(estimates), "stderr": None}
    w = [1.0 / e["stderr"] ** 2 for e in estimates]
    mean = sum(wi * e["mean"] for wi, e in zip(w, estimates)) / sum(w)
    return {"mean": mean, "stderr": 1.0 / math.sqrt(sum(w))}


def deviation(e, ref):
    """Relative deviation from the reference and its standard error (both in %)."""
    d = e["mean"] / ref["mean"] - 1.0
    se, sr = e["stderr"] or 0.0, ref["stderr"] or 0.0
    err = math.hypot(se / ref["mean"], e["mean"] * sr / ref["mean"] ** 2)
    return 100.0 * d, 100.0 * err


def fmt_dev(e, ref, digits=4):
    d, _ = deviation(e, ref)
    return f"{fmt(e, digits)} ({d + 0.0:+.2f} %)".replace("-0.00 %", "+0.00 %")


def timesteps_of(name, integ):
    return sorted(VARIANT_TIMESTEPS.get(integ, TIMESTEPS) + EXTRA_TIMESTEPS.get(name, {}).get(integ, []))


def combine(runs):
    """One result from the replicas of a case: failed if any failed; else, for each
    observable, the mean of the replicas and the standard error of that mean."""
    failed = [r for r in runs if "failed" in r]
    if failed:
        return failed[0]
    out = {"replicas": len(runs)}
    for key, e in runs[0].items():
        if not isinstance(e, dict) or "stderr" not in e:
            continue
        if e["mean"] is None:
            out[key] = e
            continue
        n = len(runs)
        errs = [r[key]["stderr"] for r in runs]
        out[key] = {"mean": sum(r[key]["mean"] for r in runs) / n,
                    "stderr": None if None in errs else math.sqrt(sum(x ** 2 for x in errs)) / n,
                    "samples": sum(r[key]["samples"] for r in runs)}
    return out


def limit(results, name, integ, keys):
    """The largest dt such that at it and every smaller dt measured, the run did not
    fail and every observable in keys is within TOLERANCE of the reference; and the
    first dt (if any) that is not."""
    good, bad = None, None
    for dt in timesteps_of(name, integ):
        r = results.get((name, integ, dt))
        if r is None:
            continue
        ok = "failed" not in r and all(
            abs(r[k]["mean"] / REFERENCE[k]["mean"] - 1.0) <= TOLERANCE for k in keys)
        if not ok:
            bad = dt
            break
        good = dt
    return good, bad


REFERENCE = {}


def main():
    if not os.path.exists(FPMD):
        sys.exit(f"build first: cargo build --release ({FPMD} is missing)")
    # Results are cached in docs/integrators.json, so an interrupted study resumes;
    # delete the file to measure everything again.
    # Keys: "fluid|integrator|dt|replica".
    runs = {}
    if os.path.exists(CACHE):
        for key, v in json.load(open(CACHE)).items():
            name, integ, dt, replica = key.split("|")
            if v.get("settings") == SETTINGS and name in FLUIDS and integ in INTEGRATORS:
                runs[(name, integ, float(dt), int(replica))] = v
    # `--report` writes the doc from the cache alone (the replicas measured so far).
    report_only = "--report" in sys.argv[1:]
    with tempfile.TemporaryDirectory() as tmp:
        for replica in range(0 if report_only else REPLICAS):
            for name, fluid in FLUIDS.items():
                for integ in INTEGRATORS:
                    for dt in timesteps_of(name, integ):
                        if (name, integ, dt, replica) in runs:
                            continue
                        r = run_case(tmp, fluid, integ, dt, replica)
                        runs[(name, integ, dt, replica)] = r
                        json.dump({"|".join(map(str, k)): v for k, v in sorted(runs.items())},
                                  open(CACHE, "w"), indent=1)
                        print(f"{name} | {integ} | dt = {dt} | replica {replica}: " + (r.get("failed") or (
                        f"kT {fmt(r['temperature'])}, U/N {fmt(r['potential_energy'])}, "
                            f"p {fmt(r['pressure'], 3)}, g_max {fmt(r['rdf_peak_height'])}"))
                              + f" [{r['wall_s']:.0f} s]", flush=True)
    total_wall = sum(r.get("wall_s", 0.0) for r in runs.values())
    results = {}
    for (name, integ, dt, replica) in runs:
        results[(name, integ, dt)] = combine([runs[(name, integ, dt, k)] for k in range(REPLICAS)
                                              if (name, integ, dt, k) in runs])
    # The dt -> 0 reference: the symmetric pair-split runs at dt = 0.005 of the three
    # fluids, pooled. Static structure depends on the conservative force and kT only, so
    # it is the same for every fluid here; pair-split's error in it grows as dt², and is
    # about 0.01 % in U/N at dt = 0.005.
    ref_runs = [results[(name, "pair-split", TIMESTEPS[0])] for name in FLUIDS]
    for key, _ in STRUCTURE + [("rdf_peak_position", "")]:
        REFERENCE[key] = pooled([r[key] for r in ref_runs])

    lines = [
        "# Integrator accuracy against the time step",
        "",
        "Measured with `python3 studies/integrators.py` (after `cargo build --release`): 1536",
        "particles (8 × 8 × 8 box, ρ = 3, a = 25, kT = 1, r_c = 1, s = 2), "
        f"{EQUILIBRATION_TIME:g} time units of equilibration and {PRODUCTION_TIME:g} of production",
        "per run (production 500 steps at dt = 0.08, 8000 at 0.005, 16000 at 0.0025), thermo every",
        f"step, g(r) (r_max = 2, 100 bins) every {RDF_INTERVAL:g} time units (every {RDF_MIN_EVERY} steps at dt = 0.08);",
        f"{REPLICAS} independent runs (seeds) of each case, pooled; means ± standard errors by block",
        f"averaging. The {len(runs)} runs took {total_wall / 60:.0f} minutes of wall time in all, one at a time with",
        f"one thread each (`FPMD_THREADS={THREADS}`), on a shared 2-core machine:",
        "`FPMD=target/release/fpmd python3 studies/integrators.py` regenerates everything (delete",
        "docs/integrators.json first; without that it reuses the cached runs and takes seconds).",
        "`pair-split` is the symmetric splitting (half sweep, velocity Verlet, half sweep);",
        "`pair-split (before)` does one full sweep before the Verlet step; `(middle)` one sweep",
        "at mid-step (BAOAB-like); `(2 substeps)` two Verlet steps of dt/2 for the conservative",
        "force between the half sweeps. Temperatures are",
        "measured at the end of each step. \"blew up\" means the run stopped on a numerical fault.",
        "U/N is the potential energy per particle (`potential_energy` in summary.json); g_max and",
        "r_max are the height and position of g(r)'s first peak (`analysis.rdf.first_peak`).",
        "The percentages are the deviations from the dt → 0 reference (see",
        "[Structure against the time step](#structure-against-the-time-step)).",
        "",
    ]
    for name in FLUIDS:
        lines += [f"## {name}", "",
                  "| dt | integrator | kT (translational) | kT (rotational) | pressure | U/N | g_max | r_max |",
                  "|---|---|---|---|---|---|---|---|"]
        for dt in sorted(ALL_TIMESTEPS):
            for integ in INTEGRATORS:
                r = results.get((name, integ, dt))
                if r is None:
                    continue
                if "failed" in r:
                    lines.append(f"| {dt} | {integ} | blew up | | | | | |")
                else:
                    lines.append(
                        f"| {dt} | {integ} | {fmt(r['temperature'])} | {fmt(r['spin_temperature'])} | "
                        f"{fmt_dev(r['pressure'], REFERENCE['pressure'], 3)} | "
                        f"{fmt_dev(r['potential_energy'], REFERENCE['potential_energy'])} | "
                        f"{fmt_dev(r['rdf_peak_height'], REFERENCE['rdf_peak_height'])} | "
                        f"{fmt(r['rdf_peak_position'], 3)} |")
        lines.append("")
    # Where dpd-vv leaves 1 %.
    lines += ["## Where dpd-vv leaves 1 % (temperature)", ""]
    for name in FLUIDS:
        bad = [dt for dt in timesteps_of(name, "dpd-vv")
               if "failed" in results[(name, "dpd-vv", dt)]
               or abs(results[(name, "dpd-vv", dt)]["temperature"]["mean"] - 1) > 0.01
               or (results[(name, "dpd-vv", dt)]["spin_temperature"]["mean"] is not None
                   and abs(results[(name, "dpd-vv", dt)]["spin_temperature"]["mean"] - 1) > 0.01)]
        lines.append(f"- {name}: " + (f"first at dt = {bad[0]}" if bad else "never in this range"))
    lines.append("")
    lines += structure_section(results, runs)
    with open(os.path.join(ROOT, "docs", "integrators.md"), "w") as f:
        f.write("\n".join(lines))
    print(f"wrote docs/integrators.md (runs took {total_wall / 60:.1f} min in all)")
    plot(results)


def scatter_check(runs, key):
    """The scatter between the replicas of each case against their block errors: the
    root mean square of (a - b) / sqrt(2) over the cases, and the mean block error, in %
    of the reference."""
    diffs, errs = [], []
    for (name, integ, dt, k), r in runs.items():
        other = runs.get((name, integ, dt, k + 1))
        if k != 0 or other is None or "failed" in r or "failed" in other \
                or r[key]["stderr"] is None or other[key]["stderr"] is None:
            continue
        diffs.append((r[key]["mean"] - other[key]["mean"]) ** 2 / 2.0)
        errs.append(0.5 * (r[key]["stderr"] + other[key]["stderr"]))
    if not diffs:
        return None
    m = REFERENCE[key]["mean"]
    return 100 * math.sqrt(sum(diffs) / len(diffs)) / m, 100 * sorted(errs)[len(errs) // 2] / m, len(diffs)


def smallest(limits):
    """The smallest of some dt limits, or words if one of them is below the grid."""
    return "(below the grid)" if None in limits else min(limits)


def structure_section(results, runs):
    ref = REFERENCE
    ind_p, ind_u = INDEPENDENT["pressure"], INDEPENDENT["potential_energy"]
    dp, dpe = deviation(ref["pressure"], {"mean": ind_p[0], "stderr": ind_p[1]})
    du, due = deviation(ref["potential_energy"], {"mean": ind_u[0], "stderr": ind_u[1]})
    hi = [n for n in FLUIDS if n not in LOW_FRICTION][0]
    gw = LOW_FRICTION[0]

    def dev(name, integ, dt, key):
        r = results.get((name, integ, dt))
        if r is None or "failed" in r:
            return None
        return deviation(r[key], ref[key])

    def pct(name, integ, dt, key):
        d = dev(name, integ, dt, key)
        return "blew up" if d is None else f"{d[0]:+.2f} ± {d[1]:.2f} %"

    def errors(key):
        es = sorted(100 * r[key]["stderr"] / ref[key]["mean"] for r in results.values()
                    if "failed" not in r and r[key]["stderr"] is not None) or [math.nan]
        return f"{es[len(es) // 10]:.2f}–{es[(9 * len(es)) // 10]:.2f} %"

    checks = [(label, scatter_check(runs, key)) for key, label in STRUCTURE + [("rdf_peak_position", "r_max")]]
    checks = [(label, c) for label, c in checks if c is not None]
    vv_blow = [dt for dt in timesteps_of(hi, "dpd-vv") if "failed" in results[(hi, "dpd-vv", dt)]]

    out = [
        "## Structure against the time step",
        "",
        "The static structure of these fluids (U/N, p, g(r)) depends only on the conservative",
        "force and kT, not on the friction or the spins, so all three fluids share one dt → 0",
        f"value. The reference is the symmetric pair-split runs at dt = {TIMESTEPS[0]} of the three fluids,",
        f"pooled ({len(FLUIDS) * REPLICAS} runs; there U/N is above its dt² extrapolation by about 0.01 %):",
        "",
        f"- U/N = {fmt(ref['potential_energy'])} (the independent check of issue 28, dt → 0: "
        f"{ind_u[0]} ± {ind_u[1]}; difference {du:+.2f} ± {due:.2f} %);",
        f"- p = {fmt(ref['pressure'], 3)} (independent check: {ind_p[0]} ± {ind_p[1]}; "
        f"difference {dp:+.2f} ± {dpe:.2f} %);",
        f"- g(r)'s first peak: g_max = {fmt(ref['rdf_peak_height'])} at r = "
        f"{fmt(ref['rdf_peak_position'], 3)}.",
        "",
        f"Each case is {REPLICAS} independent runs (seeds) of {PRODUCTION_TIME:g} time units of production, pooled;",
        f"the standard errors of the pooled values (10th to 90th percentile over the cases) are",
        f"{errors('potential_energy')} on U/N, {errors('pressure')} on p and {errors('rdf_peak_height')} on g_max "
        "(a few g_max errors are larger, where one block lost the peak).",
        "The block errors hold: between the two replicas of a case, one run scatters by " +
        ", ".join(f"{c[0]:.2f} % in {label} (median block error {c[1]:.2f} %)" for label, c in checks) +
        f", root mean square over the {checks[0][1][2]} cases.",
        f"The table gives the largest dt of the grid at which the quantity is within {100 * TOLERANCE:g} % of",
        "the reference, at that dt and at every smaller one measured (by the mean; the error",
        "bars are in the tables above), and after the arrow the first dt that is not, with its",
        "deviation. A dt alone means every dt measured is within. The variants were run at the",
        "time steps of the tables above only, so their limits are bounded by that grid. The",
        "peak position r_max is not used: the peak is flat, so its position scatters between",
        f"runs by {dict(checks)['r_max'][0]:.1f} %, more than its block error, and shows no trend in dt.",
        "",
        "| fluid | integrator | U/N | p | g_max | all three |",
        "|---|---|---|---|---|---|",
    ]

    def cell(name, integ, keys):
        good, bad = limit(results, name, integ, keys)
        text = "none" if good is None else f"{good}"
        if bad is not None:
            r = results[(name, integ, bad)]
            if "failed" in r:
                text += f" → {bad}: blew up"
            elif len(keys) == 1:
                d, e = deviation(r[keys[0]], ref[keys[0]])
                text += f" → {bad}: {d:+.2f} ± {e:.2f} %"
            else:
                failing = [label for k, label in STRUCTURE
                           if abs(r[k]["mean"] / ref[k]["mean"] - 1.0) > TOLERANCE]
                text += f" → {bad}: " + ", ".join(failing)
        return f"**{text}**" if len(keys) > 1 else text

    limits = {}
    keys = [k for k, _ in STRUCTURE]
    for name in FLUIDS:
        for integ in INTEGRATORS:
            limits[(name, integ)] = limit(results, name, integ, keys)[0]
            out.append(f"| {name} | {integ} | {cell(name, integ, ['potential_energy'])} | "
                       f"{cell(name, integ, ['pressure'])} | {cell(name, integ, ['rdf_peak_height'])} | "
                       f"{cell(name, integ, keys)} |")
    out.append("")

    # The finding of issue 28 at γ = 45, in this study's numbers.
    rows = []
    for dt in (0.03, 0.05, 0.08):
        r = results.get((hi, "pair-split", dt))
        if r and "failed" not in r:
            t = 100 * (r["temperature"]["mean"] - 1)
            ts = 100 * (r["spin_temperature"]["mean"] - 1)
            rows.append(f"- dt = {dt} (γ dt = {45 * dt:.3g}): kT {t:+.2f} % (spin {ts:+.2f} %), but U/N "
                        f"{pct(hi, 'pair-split', dt, 'potential_energy')}, p {pct(hi, 'pair-split', dt, 'pressure')}, "
                        f"g_max {pct(hi, 'pair-split', dt, 'rdf_peak_height')};")
    rows[-1] = rows[-1][:-1] + "."

    def comp(name, integ, dt, key):
        r = results.get((name, integ, dt))
        return r[key]["mean"]

    c0 = {k: comp(hi, "pair-split", 0.005, k) for k in ("pressure_conservative", "pressure_dissipative", "pressure_random")}
    c8 = {k: comp(hi, "pair-split", 0.08, k) for k in ("pressure_conservative", "pressure_dissipative", "pressure_random")}
    vv = [(dt, comp(name, "dpd-vv", dt, "pressure_dissipative"), g * dt)
          for name, g in ((gw, 4.5), (hi, 45.0)) for dt in (0.005, 0.02)
          if "failed" not in results[(name, "dpd-vv", dt)]]
    ps_all = [limits[(n, "pair-split")] for n in FLUIDS]
    ps_limit = min(ps_all) if None not in ps_all else None
    out += [
        "**pair-split holds the temperature at large γ dt, but not the structure.** At γ = 45:",
        "",
        *rows,
        "",
        "This reproduces the independent check of issue 28 (U/N +1.1 % at dt = 0.05 and +3.0 % at",
        "0.08, p 23.616 ± 0.016 and 23.597 ± 0.017, kT within 0.3 %).",
        "",
        "The pair sweep integrates the friction and the noise exactly, whatever γ dt, which is",
        "why kT stays right. The conservative force is still integrated by velocity Verlet at",
        "dt, whatever the friction, and its error (of order (ω dt)², 2/ω ≈ 0.14 for a = 25)",
        "shifts the configurations sampled: U/N rises as dt², the first peak of g(r) flattens,",
        "and the conservative virial falls slightly (at γ = 45 from "
        f"{c0['pressure_conservative']:.3f} at dt = 0.005 to {c8['pressure_conservative']:.3f} at 0.08, with the",
        f"dissipative and random virials {c8['pressure_dissipative']:+.3f} and {c8['pressure_random']:+.3f} there): the",
        "pressure is the least sensitive of the three, U/N the most. So pair-split's structure",
        "limit is the same for γ = 4.5 and γ = 45, and is set by the Verlet step alone.",
        "",
        "dpd-vv errs differently. Its mean dissipative virial, zero in the exact dynamics, is",
        "about 0.6 γ dt (" + ", ".join(f"{v:+.3f} at γ dt = {gd:.3g}" for dt, v, gd in vv) + ";",
        "its friction acts on predicted velocities), and adds to the heating; so its pressure",
        "is high already at small dt when γ is large "
        f"(γ = 45: p {pct(hi, 'dpd-vv', 0.005, 'pressure')} at dt = 0.005, "
        f"{pct(hi, 'dpd-vv', 0.0025, 'pressure')} at 0.0025), while its U/N falls "
        f"({pct(hi, 'dpd-vv', 0.01, 'potential_energy')} at dt = 0.01)"
        + (f", and it blows up from dt = {vv_blow[0]} on." if vv_blow else "."),
        "",
        "`order = \"middle\"` (BAOAB-like) samples the configurations best: its U/N and g_max",
        f"stay within 0.5 % up to dt = 0.06 (U/N {pct(gw, 'pair-split (middle)', 0.06, 'potential_energy')} for",
        f"Groot–Warren, {pct(hi, 'pair-split (middle)', 0.06, 'potential_energy')} at γ = 45), but its end-of-step velocities are",
        f"cold, and so is the kinetic part of its pressure (p {pct(gw, 'pair-split (middle)', 0.06, 'pressure')}",
        "for Groot–Warren at 0.06). `substeps = 2` halves the Verlet step and so",
        "moves pair-split's structure limit up by about a factor 2 in dt.",
        "",
        "**Which dt to use.** For structure-sensitive work (equation of state, energies, g(r),",
        "anything compared at the 0.5 % level with Monte Carlo or another code) use",
        (f"**dt ≤ {ps_limit} with pair-split**, whatever the friction" if ps_limit is not None
         else "a dt below the grid with pair-split"),
        f"(or dt ≤ {smallest([limits[(n, 'pair-split (2 substeps)')] for n in FLUIDS])} with `substeps = 2`); "
        f"with dpd-vv, dt ≤ {smallest([limits[(n, 'dpd-vv')] for n in LOW_FRICTION])} at γ = 4.5 and "
        f"dt ≤ {smallest([limits[(hi, 'dpd-vv')]])} at γ = 45.",
        "A larger dt with pair-split is fine for the temperature, and for dynamics at high",
        "friction, but its U/N, p and g(r) then carry the errors above.",
        "",
        "To regenerate this section with the rest of the page: delete docs/integrators.json and",
        f"run `FPMD=target/release/fpmd python3 studies/integrators.py` ({len(runs)} runs, "
        f"{sum(r.get('wall_s', 0.0) for r in runs.values()) / 60:.0f} minutes on one thread here).",
        "",
    ]
    return out


def plot(results):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: wrote the tables only")
        return
    fig, axes = plt.subplots(4, 3, figsize=(15, 17))
    colours = dict(zip(INTEGRATORS, ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:red"]))
    for col, name in enumerate(FLUIDS):
        ax = axes[0][col]
        for integ in INTEGRATORS:
            for key, marker, ls in (("temperature", "o", "-"), ("spin_temperature", "s", "--")):
                xs, ys, es = [], [], []
                for dt in sorted(ALL_TIMESTEPS):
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
            blown = [dt for dt in sorted(ALL_TIMESTEPS) if "failed" in results.get((name, integ, dt), {})]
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
        for row, key, label, ylim in ((1, "potential_energy", "U/N", (-2.0, 4.0)), (2, "pressure", "p", (-1.5, 4.5)),
                                      (3, "rdf_peak_height", "g_max", (-4.0, 2.0))):
            ax = axes[row][col]
            for integ in INTEGRATORS:
                xs, ys, es = [], [], []
                for dt in sorted(ALL_TIMESTEPS):
                    r = results.get((name, integ, dt))
                    if r is None or "failed" in r:
                        continue
                    d, e = deviation(r[key], REFERENCE[key])
                    xs.append(dt)
                    ys.append(d)
                    es.append(e)
                if xs:
                    ax.errorbar(xs, ys, yerr=es, marker="o", color=colours[integ], label=integ, capsize=2)
            ax.axhline(0.0, color="black", lw=0.6)
            for y in (-100 * TOLERANCE, 100 * TOLERANCE):
                ax.axhline(y, color="grey", lw=0.8, ls=":")
            ax.set_ylim(*ylim)
            ax.set_title(f"{name}: {label}", fontsize=10)
            ax.set_xlabel("time step dt")
            ax.set_ylabel(f"{label} / ({label})_dt→0 − 1  (%)")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(ROOT, "docs", "integrators.png"), dpi=100)
    print("wrote docs/integrators.png")


if __name__ == "__main__":
    main()
