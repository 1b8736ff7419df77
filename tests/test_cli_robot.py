"""`hmpc robot ...` as a user runs it."""

from __future__ import annotations

import pytest
from cli import assert_bad_input, hmpc, hmpc_process


def test_robot_info_json():
    info = hmpc("robot", "info", "--json").json
    assert info["name"] == "humanoid32" and info["n_dof"] == 32
    assert info["mass"] == pytest.approx(57.32, abs=1e-9)
    assert info["mass_ratio"]["arm"] == pytest.approx(0.1378, abs=1e-3)
    assert info["mass_ratio"]["leg"] == pytest.approx(0.1432, abs=1e-3)
    assert info["feet"] == ["l_sole", "r_sole"]


def test_robot_info_text_by_mjcf_path(robot):
    res = hmpc("robot", "info", robot.mjcf_path)
    assert res.code == 0 and "57.320 kg" in res.stdout


def test_robot_check_json():
    res = hmpc("robot", "check", "--json", "--samples", "25")
    assert res.code == 0, res.stderr
    report = res.json
    assert report["samples"] == 25 and report["passed"]
    for key in ("com", "foot_pose", "centroidal_momentum", "composite_inertia"):
        assert report["max_err"][key] <= 1e-8


def test_robot_check_fails_loudly_on_impossible_tolerance():
    res = hmpc("robot", "check", "--samples", "2", "--tol", "0")
    assert res.code == 1 and "FAIL" in res.stdout


@pytest.mark.parametrize("args, fragments", [
    (("robot", "info", "no_such_robot"), ("unknown robot",)),
    (("robot", "info", "/nonexistent/bot.xml"), ("/nonexistent/bot.xml", "no such MJCF file")),
    (("robot", "check", "--samples", "0"), ("--samples",)),
])
def test_robot_bad_input(args, fragments):
    assert_bad_input(hmpc(*args), *fragments)


def _leaf_commands(parser=None, prefix=()) -> list[tuple[str, ...]]:
    """Every runnable command of the parser, as argument tuples (e.g. ("bench", "mpc"))."""
    import argparse

    from hmpc.cli import build_parser

    parser = parser or build_parser()
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [prefix]
    return [leaf for name, p in subs[0].choices.items() for leaf in _leaf_commands(p, prefix + (name,))]


def test_every_command_has_help_with_example():
    leaves = _leaf_commands()
    assert {("dance",), ("plot",), ("bench", "solvers"), ("bench", "mpc"), ("codegen",)} <= set(leaves)
    for args in leaves:
        res = hmpc(*args, "--help")
        assert res.code == 0 and "example:" in res.stdout and "hmpc " + " ".join(args) in res.stdout, args


def test_import_body_then_use_the_mjcf_as_robot(tmp_path):
    from conftest import reference_file

    body = reference_file("choreonoid", "sample_robot1.body")
    res = hmpc("robot", "import-body", body, "-o", tmp_path / "sample.xml", "--json")
    assert res.code == 0, res.stderr
    info = res.json
    assert info["n_dof"] == 32 and info["mass"] == pytest.approx(57.32, abs=1e-9)
    assert any("mesh" in n for n in info["notes"])
    again = hmpc("robot", "info", tmp_path / "sample.xml", "--json").json
    assert again["n_dof"] == 32 and again["mass_ratio"]["arm"] == pytest.approx(7.9 / 57.32)


def test_import_body_bad_input(tmp_path):
    bad = tmp_path / "bad.body"
    bad.write_text("format: ChoreonoidBody\nformat_version: 2.0\nlinks: [ {name: A, mass: -1")
    assert_bad_input(hmpc("robot", "import-body", bad, "-o", tmp_path / "x.xml"), str(bad))


def test_an_internal_error_is_one_line_and_its_traceback_is_on_request(monkeypatch):
    from hmpc.robot.model import Robot

    def broken(*args, **kwargs):
        raise RuntimeError("broken on purpose")

    monkeypatch.setattr(Robot, "load", broken)
    res = hmpc("robot", "info")
    assert res.code == 1 and res.stdout == ""
    assert res.stderr == "hmpc: internal error: RuntimeError: broken on purpose (set HMPC_DEBUG=1 for the traceback)\n"
    monkeypatch.setenv("HMPC_DEBUG", "1")
    res = hmpc("robot", "info")
    assert res.code == 1 and res.stderr.startswith("Traceback") and "RuntimeError: broken on purpose" in res.stderr


# ---- the entry point and the in-process runner of tests/cli.py ---------------------------------------------------
def test_python_m_hmpc_answers_as_the_in_process_runner():
    """The entry point itself, in a fresh interpreter: exit 0, the same JSON on stdout as `hmpc.cli.main` in this
    process, nothing on stderr; a usage error and bad input exit 2 with no traceback."""
    res = hmpc_process("robot", "info", "--json")
    assert res.code == 0 and res.stderr == "", res
    assert res.json == hmpc("robot", "info", "--json").json
    usage = hmpc_process("robot", "no_such_command")
    assert usage.code == 2 and "invalid choice" in usage.stderr and "Traceback" not in usage.stderr
    assert_bad_input(hmpc_process("robot", "info", "no_such_robot"), "unknown robot")


def test_in_process_runner_captures_file_descriptors_and_restores_process_state(monkeypatch, tmp_path):
    """A command that writes on fd 1 and 2 below Python and changes the working directory, an environment
    variable, the SIGTERM handler, the switch interval and the root logger: all captured, then all restored."""
    import ctypes
    import logging
    import os
    import signal
    import sys

    def meddling(args):
        os.write(1, b"from fd 1\n")
        ctypes.CDLL(None).puts(b"from C stdio")  # maybe buffered by C: flushed by the runner at the latest
        os.write(2, b"from fd 2\n")
        os.chdir(tmp_path)
        os.environ["HMPC_TEST_MEDDLED"] = "1"
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        sys.setswitchinterval(0.05)
        logging.getLogger().addHandler(logging.NullHandler())
        return {"done": True}, "text"

    def state() -> tuple:
        return os.getcwd(), signal.getsignal(signal.SIGTERM), sys.getswitchinterval(), logging.getLogger().handlers[:]

    monkeypatch.setattr("hmpc.cli._robot_info", meddling)
    before = state()
    res = hmpc("robot", "info", "--json")
    assert res.code == 0
    lines = res.stdout.splitlines()  # C's stdio buffer may be flushed at any time up to the end: where it is
    lines.remove("from C stdio")
    assert lines == ["from fd 1", "{", '  "done": true', "}"], res.stdout
    assert res.stderr == "from fd 2\n"
    assert "HMPC_TEST_MEDDLED" not in os.environ and state() == before
