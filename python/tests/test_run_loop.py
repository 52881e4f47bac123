"""Python runs go through the command's run loop: the same files, measurements and
checkpoints; and the state can be built, read and changed from numpy."""

import filecmp

import numpy as np
import pytest

import fpmd
from sample_configs import CONFIGS

# A small 3D DPD fluid with [analysis]: every measurement the run loop feeds, and a
# trajectory, so that a Python run writes every kind of file the command writes.
MEASURED = CONFIGS["dpd_3d"].replace(
    "[run]\nsteps = 200",
    "[run]\nsteps = 120\nequilibration = 20\ncheckpoint_every = 40",
) + """
[analysis.rdf]
every = 10
r_max = 2.5
[analysis.vacf]
every = 2
max_lag = 10
[analysis.green_kubo]
max_lag = 10
[analysis.profile]
axis = "z"
bins = 6
every = 10
"""


def measured(**kw):
    return fpmd.Simulation.from_toml(MEASURED, **kw)


def test_a_python_run_writes_the_files_of_the_command_byte_for_byte(tmp_path, cli):
    cfg = tmp_path / "m.toml"
    cfg.write_text(MEASURED)
    cli("run", cfg, "--output", tmp_path / "cli")
    sim = fpmd.Simulation.from_file(cfg, output=tmp_path / "py")
    sim.run()
    names = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "py").iterdir())
    for expected in ("thermo.csv", "trajectory.xyz", "checkpoint", "rdf.csv", "vacf.csv", "green_kubo.csv",
                     "profile.csv", "rdf.png", "config.toml", "summary.json"):
        assert expected in names
    # Every file but the summary (whose timings differ) is the same, byte for byte.
    same, different, errors = filecmp.cmpfiles(tmp_path / "cli", tmp_path / "py",
                                                [n for n in names if n != "summary.json"], shallow=False)
    assert different == [] and errors == []
    import json

    a = json.loads((tmp_path / "cli" / "summary.json").read_text())
    b = json.loads((tmp_path / "py" / "summary.json").read_text())
    assert a["analysis"] == b["analysis"] and a["statistics"] == b["statistics"]


def test_an_output_folder_holding_a_run_is_refused_unless_forced(tmp_path):
    sim = measured(output=tmp_path / "a")
    sim.run(10)
    with pytest.raises(ValueError, match="already holds a run.*force=True"):
        measured(output=tmp_path / "a")
    measured(output=tmp_path / "a", force=True)


def test_measurements_are_python_objects_with_errors():
    sim = measured()
    assert sim.measurements() is not None
    sim.run()
    m = sim.measurements()
    rdf = m["rdf"]
    assert set(rdf) >= {"r", "g", "g_err"}
    assert rdf["r"].shape == rdf["g"].shape and rdf["g"].max() > 1.0
    assert np.all(rdf["g_err"][rdf["r"] > 0.5] > 0)
    eta = m["summary"]["green_kubo"]["viscosity"]
    assert eta["stderr"] > 0 and np.isfinite(eta["mean"])
    assert fpmd.Simulation.from_toml(CONFIGS["dpd_3d"]).measurements() is None


def test_a_python_checkpoint_carries_the_measurements(tmp_path, cli):
    cfg = tmp_path / "m.toml"
    cfg.write_text(MEASURED)
    # Stopped halfway in Python, finished by the command.
    sim = fpmd.Simulation.from_file(cfg, output=tmp_path / "py")
    sim.run(60)
    p = cli("run", "--resume", tmp_path / "py", check=True)
    assert "older fpmd" not in p.stderr and "start again" not in p.stderr
    cli("run", cfg, "--output", tmp_path / "cli")
    for name in ("rdf.csv", "vacf.csv", "green_kubo.csv", "profile.csv", "thermo.csv"):
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    # load_checkpoint continues them too.
    sim.save_checkpoint(tmp_path / "half")
    back = fpmd.Simulation.load_checkpoint(tmp_path / "half")
    back.run()
    sim.run()
    np.testing.assert_array_equal(back.measurements()["rdf"]["g"], sim.measurements()["rdf"]["g"])


def test_pair_forces_are_the_full_pair_forces_under_either_integrator():
    split = fpmd.Simulation.from_toml(CONFIGS["mixture_3d"])
    vv = fpmd.Simulation.from_toml(CONFIGS["mixture_3d"].replace('kind = "pair-split"', 'kind = "dpd-vv"'))
    np.testing.assert_array_equal(split.positions, vv.positions)
    # At step 0 the velocity-Verlet forces are the pair forces with this step's noise.
    full = split.pair_forces()
    np.testing.assert_array_equal(full["forces"], vv.forces)
    np.testing.assert_array_equal(full["torques"], vv.torques)
    assert np.abs(full["torques"]).max() > 0
    # What pair-split itself holds: the conservative force alone, and no torque.
    assert not split.torques.any()
    conservative = fpmd.Simulation.from_toml(
        CONFIGS["mixture_3d"].replace("gamma_par = 4.5, gamma_perp = 4.5", "gamma_par = 0.0, gamma_perp = 0.0")
        .replace("gamma_par = 6.0, gamma_perp = 3.0", "gamma_par = 0.0, gamma_perp = 0.0")
    )
    # (The same force by another sum: equal to round-off.)
    np.testing.assert_allclose(split.forces, conservative.pair_forces()["forces"], rtol=0, atol=1e-12)
    # The state is left as it was.
    x = split.positions
    split.pair_forces()
    np.testing.assert_array_equal(split.positions, x)


def test_compute_forces_gives_the_pressure_after_a_load(tmp_path):
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    sim.run(40)
    row = {k: v[-1] for k, v in sim.thermo().items()}
    sim.save_checkpoint(tmp_path / "c", outputs=False)
    back = fpmd.Simulation.load_checkpoint(tmp_path / "c")
    assert np.isnan(back.observables()["pressure_conservative"])
    back.compute_forces()
    assert back.observables()["pressure_conservative"] == row["pressure_conservative"]
    np.testing.assert_array_equal(back.positions, sim.positions)


def test_a_simulation_from_arrays():
    src = fpmd.Simulation.from_toml(CONFIGS["mixture_3d"])
    src.run(20)
    cfg = src.config
    state = {"positions": src.positions, "velocities": src.velocities, "spins": src.spins, "types": src.types}
    sim = fpmd.Simulation.from_dict(cfg, state=state)
    for name in ("positions", "velocities", "spins", "types"):
        np.testing.assert_array_equal(getattr(sim, name), getattr(src, name), err_msg=name)
    # Fewer particles, types by name, velocities and spins drawn at kT.
    n = 150
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 5.0, size=(n, 3))
    names = np.where(np.arange(n) < 30, "solute", "solvent").tolist()
    sim = fpmd.Simulation.from_dict(cfg, state={"positions": x, "types": names})
    assert len(sim) == n and sim.config["system"]["particles"] == n
    np.testing.assert_allclose(sim.positions, x, rtol=0, atol=1e-12)
    assert (sim.types == 1).sum() == 30
    assert abs(sim.observables()["temperature"] - 1.0) < 0.3
    np.testing.assert_allclose(sim.velocities.T @ np.where(sim.types == 1, 4.0, 1.0), 0, atol=1e-12)
    sim.run(10)
    with pytest.raises(ValueError, match='state: unknown key "forces"'):
        fpmd.Simulation.from_dict(cfg, state={"positions": x, "forces": x})
    with pytest.raises(ValueError, match="give state\\[\"types\"\\]"):
        fpmd.Simulation.from_dict(cfg, state={"positions": x})
    with pytest.raises(ValueError, match='names "water"'):
        fpmd.Simulation.from_dict(cfg, state={"positions": x, "types": ["water"] * n})


def test_parameters_change_between_runs_and_the_continuation_is_reproducible(tmp_path):
    def story():
        sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
        sim.run(30)
        sim.update({"system": {"kT": 1.5}, "pairs": [{"conservative": {"a": 18.0}}],
                    "flow": {"body_force": [{"force": [0.05, 0.0, 0.0]}]}})
        return sim

    a, b = story(), story()
    assert a.step_count == 30 and a.kT == 1.5 and a.config["pairs"][0]["conservative"]["a"] == 18.0
    a.save_checkpoint(tmp_path / "c", outputs=False)
    c = fpmd.Simulation.load_checkpoint(tmp_path / "c")
    for s in (a, b, c):
        s.run(100)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.positions, c.positions)
    t = a.thermo()
    late = t["step"] > 80
    assert abs(t["temperature"][late].mean() - 1.5) < 0.1
    assert a.velocities[:, 0].mean() > 0.05  # the body force drives a flow


def test_the_time_step_and_the_shear_rate_change_with_a_continuous_clock(tmp_path, cli):
    def story():
        sim = fpmd.Simulation.from_toml(CONFIGS["mixture_3d"])  # pair-split
        sim.run(40)
        t0 = sim.time
        sim.update({"integrator": {"timestep": 0.01}, "flow": {"shear_rate": 0.3}})
        assert sim.time == t0 and sim.timestep == 0.01
        return sim

    a, b = story(), story()
    a.run(30)
    assert abs(a.time - (40 * 0.02 + 30 * 0.01)) < 1e-12
    # The checkpoint holds the clock: Python and the command continue it exactly.
    (tmp_path / "run").mkdir()
    a.save_checkpoint(tmp_path / "run" / "checkpoint")
    b.run(30)
    np.testing.assert_array_equal(a.positions, b.positions)
    back = fpmd.Simulation.load_checkpoint(tmp_path / "run" / "checkpoint")
    assert back.time == a.time
    for s in (a, back):
        s.run(50)
    np.testing.assert_array_equal(a.positions, back.positions)
    cli("run", "--resume", tmp_path / "run", "--steps", 170)
    t = fpmd.read_thermo(tmp_path / "run" / "thermo.csv")
    assert t["step"][-1] == 170 and abs(t["time"][-1] - (40 * 0.02 + 130 * 0.01)) < 1e-12
    m = a.measurements()["summary"]["lees_edwards"]
    assert m["shear_rate"] == 0.3


def test_what_cannot_change_mid_run_is_refused_by_name():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    for change, key in (
        ({"integrator": {"kind": "pair-split"}}, "integrator.kind"),
        ({"system": {"seed": 9}}, "system.seed"),
        ({"system": {"box": [7.0, 7.0, 7.0]}}, "system.box"),
        ({"types": [{"mass": 2.0}]}, "types"),
    ):
        with pytest.raises(ValueError, match=f"cannot change {key}"):
            sim.update(change)
    with pytest.raises(ValueError, match="system.temperature"):
        sim.update({"system": {"temperature": 1.0}})
    assert sim.kT == 1.0


def test_dict_errors_name_the_dict_path():
    cfg = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"]).config
    bad = dict(cfg, system=dict(cfg["system"], temperature=1.0))
    with pytest.raises(ValueError) as e:
        fpmd.Simulation.from_dict(bad)
    assert str(e.value).startswith("system.temperature: unknown field `temperature`")
    assert "line" not in str(e.value)
    missing = {k: v for k, v in cfg.items() if k != "version"}
    with pytest.raises(ValueError) as e:
        fpmd.Simulation.from_dict(missing)
    assert str(e.value) == "missing field `version` at the top level of the configuration"


def test_a_negative_seed_is_a_value_error():
    for bad in (-1, 2**64):
        with pytest.raises(ValueError, match="seed = .*: must be an integer from 0 to 2\\*\\*64 - 1"):
            fpmd.Simulation.from_toml(CONFIGS["dpd_3d"], seed=bad)
    # Above 2^56 the configuration's own check speaks (as for `fpmd run --seed`).
    assert fpmd.Simulation.from_toml(CONFIGS["dpd_3d"], seed=2**56 - 1).seed == 2**56 - 1
    with pytest.raises(ValueError, match="system.seed = 72057594037927936: must be below 2\\^56"):
        fpmd.Simulation.from_toml(CONFIGS["dpd_3d"], seed=2**56)


def test_arrays_are_read_only():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    for name in ("positions", "velocities", "spins", "types", "forces", "torques", "images", "tags"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(sim, name)[0] += 1


def test_a_checkpoint_into_a_missing_folder_names_the_folder(tmp_path):
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    with pytest.raises(FileNotFoundError) as e:
        sim.save_checkpoint(tmp_path / "nowhere" / "checkpoint")
    assert "nowhere" in str(e.value) and "thermo.csv" not in str(e.value)


def test_the_study_example_runs_end_to_end(tmp_path):
    import importlib.util
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "study.py"
    out = tmp_path / "study"
    p = subprocess.run([sys.executable, str(script), "--quick", "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Green–Kubo viscosity η = " in p.stdout and "first peak" in p.stdout
    for name in ("rdf.csv", "green_kubo.csv", "summary.json", "checkpoint", "thermo.csv"):
        assert (out / name).is_file(), name
    assert (out / "study.png").exists() == (importlib.util.find_spec("matplotlib") is not None)
