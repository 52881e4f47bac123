"""Bonds and angles through numpy: `Simulation.bonds()` and `Simulation.angles()`."""

import numpy as np
import pytest

import fpmd
from sample_configs import CONFIGS

# 4 chains of 6 beads (tags 40..63 after 40 solvent particles), springs and an angle
# at every inner bead.
CHAINS = """
version = 1
[system]
dimension = 3
box = [4.0, 4.0, 4.0]
particles = 64
kT = 1.0
seed = 11
[[types]]
name = "solvent"
mass = 1.0
inertia = "frozen"
[[types]]
name = "bead"
mass = 1.0
inertia = "frozen"
count = 24
[[pairs]]
types = ["solvent", "solvent"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5 }
[[pairs]]
types = ["solvent", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5 }
[[pairs]]
types = ["bead", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5 }
[[bond_types]]
name = "spring"
style = "harmonic"
k = 4.0
[[angle_types]]
name = "bend"
style = "cosine"
k = 3.0
theta0 = 160.0
[[chains]]
count = 4
length = 6
type = "bead"
angle_type = "bend"
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 20
"""


def test_bonds_and_angles_are_arrays_by_tag():
    sim = fpmd.Simulation.from_toml(CHAINS)
    bonds, angles = sim.bonds(), sim.angles()
    assert bonds["tags"].shape == (20, 2) and bonds["tags"].dtype == np.int64
    assert bonds["types"].shape == (20,) and bonds["types"].dtype == np.int64
    assert bonds["type_names"] == ["spring"]
    assert angles["tags"].shape == (16, 3) and angles["types"].shape == (16,)
    assert angles["type_names"] == ["bend"]
    np.testing.assert_array_equal(bonds["tags"][:5], [[40 + k, 41 + k] for k in range(5)])
    np.testing.assert_array_equal(angles["tags"][:4], [[40 + k, 41 + k, 42 + k] for k in range(4)])
    np.testing.assert_array_equal(angles["tags"][4], [46, 47, 48])
    assert not bonds["types"].any() and not angles["types"].any()
    # Read-only copies, as the particle arrays are.
    with pytest.raises(ValueError):
        bonds["tags"][0, 0] = 1
    # The topology is kept by tag: the sort by cell does not change it.
    sim.run(20)
    np.testing.assert_array_equal(sim.bonds()["tags"], bonds["tags"])
    np.testing.assert_array_equal(sim.angles()["tags"], angles["tags"])


def test_a_run_without_bonds_has_empty_arrays():
    sim = fpmd.Simulation.from_toml(CONFIGS["dpd_3d"])
    assert sim.bonds()["tags"].shape == (0, 2)
    assert sim.angles()["tags"].shape == (0, 3)
    assert sim.bonds()["types"].shape == (0,)
    assert sim.angles()["type_names"] == []


def test_the_checkpoint_keeps_the_topology(tmp_path):
    sim = fpmd.Simulation.from_toml(CHAINS)
    sim.run(10)
    sim.save_checkpoint(tmp_path / "checkpoint", outputs=False)
    back = fpmd.Simulation.load_checkpoint(tmp_path / "checkpoint")
    for name in ["tags", "types"]:
        np.testing.assert_array_equal(back.bonds()[name], sim.bonds()[name])
        np.testing.assert_array_equal(back.angles()[name], sim.angles()[name])
    sim.run(10)
    back.run(10)
    np.testing.assert_array_equal(back.positions, sim.positions)


def test_angles_are_read_from_a_gsd_frame(tmp_path):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    frame = gsd_hoomd.Frame()
    frame.configuration.box = [4.0, 4.0, 4.0, 0.0, 0.0, 0.0]
    frame.particles.N = 4
    frame.particles.types = ["bead"]
    frame.particles.typeid = [0, 0, 0, 0]
    frame.particles.position = [[-1.0, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.3, 0.0], [0.5, 0.3, 0.2]]
    frame.bonds.N = 3
    frame.bonds.types = ["spring"]
    frame.bonds.typeid = [0, 0, 0]
    frame.bonds.group = [[0, 1], [1, 2], [2, 3]]
    frame.angles.N = 2
    frame.angles.types = ["bend"]
    frame.angles.typeid = [0, 0]
    frame.angles.group = [[0, 1, 2], [1, 2, 3]]
    with gsd_hoomd.open(tmp_path / "chain.gsd", "w") as f:
        f.append(frame)
    text = f"""
version = 1
[system]
dimension = 3
kT = 1.0
seed = 2
[[types]]
name = "bead"
mass = 1.0
inertia = "frozen"
[[pairs]]
types = ["bead", "bead"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5 }}
[[bond_types]]
name = "spring"
style = "harmonic"
k = 4.0
[[angle_types]]
name = "bend"
style = "harmonic"
k = 5.0
theta0 = 120.0
[initial]
file = "{tmp_path / 'chain.gsd'}"
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 10
"""
    sim = fpmd.Simulation.from_toml(text)
    np.testing.assert_array_equal(sim.angles()["tags"], [[0, 1, 2], [1, 2, 3]])
    np.testing.assert_array_equal(sim.bonds()["tags"], [[0, 1], [1, 2], [2, 3]])
    sim.run(10)
    # fpmd's own GSD keeps the topology, with the types' names.
    sim.write_gsd(tmp_path / "back.gsd")
    with gsd_hoomd.open(tmp_path / "back.gsd") as t:
        f = t[0]
        assert f.bonds.N == 3 and f.bonds.types == ["spring"]
        np.testing.assert_array_equal(f.bonds.group, [[0, 1], [1, 2], [2, 3]])
        assert f.angles.N == 2 and f.angles.types == ["bend"]
        np.testing.assert_array_equal(f.angles.group, [[0, 1, 2], [1, 2, 3]])
