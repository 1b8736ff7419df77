"""Shared fixtures: the default robot (loaded once) and the reference files in ../shared (or $HMPC_SHARED)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HMPC_SHARED", REPO.parent / "shared"))  # beside the clone, or where HMPC_SHARED says
REFERENCE = SHARED / "reference"


def reference_file(*parts: str) -> Path:
    """A file of ../shared/reference, or skip the test where it is absent."""
    path = REFERENCE.joinpath(*parts)
    if not path.is_file():
        pytest.skip(f"reference file {path} is absent")
    return path


@pytest.fixture(scope="session")
def robot():
    from hmpc.robot.model import Robot

    return Robot.load()


# ---- what `slow` means (pyproject.toml): over ~SLOW_S on the 2-core CI machine --------------------------------------
SLOW_S = 20.0
_timed: dict[str, list] = {}  # node id -> [setup + call + teardown seconds, marked slow, its call ran]


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    entry = _timed.setdefault(report.nodeid, [0.0, "slow" in report.keywords, False])
    entry[0] += report.duration
    entry[2] |= report.when == "call" and not report.skipped


def pytest_terminal_summary(terminalreporter) -> None:
    """Name the tests whose `slow` mark this run's times contradict (unmarked over SLOW_S, marked under half)."""
    ran = {node: (s, slow) for node, (s, slow, called) in _timed.items() if called}
    for slow, wrong, text in ((False, lambda s: s > SLOW_S, f"not marked slow, over {SLOW_S:g} s"),
                              (True, lambda s: s < SLOW_S / 2, f"marked slow, under {SLOW_S / 2:g} s")):
        nodes = [f"{node} ({s:.0f} s)" for node, (s, marked) in ran.items() if marked == slow and wrong(s)]
        if nodes:
            terminalreporter.write_line(f"{text} in this run: " + ", ".join(nodes))
