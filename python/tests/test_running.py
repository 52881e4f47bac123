"""Running: callbacks, iteration, the thermo history, the GIL and Ctrl-C."""

import _thread
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import fpmd
from sample_configs import CONFIGS

# Long enough to interrupt: 3D DPD, 6000 particles.
BIG = CONFIGS["dpd_3d"].replace("box = [6.0, 6.0, 6.0]", "box = [12.6, 12.6, 12.6]").replace(
    "steps = 200", "steps = 100000"
)


def test_run_advances_and_records_thermo_every_thermo_every():
    sim = fpmd.Simulation.from_toml(CONFIGS["fpm_2d"])
    sim.run(25)
    assert sim.step_count == 25
    sim.step()
    assert sim.step_count == 26
    sim.run()  # to run.steps = 200
    assert sim.step_count == 200
    sim.run()
    assert sim.step_count == 200
    t = sim.thermo()
    assert list(t) == sim.thermo_columns == fpmd.thermo_columns(2)
    np.testing.assert_array_equal(t["step"], np.arange(0, 201, 10))
    assert t["step"].dtype == np.int64
    np.testing.assert_allclose(t["time"], t["step"] * 0.01, rtol=1e-12)
    assert 0.8 < t["temperature"][-5:].mean() < 1.3
    # The last row is the current state.
    obs = sim.observables()
    assert obs["step"] == 200
    assert [obs[c] for c in sim.thermo_columns[1:]] == [t[c][-1] for c in sim.thermo_columns[1:]]
    sim.clear_thermo()
    assert len(sim.thermo()["step"]) == 0


def test_thermo_as_frame():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    sim.run(30)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="needs pandas"):
            sim.thermo(as_frame=True)
        return
    df = sim.thermo(as_frame=True)
    assert list(df.columns) == sim.thermo_columns
    assert len(df) == 4
    np.testing.assert_array_equal(df["pressure"].to_numpy(), sim.thermo()["pressure"])


def test_observables_after_a_checkpoint_load_have_no_pair_pressure_until_a_step(tmp_path):
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    sim.run(7)
    sim.save_checkpoint(tmp_path / "ck")
    back = fpmd.Simulation.load_checkpoint(tmp_path / "ck")
    obs = back.observables()
    assert np.isnan(obs["pressure"]) and np.isnan(obs["potential_energy"])
    assert obs["temperature"] == sim.observables()["temperature"]
    assert obs["pressure_kinetic"] == sim.observables()["pressure_kinetic"]
    # The folder is a run folder: the history came back from its thermo.csv.
    np.testing.assert_array_equal(back.thermo()["step"], [0])
    back.step()
    assert not np.isnan(back.observables()["pressure"])


def test_callback_every_n_steps_and_early_stop():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    seen = []
    sim.run(100, callback=lambda s: seen.append((s.step_count, s.observables()["temperature"])), every=20)
    assert [s for s, _ in seen] == [20, 40, 60, 80, 100]
    assert all(np.isfinite(t) for _, t in seen)

    def stop_at_130(s):
        return s.step_count < 130

    sim.run(100, callback=stop_at_130, every=10)
    assert sim.step_count == 130

    def fail(s):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        sim.run(50, callback=fail, every=5)
    assert sim.step_count == 135
    sim.run(5)
    assert sim.step_count == 140


def test_callback_may_read_and_change_the_state():
    sim = fpmd.Simulation.from_toml(CONFIGS["fpm_2d"])

    def cool(s):
        s.velocities = 0.5 * s.velocities

    sim.run(40, callback=cool, every=10)
    assert sim.step_count == 40


def test_iterate():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    steps = [s.step_count for s in sim.iterate(100, every=30)]
    assert steps == [30, 60, 90, 100]
    it = sim.iterate(every=50)  # to run.steps = 200
    assert it.remaining == 100
    assert [s.step_count for s in it] == [150, 200]
    other = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    other.run(200)
    np.testing.assert_array_equal(sim.positions, other.positions)


def test_the_gil_is_released_during_a_run():
    sim = fpmd.Simulation.from_toml(BIG)
    t0 = time.perf_counter()
    sim.run(3)
    steps = max(10, int(3 * 1.0 / (time.perf_counter() - t0)))  # one run() of about a second
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.05)
        t0 = time.perf_counter()
        n0 = len(ticks)
        sim.run(steps)
        t1 = time.perf_counter()
        n1 = len(ticks)
    finally:
        stop.set()
        t.join()
    during = [x for x in ticks[n0:n1] if t0 <= x <= t1]
    # Had the run held the GIL, the other thread could not have run at all until its
    # end; it ran all along, with no gap longer than a fraction of the run.
    gaps = np.diff([t0, *during, t1])
    assert len(during) >= 5, (len(during), t1 - t0)
    assert gaps.max() < 0.5 * (t1 - t0), (gaps.max(), t1 - t0)


def interrupt_during_run(send):
    sim = fpmd.Simulation.from_toml(BIG)
    timer = threading.Timer(0.5, send)
    timer.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run(100000)
    finally:
        timer.cancel()
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0, "stopped soon after the signal"
    step = sim.step_count
    assert 0 < step < 100000
    # Consistent between steps: the history holds every thermo row up to now, the
    # state is finite, and the simulation goes on exactly.
    np.testing.assert_array_equal(sim.thermo()["step"], np.arange(0, step + 1, 10))
    assert np.isfinite(sim.positions).all()
    assert sim.observables()["step"] == step
    sim.run(3)
    assert sim.step_count == step + 3
    assert np.isfinite(sim.observables()["pressure"])
    reference = fpmd.Simulation.from_toml(BIG)
    reference.run(step + 3)
    np.testing.assert_array_equal(sim.positions, reference.positions)
    np.testing.assert_array_equal(sim.velocities, reference.velocities)


def test_ctrl_c_interrupt_main_stops_the_run_cleanly():
    interrupt_during_run(_thread.interrupt_main)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigint_stops_the_run_cleanly():
    interrupt_during_run(lambda: os.kill(os.getpid(), signal.SIGINT))


def test_resolved_model_of_groot_warren_dpd():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    m = sim.resolved_model(samples=50)
    assert list(m) == [("fluid", "fluid")]
    p = m["fluid", "fluid"]
    r = p["r"]
    assert r.shape == (50,)
    np.testing.assert_allclose(r, (np.arange(50) + 0.5) / 50)
    np.testing.assert_allclose(p["force"], 25.0 * (1 - r))  # F = a (1 - r/rc)
    np.testing.assert_allclose(p["potential"], 25.0 * (1 - r) ** 2 / 2)  # V = a rc (1 - r/rc)^2 / 2
    np.testing.assert_allclose(p["friction_par"], 4.5 * (1 - r) ** 2)
    np.testing.assert_array_equal(p["friction_perp"], 0.0)
    np.testing.assert_allclose(p["t_par"], p["friction_par"] / p["mass"])
    np.testing.assert_allclose(p["sigma_par"], np.sqrt(2 * 1.0 * p["friction_par"]))
    assert p["form"] == "friction" and p["cutoff"] == 1.0 and p["noise_consistent"]
    lim = sim.timestep_limits()
    assert lim["limit"] == min(lim["conservative"], lim["friction"]) > 0.04


def test_smoothed_lucy_model_has_negative_t_par_near_the_origin():
    text = CONFIGS["fpm_2d"].replace(
        'dissipation = { kind = "noise", sigma = 3.0, a_tilde = { amplitude = 1.0, s = 1.0 }, '
        'b_tilde = { amplitude = 1.0, s = 1.0 }, c_tilde = { amplitude = 0.5, s = 1.0 } }',
        'dissipation = { kind = "smoothed", eta = 1.0 }',
    ).replace("kT = 1.0", "kT = 0.0")
    sim = fpmd.Simulation.from_toml(text)
    p = sim.resolved_model(200)["fluid", "fluid"]
    assert not p["noise_consistent"]
    assert (p["t_par"][p["r"] < 0.3] < 0).any() or (p["t_perp"][p["r"] < 0.3] < 0).any()


def test_read_thermo_and_config(tmp_path):
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    sim.run(20)
    sim.save_checkpoint(tmp_path / "checkpoint")
    t = fpmd.read_thermo(tmp_path / "thermo.csv")
    for c in sim.thermo_columns:
        np.testing.assert_array_equal(t[c], sim.thermo()[c])
    assert (tmp_path / "config.toml").read_text() == sim.config_toml
    assert sim.config["system"]["box"] == [6.0, 6.0, 6.0]
    assert sim.config["pairs"][0]["conservative"] == {"kind": "dpd", "a": 25.0}
    assert repr(sim).startswith("<fpmd.Simulation 3D, 648 particles, step 20")


def test_example_script_runs(tmp_path):
    import importlib.util
    import subprocess

    script = Path(__file__).resolve().parents[1] / "examples" / "fpm_fluid.py"
    plot = importlib.util.find_spec("matplotlib") is not None
    cmd = [sys.executable, str(script), "--equilibration", "20", "--steps", "40", "--samples", "2", "--out", str(tmp_path)]
    p = subprocess.run(cmd + ([] if plot else ["--no-plot"]), capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "g(r) peaks at r = " in p.stdout
    r, g = np.loadtxt(tmp_path / "fpm_fluid_gr.csv", delimiter=",", skiprows=1).T
    assert np.all(np.isfinite(g)) and g.max() > 0.5
    assert (tmp_path / "fpm_fluid.png").exists() == plot
