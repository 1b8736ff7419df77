"""`hmpc tune`: the tune file's checks, the score, and a tiny search (2 trials of a 1 s dance) on a local Ray, its
best profile usable by `hmpc dance --weights`, and its resume."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from hmpc.cli import main
from hmpc.mpc.weights import default_weights, load_weight_profile
from hmpc.study.study import read_table
from hmpc.study.tune import COM_SCALE, FALL_PENALTY, L_SCALE, ROT_SCALE, score

pytest.importorskip("ray")
pytest.importorskip("optuna")

TUNE = """\
train:
  choreographies: [part1]
  scenarios: [{}]
validation:
  choreographies: [part1]
  scenarios: [{push: {time: 0.5, impulse: 5, direction: 90}}]
duration: 1.0
ranges:
  wb.com_position: [300, 3000]
  cd.base_rotation: {low: 1, high: 20}
trials: 2
"""


@pytest.mark.parametrize("text, key", [
    (TUNE.replace("wb.com_position", "wb.com_positon"), "ranges.wb.com_positon: not a weight"),
    (TUNE.replace("[300, 3000]", "[3000, 300]"), "ranges.wb.com_position: expected 0 < low < high"),
    (TUNE.replace("[300, 3000]", "[0, 3000]"), "ranges.wb.com_position: expected 0 < low < high"),
    (TUNE.replace("validation:", "validaton:"), "validaton: unknown key"),
    (TUNE.replace("  scenarios: [{}]", "  scenarios: [{push: 1}]"), "train.scenarios[0].push: expected a mapping"),
    (TUNE.replace("trials: 2", "trials: 0"), "trials: expected an integer >= 1"),
])
def test_bad_tune_file_is_exit_2_naming_file_and_key(tmp_path, capsys, text, key):
    path = tmp_path / "tune.yaml"
    path.write_text(text)
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and key in err, err


def test_example_tune_file_is_valid():
    from hmpc.study.tune import load_tune

    spec = load_tune(Path(__file__).resolve().parents[1] / "examples" / "tune_weights.yaml")
    assert (len(spec.train), len(spec.validation), spec.trials) == (2, 2, 20)
    assert {r.key for r in spec.ranges} == {"wb.com_position", "wb.angular_momentum", "wb.base_rotation",
                                            "cd.base_rotation"}


def test_score_puts_falls_first():
    rows = [{"status": "ok", "fell": False, "com_rms_err": 0.002, "L_peak_measured": 5.0, "base_rot_rms_err": 0.02},
            {"status": "ok", "fell": True, "com_rms_err": 0.004, "L_peak_measured": 15.0, "base_rot_rms_err": 0.06},
            {"status": "error", "fell": None, "com_rms_err": None, "L_peak_measured": None, "base_rot_rms_err": None}]
    s = score(rows)
    assert (s["runs"], s["falls"], s["failed"]) == (3, 2, 1)  # a failed run counts as a fall
    assert s["score"] == pytest.approx(FALL_PENALTY * 2 / 3 + 0.003 / COM_SCALE + 10.0 / L_SCALE + 0.04 / ROT_SCALE,
                                       rel=1e-12)
    assert score(rows[:1])["score"] < score([{**rows[0], "com_rms_err": 0.0, "L_peak_measured": 0.0,
                                              "base_rot_rms_err": 0.0, "fell": True}])["score"]
    # the base rotation counts (a plan lagging a turn by degrees), and a table without the column scores 10 for it
    assert score([{**rows[0], "base_rot_rms_err": 0.1}])["score"] - score(rows[:1])["score"] == pytest.approx(
        0.08 / ROT_SCALE, rel=1e-12)
    assert score([{k: v for k, v in rows[0].items() if k != "base_rot_rms_err"}])["score"] == pytest.approx(
        0.002 / COM_SCALE + 5.0 / L_SCALE + 10.0, rel=1e-12)


@pytest.mark.slow
def test_tiny_tune_writes_a_usable_profile_and_resumes(tmp_path, capsys):
    path, out = tmp_path / "tune.yaml", tmp_path / "out"
    path.write_text(TUNE)
    assert main(["tune", str(path), "--out", str(out), "--num-cpus", "2", "--json", "--quiet"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["trials"] == 2 and r["interrupted"] is False
    with (out / "trials.csv").open() as f:
        trials = list(csv.DictReader(f))
    assert [t["state"] for t in trials] == ["COMPLETE", "COMPLETE"]
    # trial 0 is the hand-tuned weights; the best trial is the lower score, recomputed here from its table
    assert float(trials[0]["wb.com_position"]) == default_weights("wb")["com_position"]
    assert float(trials[0]["cd.base_rotation"]) == default_weights("cd")["base_rotation"]
    by_hand = []
    for n in range(2):
        (row,) = read_table(out / "trials" / f"{n:03d}" / "table.csv")
        assert row["status"] == "ok" and row["sim_time"] == 1.0
        by_hand.append(FALL_PENALTY * row["fell"] + row["com_rms_err"] / COM_SCALE + row["L_peak_measured"] / L_SCALE
                       + row["base_rot_rms_err"] / ROT_SCALE)
        assert float(trials[n]["score"]) == pytest.approx(by_hand[n], rel=1e-12)
    best = r["best"]
    assert best["trial"] == min(range(2), key=by_hand.__getitem__)
    assert best["train"]["score"] == pytest.approx(min(by_hand), rel=1e-12)
    assert set(best["weights"]) <= {"cd", "wb"} and set(best["weights"]["wb"]) == {"com_position"}
    assert load_weight_profile(r["profile"]) == {"cd": best["weights"]["cd"], "wb": best["weights"]["wb"]}
    assert best["validation"]["runs"] == 1 and r["baseline"]["validation"]["runs"] == 1
    assert r["beats_baseline"] == (best["validation"]["score"] < r["baseline"]["validation"]["score"])
    # a rerun resumes: both trials and the validation are there, so no Ray is needed (the address is unreachable)
    tables = sorted(p.stat().st_mtime_ns for p in out.rglob("table.csv"))
    assert main(["tune", str(path), "--out", str(out), "--address", "127.0.0.1:1", "--json", "--quiet"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["trials"] == 2 and again["best"] == best
    assert sorted(p.stat().st_mtime_ns for p in out.rglob("table.csv")) == tables
    assert Path(r["profile"]).is_file()
