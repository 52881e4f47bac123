"""Shared fixtures: small configurations and the `fpmd` command-line binary.

The command is found from the environment variable FPMD_BIN (python/ci.sh sets it to
a private copy of `target/release/fpmd`), else at <repo>/target/release/fpmd; tests
that need it are skipped when neither exists (FPMD_BIN set to a missing file is an
error).
"""

import os
import subprocess
from pathlib import Path

import pytest

from sample_configs import CONFIGS

REPO = Path(__file__).resolve().parents[2]

@pytest.fixture(params=sorted(CONFIGS))
def config_name(request):
    return request.param


@pytest.fixture
def config_file(tmp_path, config_name):
    path = tmp_path / f"{config_name}.toml"
    path.write_text(CONFIGS[config_name])
    return path


@pytest.fixture(scope="session")
def fpmd_bin():
    env = os.environ.get("FPMD_BIN")
    if env:
        path = Path(env)
        if not path.is_file():
            raise RuntimeError(f"FPMD_BIN={env} is not a file")
        return path
    path = REPO / "target" / "release" / "fpmd"
    if not path.is_file():
        pytest.skip("the fpmd command is not built (cargo build --release -p fpmd, or set FPMD_BIN)")
    return path


@pytest.fixture
def cli(fpmd_bin):
    """Run the fpmd command; returns the CompletedProcess (text, captured)."""

    def run(*args, check=True):
        p = subprocess.run([str(fpmd_bin), *map(str, args)], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"fpmd {' '.join(map(str, args))} failed ({p.returncode}): {p.stderr}")
        return p

    return run
