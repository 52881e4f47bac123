"""The state through numpy: shapes, round trips, assignment semantics."""

import copy

import numpy as np
import pytest

import fpmd
from sample_configs import CONFIGS


def fresh(name, **kw):
    return fpmd.Simulation.from_toml(CONFIGS[name], **kw)


def test_shapes_and_dtypes(config_name):
    sim = fresh(config_name)
    n, d = len(sim), sim.dimension
    assert sim.n_particles == n
    assert sim.positions.shape == (n, d) and sim.positions.dtype == np.float64
    assert sim.velocities.shape == (n, d)
    assert sim.forces.shape == (n, d)
    assert sim.spins.shape == ((n,) if d == 2 else (n, 3))
    assert sim.torques.shape == sim.spins.shape
    assert sim.types.shape == (n,) and sim.types.dtype == np.int64
    np.testing.assert_array_equal(sim.tags, np.arange(n))
    assert sim.images.shape == (n, d) and not sim.images.any()
    assert sim.box.shape == (d,)
    assert sim.periodic == (True,) * d
    assert np.all((sim.positions >= 0) & (sim.positions < sim.box))
    assert sim.step_count == 0 and sim.time == 0.0


def test_arrays_are_copies_in_tag_order(config_name):
    sim = fresh(config_name)
    sim.run(40)  # particles get re-sorted by cell: storage order != tag order
    x = sim.positions.copy()
    x[:] = 0.0  # changing the copy changes nothing
    assert sim.positions.any()
    # Types are assigned in tag order: the first count[0] tags are type 0.
    t = sim.types
    assert np.all(np.diff(t) >= 0)


def test_state_round_trips_through_numpy(config_name):
    sim = fresh(config_name)
    sim.run(25)
    x, v, w, t = sim.positions, sim.velocities, sim.spins, sim.types
    sim.positions = x
    sim.velocities = v
    sim.spins = w
    sim.types = t
    np.testing.assert_array_equal(sim.positions, x)
    np.testing.assert_array_equal(sim.velocities, v)
    np.testing.assert_array_equal(sim.spins, w)
    np.testing.assert_array_equal(sim.types, t)
    assert sim.step_count == 25
    # Lists and integer arrays are accepted too.
    sim.velocities = v.tolist()
    np.testing.assert_array_equal(sim.velocities, v)


def test_assigning_the_initial_state_reproduces_the_run(config_name):
    """After an assignment, forces are recomputed exactly as at a fresh start: giving
    a step-0 simulation its own state back changes nothing, not a bit."""
    a, b = fresh(config_name), fresh(config_name)
    b.positions = b.positions
    b.velocities = b.velocities
    np.testing.assert_array_equal(a.forces, b.forces)
    np.testing.assert_array_equal(a.torques, b.torques)
    a.run(30)
    b.run(30)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.spins, b.spins)


def test_assigned_positions_are_wrapped_and_unwrapped_positions_kept():
    sim = fresh("dpd_3d")
    x, box = sim.positions, sim.box
    shift = np.zeros_like(x)
    shift[:, 0] = 2 * box[0]
    shift[:, 2] = -box[2]
    sim.positions = x + shift
    np.testing.assert_allclose(sim.positions, x, atol=1e-12)
    np.testing.assert_array_equal(sim.images[:, 0], 2)
    np.testing.assert_array_equal(sim.images[:, 2], -1)
    np.testing.assert_allclose(sim.positions + sim.images * box, x + shift, atol=1e-12)


def test_assignment_changes_the_observables():
    sim = fresh("fpm_2d")
    sim.velocities = np.zeros((len(sim), 2))
    sim.spins = np.zeros(len(sim))
    obs = sim.observables()
    assert obs["temperature"] == 0.0 and obs["spin_temperature"] == 0.0
    assert obs["kinetic_energy"] == 0.0
    assert obs["pressure_dissipative"] == 0.0  # no relative motion: no friction
    sim.run(20)
    assert sim.observables()["temperature"] > 0.1  # the noise heats it


def test_bad_assignments_raise_and_leave_the_state():
    sim = fresh("dpd_3d")
    x = sim.positions
    with pytest.raises(ValueError, match=r"positions: expected an array of shape \(648, 3\)"):
        sim.positions = x[:, :2]
    bad = x.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="particle 5 is not finite"):
        sim.positions = bad
    with pytest.raises(ValueError, match='type "fluid", whose spin is frozen'):
        sim.spins = np.ones((len(sim), 3))
    with pytest.raises(ValueError, match="allowed are 0 to 0"):
        sim.types = np.ones(len(sim), dtype=int)
    with pytest.raises(TypeError, match="integers"):
        sim.types = np.zeros(len(sim)) + 0.5
    with pytest.raises(AttributeError):
        sim.tags = np.arange(len(sim))
    np.testing.assert_array_equal(sim.positions, x)


def test_types_can_change_and_frozen_types_lose_spin():
    mix = CONFIGS["mixture_3d"].replace('inertia = 0.8', 'inertia = "frozen"')
    sim = fpmd.Simulation.from_toml(mix)
    assert sim.type_names == ["solvent", "solute"]
    assert sim.inertias == [0.1, None]
    t = sim.types
    assert (t == 1).sum() == round(0.2 * len(sim))
    w = sim.spins
    assert not w[t == 1].any() and w[t == 0].any()
    t2 = t.copy()
    t2[:10] = 1
    sim.types = t2
    np.testing.assert_array_equal(sim.types, t2)
    assert not sim.spins[:10].any()
    sim.run(10)
    assert not sim.spins[sim.types == 1].any()


def test_copy_is_exact_and_independent(config_name):
    a = fresh(config_name)
    a.run(15)
    b = a.copy()
    c = copy.deepcopy(a)
    a.run(20)
    b.run(20)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.thermo()["temperature"], b.thermo()["temperature"])
    assert c.step_count == 15


def test_threads_do_not_change_results():
    a = fresh("fpm_2d", threads=1)
    b = fresh("fpm_2d", threads=2)
    assert a.threads == 1 and b.threads == 2
    a.run(40)
    b.run(40)
    np.testing.assert_array_equal(a.positions, b.positions)
    with pytest.raises(ValueError, match="threads = 0"):
        fresh("fpm_2d", threads=0)
