"""Rigid bodies from Python: their state as numpy arrays, kept by a checkpoint."""

import numpy as np

import fpmd

COLLOID = """version = 1
[system]
dimension = 3
box = [8.0, 8.0, 8.0]
number_density = 3.0
kT = 1.0
seed = 5
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[types]]
name = "colloid"
mass = 1.0
inertia = 0.1
count = 0
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[[pairs]]
types = ["fluid", "colloid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[[pairs]]
types = ["colloid", "colloid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[[bodies]]
type = "colloid"
radius = 1.5
center = [4.0, 4.0, 4.0]
velocity = [0.5, 0.0, 0.0]
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 100
"""


def test_the_bodies_state_comes_as_arrays():
    sim = fpmd.Simulation.from_toml(COLLOID)
    b = sim.bodies()
    assert b["position"].shape == (1, 3)
    assert b["orientation"].shape == (1, 4)
    np.testing.assert_allclose(b["position"][0], [4.0, 4.0, 4.0], atol=1e-12)
    np.testing.assert_allclose(b["velocity"][0], [0.5, 0.0, 0.0])
    np.testing.assert_allclose(np.sum(b["orientation"][0] ** 2), 1.0)
    # About n V constituents of mass 1, cut from an equilibrated block of the fluid.
    assert abs(b["mass"][0] - 3.0 * 4 / 3 * np.pi * 1.5**3) < 15
    assert not b["fixed"][0]
    sim.run(50)
    after = sim.bodies()
    assert after["position"][0, 0] > 4.0
    # The momentum of fluid and body together is kept.
    total = sim.velocities.sum(axis=0) + after["mass"][0] * after["velocity"][0]
    np.testing.assert_allclose(total, [0.5 * b["mass"][0], 0.0, 0.0], atol=1e-9)


def test_a_checkpoint_keeps_the_bodies(tmp_path):
    sim = fpmd.Simulation.from_toml(COLLOID)
    sim.run(30)
    sim.save_checkpoint(tmp_path / "c.ckpt", outputs=False)
    sim.run(30)
    again = fpmd.Simulation.load_checkpoint(tmp_path / "c.ckpt")
    again.run(30)
    for key in ("position", "orientation", "velocity", "angular_momentum"):
        assert np.array_equal(sim.bodies()[key], again.bodies()[key]), key


def test_no_bodies_is_none():
    text = COLLOID.split("[[bodies]]")[0] + "[integrator]" + COLLOID.split("[integrator]")[1]
    assert fpmd.Simulation.from_toml(text).bodies() is None


def test_gsd_reads_the_bodies_of_a_written_frame(tmp_path):
    gsd_hoomd = __import__("pytest").importorskip("gsd.hoomd")
    sim = fpmd.Simulation.from_toml(COLLOID)
    sim.run(20)
    sim.write_gsd(tmp_path / "c.gsd")
    b = sim.bodies()
    with gsd_hoomd.open(tmp_path / "c.gsd") as t:
        f = t[0]
        # The fluid alone is particles; the body is logged, in the HOOMD box's frame.
        assert f.particles.N == len(sim.positions)
        np.testing.assert_array_equal(f.log["bodies/position"], b["position"] - 4.0)
        np.testing.assert_array_equal(f.log["bodies/orientation"], b["orientation"])
        np.testing.assert_array_equal(f.log["bodies/velocity"], b["velocity"])
        assert f.log["bodies/angular_velocity"].shape == (1, 3)
        assert f.log["bodies/force"].shape == (1, 3) and f.log["bodies/torque"].shape == (1, 3)
