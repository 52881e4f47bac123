"""A run from Python and a run of the `fpmd` command with the same configuration and
seed are the same run, bit for bit; their checkpoints are interchangeable."""

import csv

import numpy as np

import fpmd
from sample_configs import CONFIGS, write_config


def read_csv(path):
    """thermo.csv parsed with Python's own float(): the header and a float array."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


def history_matrix(sim):
    t = sim.thermo()
    return np.column_stack([np.asarray(t[c], dtype=float) for c in sim.thermo_columns])


def read_last_frame(path, d):
    """Positions, velocities and spins of the last frame of trajectory.xyz."""
    lines = open(path).read().splitlines()
    frames, k = [], 0
    while k < len(lines):
        n = int(lines[k])
        frames.append(lines[k + 2 : k + 2 + n])
        k += n + 2
    rows = [ln.split() for ln in frames[-1]]
    ids = np.array([int(r[1]) for r in rows])
    assert np.array_equal(ids, np.arange(len(rows))), "frames are in tag order"
    x = np.array([[float(v) for v in r[2:5]] for r in rows])
    v = np.array([[float(v) for v in r[5:8]] for r in rows])
    spin = 1 if d == 2 else 3  # then the image counters and the type name
    w = np.array([[float(v) for v in r[8 : 8 + spin]] for r in rows])
    return x[:, :d], v[:, :d], (w[:, 0] if d == 2 else w)


def assert_same_state(a, b):
    for name in ("positions", "velocities", "spins", "types", "images", "forces", "torques"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.step_count == b.step_count


def test_python_run_equals_cli_run(tmp_path, config_file, cli):
    out = tmp_path / "cli"
    cli("run", config_file, "--output", out)
    sim = fpmd.Simulation.from_file(config_file)
    sim.run()  # to run.steps, as the command does
    header, rows = read_csv(out / "thermo.csv")
    assert header == sim.thermo_columns
    np.testing.assert_array_equal(history_matrix(sim), rows)  # exact, NaN == NaN
    # The command's final checkpoint holds the final state exactly.
    assert_same_state(sim, fpmd.Simulation.load_checkpoint(out / "checkpoint"))
    # And so does its trajectory's last frame, where there is one.
    if (out / "trajectory.xyz").exists():
        x, v, w = read_last_frame(out / "trajectory.xyz", sim.dimension)
        np.testing.assert_array_equal(sim.positions, x)
        np.testing.assert_array_equal(sim.velocities, v)
        np.testing.assert_array_equal(sim.spins, w)


def test_seed_override_matches_cli_seed(tmp_path, cli):
    cfg = write_config(tmp_path, "dpd.toml", CONFIGS["dpd_3d"].replace("steps = 200", "steps = 60"))
    cli("run", cfg, "--output", tmp_path / "s11", "--seed", 11)
    sim = fpmd.Simulation.from_file(cfg, seed=11)
    assert sim.seed == 11
    sim.run()
    _, rows = read_csv(tmp_path / "s11" / "thermo.csv")
    np.testing.assert_array_equal(history_matrix(sim), rows)
    other = fpmd.Simulation.from_file(cfg)
    other.run()
    assert not np.array_equal(other.positions, sim.positions)


def test_from_toml_and_from_dict_equal_from_file(tmp_path, config_file, config_name):
    a = fpmd.Simulation.from_file(config_file)
    b = fpmd.Simulation.from_toml(CONFIGS[config_name])
    c = fpmd.Simulation.from_dict(a.config)
    for s in (a, b, c):
        s.run(30)
    assert_same_state(a, b)
    assert_same_state(a, c)
    assert a.config_toml == c.config_toml


def test_cli_resumes_a_python_checkpoint_bit_identically(tmp_path, config_file, cli):
    full = tmp_path / "full"
    cli("run", config_file, "--output", full)
    sim = fpmd.Simulation.from_file(config_file)
    sim.run(sim.config["run"]["steps"] // 2 + 3)  # not at a thermo or checkpoint step
    part = tmp_path / "part"
    part.mkdir()
    sim.save_checkpoint(part / "checkpoint")
    cli("run", "--resume", part / "checkpoint")
    # The command continued to run.steps: thermo.csv is byte for byte the full run's.
    assert (part / "thermo.csv").read_bytes() == (full / "thermo.csv").read_bytes()
    assert_same_state(
        fpmd.Simulation.load_checkpoint(part / "checkpoint"), fpmd.Simulation.load_checkpoint(full / "checkpoint")
    )


def test_python_continues_a_cli_checkpoint_bit_identically(tmp_path, config_file, cli):
    full = tmp_path / "full"
    cli("run", config_file, "--output", full)
    part = tmp_path / "part"
    cli("run", config_file, "--output", part, "--steps", 50)
    sim = fpmd.Simulation.load_checkpoint(part / "checkpoint")
    assert sim.step_count == 50
    sim.run()  # to the stored run.steps (50, as --steps made it): nothing to do
    assert sim.step_count == 50
    sim.run(fpmd.Simulation.from_file(config_file).config["run"]["steps"] - 50)
    # The history holds the command's rows up to the checkpoint, then Python's.
    _, rows = read_csv(full / "thermo.csv")
    np.testing.assert_array_equal(history_matrix(sim), rows)
    assert_same_state(sim, fpmd.Simulation.load_checkpoint(full / "checkpoint"))


def test_python_checkpoint_round_trip(tmp_path, config_file):
    sim = fpmd.Simulation.from_file(config_file)
    sim.run(37)
    sim.save_checkpoint(tmp_path / "ck", outputs=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["ck", config_file.name])
    back = fpmd.Simulation.load_checkpoint(tmp_path / "ck")
    assert_same_state(sim, back)
    assert len(back.thermo()["step"]) == 0  # no thermo.csv beside it
    sim.run(23)
    back.run(23)
    assert_same_state(sim, back)
    np.testing.assert_array_equal(history_matrix(back), history_matrix(sim)[-len(back.thermo()["step"]) :])
