"""Repository hygiene: CI runs the README's command, the code is ruff clean, data ships."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import REPO


def _readme_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    return re.findall(r"```sh\n(.+?)\n```", text)


def test_ci_runs_the_readme_test_command():
    commands = _readme_commands()
    assert len(commands) == 2, "README's set-up is two commands"
    assert "pytest" in commands[1] and "[test]" in commands[1]
    ci_lines = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()]
    assert commands[1] in ci_lines


def test_ci_comments_name_tests_that_exist():
    """.ci/run's comments point at the test that keeps it in step: that file and test exist."""
    named = re.findall(r"(tests/\w+\.py)(?:::(\w+))?", (REPO / ".ci" / "run").read_text())
    assert named
    for path, test in named:
        assert (REPO / path).is_file(), path
        assert not test or f"\ndef {test}(" in (REPO / path).read_text(), (path, test)


def test_ruff_clean():
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff is not installed")
    res = subprocess.run([ruff, "check", str(REPO)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_wheel_ships_robot_data(tmp_path):
    """A non-editable install finds the robot files too: they are package data."""
    res = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path),
         str(REPO)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    (wheel,) = tmp_path.glob("hmpc-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"robots/humanoid32.xml", "robots/humanoid32.robot.yaml", "hmpc/cli.py", "hmpc/solvers/ddp.py",
            "hmpc/mpc/wb.py", "codegen/ddp.c", "choreography/dance.yaml", "formulations/whole_body.py"} <= names
