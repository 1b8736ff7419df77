"""`hmpc reproduce`: the study folder it rewrites (a very short version of it)."""

from __future__ import annotations

import json

import pytest

from hmpc.study.reproduce import ReproduceOptions, reproduce


@pytest.mark.slow
def test_reproduce_rewrites_the_study_folder(tmp_path, robot):
    out = tmp_path / "results"
    (out / "part1").mkdir(parents=True)
    (out / "part1" / "summary.json").write_text("{}")  # an older study: rewritten
    # the CD-MPC problems only in the solver comparison: the WB-MPC's are tests/test_bench.py's
    study = reproduce(out, ReproduceOptions(parts=("part1",), seconds=0.03, instances=1, strip=False,
                                            problems=("cd",)), robot=robot, progress=False)
    for name in ("README.md", "study.json", "part1/summary.json", "part1/log.npz", "part1/timing.md",
                 "part1/footsteps.png", "part1/angular_momentum.png", "bench/solvers.md", "bench/solvers.png",
                 "bench/mpc.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "part1" / "summary.json").read_text())
    assert summary["sim_time"] == pytest.approx(0.03)
    readme = (out / "README.md").read_text()
    assert "hmpc reproduce" in readme and "| part1 | to the end |" in readme
    assert "| CD-MPC | 20 |" in readme and "12 / 14" in readme and "14 / 16" in readme  # beside Table II
    assert study["solvers_agree"] and {r["solver"] for r in study["solvers"]} >= {"ddp", "ipopt", "fatrop"}


def test_the_robots_table(tmp_path, monkeypatch, robot):
    """`--robots`: each case this machine has danced (here the first 0.05 s of one), a row with its figures; cases
    whose robot or sequence is absent are left out; OUT holds the table only."""
    from hmpc.study import robots_table as rt

    monkeypatch.setattr(rt, "robots", lambda folder: {"humanoid32": robot})
    monkeypatch.setattr(rt, "cases", lambda: [rt.Case("humanoid32", "part1", 0.5), rt.Case("SR1", "part1"),
                                              rt.Case("humanoid32", str(tmp_path / "absent.pseq"))])
    rows = rt.robots_table(tmp_path / "robots", progress=False, seconds=0.05)
    assert [(r["robot"], r["sequence"], r["tempo"]) for r in rows] == [("humanoid32", "part1", 0.5)]
    assert not rows[0]["fell"] and rows[0]["sim_time"] == pytest.approx(0.05)
    assert rows[0]["duration"] == pytest.approx(2 * 10.6, abs=1e-9)  # at half tempo
    assert sorted(p.name for p in (tmp_path / "robots").iterdir()) == ["README.md", "table.json"]
    text = (tmp_path / "robots" / "README.md").read_text()
    assert "| humanoid32 | part1 | 0.5 | to the end (0.1 s) |" in text
    assert json.loads((tmp_path / "robots" / "table.json").read_text()) == rows
