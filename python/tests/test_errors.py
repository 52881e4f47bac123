"""Bad input and failed runs raise the documented exceptions, with the command's
messages: ValueError (configuration, checkpoint), RuntimeError (blow-up), OSError
(files)."""

import numpy as np
import pytest

import fpmd
from sample_configs import CONFIGS, write_config

DPD = CONFIGS["dpd_3d"]

# (name, broken configuration): each is refused by `fpmd run` with exit code 2.
BAD = {
    "unknown_key": DPD.replace("kT = 1.0", "kT = 1.0\ntemperature = 2.0"),
    "negative_gamma": DPD.replace("gamma_par = 4.5", "gamma_par = -4.5"),
    "long_cutoff": DPD.replace("cutoff = 1.0", "cutoff = 3.5"),
    "wrong_type": DPD.replace("gamma_par = 4.5", 'gamma_par = "4.5"'),
    "bad_kind": DPD.replace('kind = "dpd-vv"', 'kind = "verlet"'),
    "missing_pair": DPD.replace('types = ["fluid", "fluid"]', 'types = ["fluid", "water"]'),
    "not_toml": DPD.replace("[run]", "[run"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_configuration_raises_value_error_with_the_cli_message(tmp_path, cli, name):
    path = write_config(tmp_path, f"{name}.toml", BAD[name])
    p = cli("run", path, "--output", tmp_path / "out", check=False)
    assert p.returncode == 2
    cli_message = p.stderr.strip()
    assert cli_message.startswith("error: ")
    with pytest.raises(ValueError) as e:
        fpmd.Simulation.from_file(path)
    assert "error: " + str(e.value) == cli_message
    # From text the message is the same, without the file name in front.
    with pytest.raises(ValueError) as e2:
        fpmd.Simulation.from_toml(BAD[name])
    assert str(e.value) == f"{path}: {e2.value}"


def test_dict_errors_name_the_key():
    pytest.importorskip("tomllib")
    import tomllib

    d = tomllib.loads(BAD["negative_gamma"])
    with pytest.raises(ValueError) as e:
        fpmd.Simulation.from_dict(d)
    with pytest.raises(ValueError) as e2:
        fpmd.Simulation.from_toml(BAD["negative_gamma"])
    assert str(e.value) == str(e2.value)
    assert "pairs[0] (fluid, fluid).dissipation.gamma_par = -4.5: must be a finite number ≥ 0" in str(e.value)
    d = tomllib.loads(DPD)
    d["system"]["kT"] = None
    with pytest.raises(ValueError, match="system.kT = None: TOML has no null"):
        fpmd.Simulation.from_dict(d)
    d["system"]["kT"] = object()
    with pytest.raises(ValueError, match="system.kT = <object"):
        fpmd.Simulation.from_dict(d)
    d["system"]["kT"] = "hot"
    with pytest.raises(ValueError, match="system.kT"):
        fpmd.Simulation.from_dict(d)
    with pytest.raises(TypeError):
        fpmd.Simulation.from_dict([1, 2])


def test_dict_accepts_numpy_values():
    pytest.importorskip("tomllib")
    import tomllib

    d = tomllib.loads(DPD)
    d["system"]["box"] = np.array([6.0, 6.0, 6.0])
    d["system"]["seed"] = np.int64(1)
    d["run"]["steps"] = np.uint32(200)
    a = fpmd.Simulation.from_dict(d)
    b = fpmd.Simulation.from_toml(DPD)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_seed_override_is_validated_like_the_cli(tmp_path, cli):
    path = write_config(tmp_path, "dpd.toml", DPD)
    p = cli("run", path, "--output", tmp_path / "out", "--seed", 2**56, check=False)
    assert p.returncode == 2
    with pytest.raises(ValueError) as e:
        fpmd.Simulation.from_file(path, seed=2**56)
    assert "error: " + str(e.value) == p.stderr.strip()


def test_missing_file_raises_os_error_with_the_cli_message(tmp_path, cli):
    path = tmp_path / "nothing.toml"
    p = cli("run", path, "--output", tmp_path / "out", check=False)
    with pytest.raises(FileNotFoundError) as e:
        fpmd.Simulation.from_file(path)
    assert isinstance(e.value, OSError)
    assert "error: " + str(e.value) == p.stderr.strip()
    with pytest.raises(FileNotFoundError, match="cannot read the checkpoint"):
        fpmd.Simulation.load_checkpoint(tmp_path / "no-checkpoint")


def test_bad_checkpoints_raise_value_error_with_the_cli_message(tmp_path, cli):
    garbage = tmp_path / "garbage"
    garbage.write_bytes(b"this is not a checkpoint at all, but long enough")
    p = cli("run", "--resume", garbage, check=False)
    assert p.returncode == 2
    with pytest.raises(ValueError) as e:
        fpmd.Simulation.load_checkpoint(garbage)
    assert "error: " + str(e.value) == p.stderr.strip()
    # A damaged byte in a real checkpoint.
    sim = fpmd.Simulation.from_toml(DPD)
    good = tmp_path / "ck"
    sim.save_checkpoint(good, outputs=False)
    data = bytearray(good.read_bytes())
    data[len(data) // 2] ^= 0xFF
    damaged = tmp_path / "damaged"
    damaged.write_bytes(bytes(data))
    p = cli("run", "--resume", damaged, check=False)
    with pytest.raises(ValueError, match="checksum") as e:
        fpmd.Simulation.load_checkpoint(damaged)
    assert "error: " + str(e.value) == p.stderr.strip()


def test_save_checkpoint_into_a_missing_folder_raises_os_error(tmp_path):
    sim = fpmd.Simulation.from_toml(DPD)
    with pytest.raises(FileNotFoundError):
        sim.save_checkpoint(tmp_path / "no" / "such" / "folder" / "checkpoint")


BLOWUP = DPD.replace("timestep = 0.04", "timestep = 0.9").replace("a = 25.0", "a = 250.0")


def test_blow_up_raises_runtime_error_with_the_cli_message(tmp_path, cli):
    path = write_config(tmp_path, "blowup.toml", BLOWUP)
    p = cli("run", path, "--output", tmp_path / "out", check=False)
    assert p.returncode == 1
    sim = fpmd.Simulation.from_file(path)
    with pytest.raises(RuntimeError) as e:
        sim.run()
    message = str(e.value)
    assert message.startswith("the simulation blew up at step ")
    assert p.stderr.strip() == f"error: {message}. The last good checkpoint is {tmp_path / 'out' / 'checkpoint'} (it was not overwritten)."
    # The state of the failure stays readable; the simulation refuses to go on ...
    step = sim.step_count
    assert 0 <= step < 200
    with pytest.raises(RuntimeError, match="cannot go on"):
        sim.run(1)
    # ... until it is given a new state.
    ok = fpmd.Simulation.from_toml(BLOWUP)
    sim.positions = ok.positions
    sim.velocities = ok.velocities
    assert sim.step_count == step


def test_bad_arguments():
    sim = fpmd.Simulation.from_toml(DPD)
    with pytest.raises(ValueError, match="steps = -1"):
        sim.run(-1)
    with pytest.raises(ValueError, match="every = 0"):
        sim.run(10, callback=lambda s: None, every=0)
    with pytest.raises(ValueError, match="samples = 0"):
        sim.resolved_model(samples=0)
    with pytest.raises(TypeError):
        fpmd.Simulation()
