"""fpmd's files against the tools that read them: gsd 5.x and MDAnalysis read its GSD
trajectories, and it starts from GSD files written by gsd (as HOOMD writes them) and
from extended XYZ written by ASE. python/ci.sh installs gsd, ase and MDAnalysis; each
test is skipped where its package is missing."""

import math

import numpy as np
import pytest

FLUID = """
version = 1
[system]
dimension = 3
{system}
kT = 1.0
seed = 5
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[types]]
name = "wall"
mass = 2.0
inertia = "frozen"
{wall}
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[[pairs]]
types = ["fluid", "wall"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[[pairs]]
types = ["wall", "wall"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }}
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
{run}
{initial}
"""


def config(system="box = [5.0, 6.0, 7.0]\nnumber_density = 3.0", wall="fraction = 0.3", run="steps = 40",
           initial=""):
    return FLUID.format(system=system, wall=wall, run=run, initial=initial)


def xyz_frames(path):
    """fpmd's extended XYZ frames: (type names, the number columns) for each."""
    lines = path.read_text().splitlines()
    frames, k = [], 0
    while k < len(lines):
        n = int(lines[k])
        rows = [line.split() for line in lines[k + 2 : k + 2 + n]]
        # species (a chemical symbol), the numbers, and last the type name.
        frames.append((np.array([r[-1] for r in rows]), np.array([[float(x) for x in r[1:-1]] for r in rows])))
        k += n + 2
    return frames


def run(cli, tmp_path, name, text, *extra):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(text)
    out = tmp_path / name
    cli("run", cfg, "--output", out, "--force", *extra)
    return out


def first_row(out):
    lines = (out / "thermo.csv").read_text().splitlines()
    return dict(zip(lines[0].split(","), map(float, lines[1].split(","))))


def test_gsd_reads_fpmds_trajectory_as_its_xyz_twin(tmp_path, cli):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    runs = {}
    for fmt in ("gsd", "xyz"):
        text = config(run=f'steps = 40\ntrajectory_every = 20\ntrajectory_format = "{fmt}"')
        runs[fmt] = run(cli, tmp_path, fmt, text)
    with gsd_hoomd.open(runs["gsd"] / "trajectory.gsd") as traj:
        frames = list(traj)
    xyz = xyz_frames(runs["xyz"] / "trajectory.xyz")
    assert len(frames) == len(xyz) == 3
    for k, (f, (species, a)) in enumerate(zip(frames, xyz)):
        assert f.configuration.step == 20 * k
        assert f.configuration.dimensions == 3
        np.testing.assert_array_equal(f.configuration.box, [5, 6, 7, 0, 0, 0])
        assert list(f.particles.types) == ["fluid", "wall"]
        assert (np.array(f.particles.types)[f.particles.typeid] == species).all()
        np.testing.assert_array_equal(np.unique(f.particles.mass), [1.0, 2.0])
        # fpmd's positions in [0, L) are HOOMD's in [-L/2, L/2); float32 throughout.
        half = np.array([2.5, 3.0, 3.5])
        np.testing.assert_allclose(f.particles.position + half, a[:, 1:4], rtol=0, atol=4 * 2**-24 * 7)
        np.testing.assert_allclose(f.particles.velocity, a[:, 4:7], rtol=2**-23, atol=1e-30)
        np.testing.assert_allclose(f.log["particles/spin"], a[:, 7:10], rtol=2**-23, atol=1e-30)
        assert (f.particles.image == 0).all() or k > 0


def test_mdanalysis_opens_fpmds_gsd(tmp_path, cli):
    mda = pytest.importorskip("MDAnalysis")
    out = run(cli, tmp_path, "g", config(run='steps = 40\ntrajectory_every = 20\ntrajectory_format = "gsd"'))
    u = mda.Universe(str(out / "trajectory.gsd"))
    assert u.atoms.n_atoms == 630
    assert len(u.trajectory) == 3
    np.testing.assert_allclose(u.dimensions, [5, 6, 7, 90, 90, 90])
    assert set(u.atoms.types) == {"fluid", "wall"}


def test_a_gsd_file_written_by_gsd_starts_a_run(tmp_path, cli):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    rng = np.random.default_rng(3)
    n, box = 90, np.array([4.0, 5.0, 3.0])
    frame = gsd_hoomd.Frame()
    frame.configuration.box = [*box, 0, 0, 0]
    frame.configuration.step = 7
    frame.particles.N = n
    frame.particles.types = ["wall", "fluid"]
    frame.particles.typeid = np.array([0] * 30 + [1] * 60, dtype=np.uint32)
    frame.particles.mass = np.where(frame.particles.typeid == 0, 2.0, 1.0).astype(np.float32)
    frame.particles.position = ((rng.random((n, 3)) - 0.5) * box).astype(np.float32)
    frame.particles.velocity = rng.normal(size=(n, 3)).astype(np.float32)
    path = tmp_path / "hoomd.gsd"
    with gsd_hoomd.open(path, mode="w") as f:
        f.append(frame)
    # Box, count and per-type counts from the file; spins drawn (none in the file).
    text = config(system="", wall="", run="steps = 0\ntrajectory_every = 1", initial=f'[initial]\nfile = "{path}"')
    out = run(cli, tmp_path, "from-gsd", text)
    species, a = xyz_frames(out / "trajectory.xyz")[0]
    order = np.argsort(a[:, 0])
    species, a = species[order], a[order]
    want = np.array(frame.particles.types)[frame.particles.typeid]
    assert (species == want).all()
    np.testing.assert_allclose(a[:, 1:4], frame.particles.position.astype(float) + box / 2, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a[:, 4:7], frame.particles.velocity.astype(float))
    # Frozen walls have no spin; the fluid's is drawn at kT.
    assert (a[species == "wall", 7:10] == 0).all()
    assert (a[species == "fluid", 7:10] != 0).any()
    config_copy = (out / "config.toml").read_text()
    assert "box = [4.0, 5.0, 3.0]" in config_copy and "particles = 90" in config_copy


def test_an_xyz_file_written_by_ase_starts_a_run(tmp_path, cli):
    ase = pytest.importorskip("ase")
    import ase.io

    rng = np.random.default_rng(4)
    box = np.array([5.0, 5.0, 5.0])
    n = 375
    # ASE names atoms by element: call the types "H" (the fluid) and "He" (the wall).
    atoms = ase.Atoms(["He"] * 100 + ["H"] * 275, positions=rng.random((n, 3)) * box, cell=box, pbc=True)
    velocities = rng.normal(size=(n, 3))
    masses = np.where(np.arange(n) < 100, 2.0, 1.0)
    atoms.set_masses(masses)
    atoms.set_velocities(velocities)
    path = tmp_path / "ase.xyz"
    ase.io.write(path, atoms, format="extxyz")
    text = config(system="", wall="", run="steps = 0\ntrajectory_every = 1", initial=f'[initial]\nfile = "{path}"')
    text = text.replace('name = "fluid"', 'name = "H"').replace('name = "wall"', 'name = "He"')
    text = text.replace('"fluid"', '"H"').replace('"wall"', '"He"')
    out = run(cli, tmp_path, "from-ase", text)
    species, a = xyz_frames(out / "trajectory.xyz")[0]
    assert (species == np.array(atoms.get_chemical_symbols())).all()
    # The file's numbers (ASE writes 8 decimals), as ASE reads them back.
    back = ase.io.read(path)
    np.testing.assert_array_equal(a[:, 1:4], back.get_positions())
    # ASE stores momenta and masses; fpmd divides one by the other, as ASE does.
    np.testing.assert_allclose(a[:, 4:7], back.get_velocities(), rtol=1e-15, atol=0)
    row = first_row(out)
    assert math.isfinite(row["potential_energy"])


def test_python_starts_from_a_file_sets_a_state_and_writes_gsd_and_data(tmp_path):
    fpmd = pytest.importorskip("fpmd")
    sim = fpmd.Simulation.from_toml(config(run="steps = 10"))
    n = len(sim)
    rng = np.random.default_rng(1)
    # A whole state from numpy arrays, before the first step.
    sim.positions = rng.random((n, 3)) * np.array([5.0, 6.0, 7.0])
    sim.velocities = rng.normal(size=(n, 3))
    sim.types = np.where(np.arange(n) % 3 == 0, 1, 0).astype(np.uint32)
    spins = rng.normal(size=(n, 3))
    spins[sim.types == 1] = 0.0
    sim.spins = spins
    data, gsd_path = tmp_path / "state.data", tmp_path / "state.gsd"
    sim.write_data(data)
    sim.write_gsd(gsd_path)
    # Both start a simulation in the same state (the data file exactly, GSD to float32).
    text = config(system="", wall="", run="steps = 10")
    again = fpmd.Simulation.from_toml(text, initial=data)
    np.testing.assert_array_equal(again.positions, sim.positions)
    np.testing.assert_array_equal(again.velocities, sim.velocities)
    np.testing.assert_array_equal(again.spins, sim.spins)
    np.testing.assert_array_equal(again.types, sim.types)
    from_gsd = fpmd.Simulation.from_toml(text, initial=gsd_path, frame=0)
    np.testing.assert_allclose(from_gsd.positions, sim.positions, rtol=0, atol=1e-6)
    np.testing.assert_allclose(from_gsd.velocities, sim.velocities, rtol=2**-23)
    with pytest.raises(ValueError, match="frame applies with initial"):
        fpmd.Simulation.from_toml(config(), frame=0)


def test_ase_reads_fpmds_trajectory(tmp_path, cli):
    ase = pytest.importorskip("ase")
    import ase.io

    text = config(run="steps = 40\ntrajectory_every = 20")
    out = run(cli, tmp_path, "for-ase", text)
    frames = ase.io.read(out / "trajectory.xyz", index=":")
    xyz = xyz_frames(out / "trajectory.xyz")
    assert len(frames) == len(xyz) == 3
    for atoms, (names, a) in zip(frames, xyz):
        # The species are chemical symbols, one per type; the names are kept beside them.
        assert sorted(set(atoms.get_chemical_symbols())) == ["H", "He"]
        assert (atoms.arrays["type_name"] == names).all()
        assert ((atoms.arrays["type_name"] == "fluid") == (np.array(atoms.get_chemical_symbols()) == "H")).all()
        np.testing.assert_array_equal(atoms.get_positions(), a[:, 1:4])
        np.testing.assert_array_equal(atoms.arrays["velo"], a[:, 4:7])
        # The image counters unwrap the positions: x + image L.
        np.testing.assert_array_equal(atoms.arrays["image"], a[:, 10:13].astype(int))
        np.testing.assert_array_equal(atoms.cell.lengths(), [5.0, 6.0, 7.0])
