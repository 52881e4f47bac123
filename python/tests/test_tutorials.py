"""The tutorials in docs/tutorials run as written: their ```sh blocks with bash (the
`fpmd` command on the PATH) and their ```python blocks in one namespace per tutorial,
in order, in a fresh folder that holds the repository's examples. Their own asserts
check the numbers they quote."""

import os
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TUTORIALS = sorted((REPO / "docs" / "tutorials").glob("*.md"))
BLOCK = re.compile(r"^```(sh|python)\n(.*?)^```$", re.S | re.M)


def blocks(path):
    return BLOCK.findall(path.read_text())


def test_there_are_tutorials():
    assert len(TUTORIALS) >= 3
    for t in TUTORIALS:
        assert blocks(t), f"{t.name} has no block to run"


@pytest.mark.parametrize("path", TUTORIALS, ids=[t.stem for t in TUTORIALS])
def test_tutorial_runs_as_written(path, tmp_path, fpmd_bin, monkeypatch):
    pytest.importorskip("matplotlib").use("Agg")
    (tmp_path / "examples").symlink_to(REPO / "examples")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "fpmd").symlink_to(fpmd_bin)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__tutorial__"}
    for k, (language, code) in enumerate(blocks(path)):
        if language == "sh":
            p = subprocess.run(["bash", "-euo", "pipefail", "-c", code], cwd=tmp_path, env=env,
                               capture_output=True, text=True)
            assert p.returncode == 0, f"{path.name}, block {k + 1}:\n{code}\n{p.stdout}\n{p.stderr}"
        else:
            exec(compile(code, f"{path.name} block {k + 1}", "exec"), namespace)
