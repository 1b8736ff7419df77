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


def test_the_robustness_section(tmp_path, monkeypatch):
    """`--robustness`: the grid's study runs into OUT/robustness (here a stand-in for `run_study` writing two pushed
    runs and one unpushed), and the README section counts the pushes survived per impulse and direction."""
    from hmpc.study import reproduce as rp
    from hmpc.study import study as st

    header = "run_id,index,scenario,status,push_impulse,push_direction,push_time,fell,fall_time,com_rms_err"
    lines = ["a,0,none,ok,0.0,,,False,,0.036", "b,1,p1,ok,5.0,90.0,3.0,False,,0.04",
             "c,2,p2,ok,5.0,90.0,6.0,True,7.25,0.2", "d,3,p3,error,10.0,0.0,3.0,,,"]

    def fake_run_study(study, out, progress=True):
        assert len(study.runs) == 411 and out == tmp_path / "robustness"
        out.mkdir(parents=True)
        (out / "table.csv").write_text("\n".join([header, *lines]) + "\n")
        return {"runs": 411, "finished": 4, "failed": 1, "table": str(out / "table.csv"),
                "figures": [str(out / "fall_rate.png")]}

    monkeypatch.setattr(st, "run_study", fake_run_study)
    grid = rp.reproduce_robustness(tmp_path / "robustness", progress=False)
    text = rp.robustness_markdown(grid)
    assert "4 of 411 runs finished (1 failed to run)" in text and "`robustness/fall_rate.png`" in text
    assert "| impulse | 90 |" in text and "| 5 | 1/2 |" in text  # the failed run at 10 N s is no row
    assert "| none | to the end | 0.036 |" in text
    assert rp.perturbation_text({"scenario": "g[1]", "model_error.mass_scale": 0.8, "latency.extra_ms": ""}) == \
        "mass x 0.8"
    assert rp.perturbation_text({"latency.extra_ms": 30.0, "faults.wb_fail_fraction": 0.05}) == \
        "+30 ms latency, 5 % failed WB-MPC solves"
