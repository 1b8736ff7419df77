"""`hmpc study`: the study file's checks, the runs it makes, and the engine on a local Ray (2 workers): a tiny real
study against a dance run in this process, its resume, a run that raises, a worker that dies, and SIGTERM."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hmpc.cli import main
from hmpc.errors import InputError
from hmpc.study.study import INPUT_COLUMNS, WALL_COLUMNS, RaySession, load_study, parse_study, read_table, run_study

ray = pytest.importorskip("ray")
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the test runners below, in Ray's workers

TINY = """\
choreographies: [part1]
scenarios:
  - {}
  - push: {time: 0.2, impulse: 5, direction: 90}
seeds: 2
duration: 0.5
"""


def _write(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, key", [
    ("choreographies: [part1]\nscenario: [{}]\n", "scenario: unknown key"),
    ("choreographies: [nope]\n", "choreographies[0]: unknown choreography 'nope'"),
    ("choreographies: [missing.yaml]\n", "choreographies[0]: no such choreography file"),
    ("choreographies: []\n", "choreographies: an empty list"),
    ("scenarios: [{}, {push: {impulse: x}}]\n", "scenarios[1].push.impulse: expected a finite number"),
    ("scenarios: [{pushh: {impulse: 5}}]\n", "scenarios[0].pushh: unknown key"),
    ("scenario_grid: {push.impulse: [5, -1]}\n", "scenario_grid.push.impulse: -1 must be >= 0"),
    ("seeds: 0\n", "seeds: expected an integer >= 1"),
    ("seeds: [1, 1]\n", "seeds: a seed repeats"),
    ("duration: -1\n", "duration: expected a positive number of seconds"),
    ("sample: 0\n", "sample: expected an integer >= 1"),
    ("weights: [missing.yaml]\n", "missing.yaml: no such weight profile file"),
    ("logs: maybe\n", "logs: expected true or false"),
    ("- 1\n", "expected a mapping with keys"),
])
def test_bad_study_file_is_exit_2_naming_file_and_key(tmp_path, capsys, text, key):
    path = _write(tmp_path, text)
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err, err
    assert str(path) in err or str(tmp_path / "missing.yaml") in err, err  # the study file, or the file it names
    assert not (tmp_path / "out" / "table.csv").exists()


def test_runs_are_the_product_with_stable_ids_and_a_seeded_sample(tmp_path):
    text = TINY + "weights: [null, w.yaml]\nrobots: [humanoid32]\n"
    _write(tmp_path, "wb: {com_position: 900}\n", "w.yaml")
    study = load_study(_write(tmp_path, text))
    assert len(study.runs) == 1 * 1 * 2 * 2 * 2
    assert [r.index for r in study.runs] == list(range(8))
    # seed fastest, then weights, then scenario
    assert [(r.scenario_label, r.weights_label, r.scenario.seed) for r in study.runs[:3]] == [
        ("none", "default", 0), ("none", "default", 1), ("none", "w.yaml", 0)]
    assert study.runs[2].weights == {"cd": {}, "wb": {"com_position": 900.0}}
    ids = [r.id for r in study.runs]
    assert len(set(ids)) == 8 and ids == [r.id for r in load_study(tmp_path / "study.yaml").runs]
    pushed = study.runs[4].inputs()
    assert pushed["push.0.impulse"] == 5.0 and pushed["push.0.direction"] == 90.0 and pushed["push_impulse"] == 5.0
    assert study.columns[:len(INPUT_COLUMNS)] == list(INPUT_COLUMNS)
    sample = parse_study({"scenarios": [{}], "seeds": 10, "sample": 4, "sample_seed": 3}, None)
    again = parse_study({"scenarios": [{}], "seeds": 10, "sample": 4, "sample_seed": 3}, None)
    assert [r.scenario.seed for r in sample.runs] == [r.scenario.seed for r in again.runs]
    assert len(sample.runs) == 4 and [r.index for r in sample.runs] == [0, 1, 2, 3]
    assert sorted(r.scenario.seed for r in sample.runs) == [r.scenario.seed for r in sample.runs]
    grid = parse_study({"scenario_grid": {"push.impulse": [5, 10], "push.direction": [0, 90], "push.time": 3.0}}, None)
    assert [(p.impulse, p.direction, p.time) for r in grid.runs for p in r.scenario.pushes] == [
        (5, 0, 3.0), (5, 90, 3.0), (10, 0, 3.0), (10, 90, 3.0)]


def test_table_cells_round_trip(tmp_path):
    import numpy as np

    from hmpc.study.study import RunTable

    table = RunTable(tmp_path / "t.csv", ["run_id", "a", "b", "c", "d"])
    table.append({"run_id": "0123", "a": np.float64(0.1) + 0.2, "b": np.bool_(True), "c": None, "d": [1.5, None]})
    (row,) = read_table(tmp_path / "t.csv")
    assert row == {"run_id": "0123", "a": 0.1 + 0.2, "b": True, "c": None, "d": "[1.5, null]"}
    grown = RunTable(tmp_path / "t.csv", ["run_id", "e", "a"])  # a study with a new column resumes its table
    assert list(grown.load()) == ["0123"] and grown.columns == ["run_id", "e", "a", "b", "c", "d"]
    assert read_table(tmp_path / "t.csv") == [{**row, "e": None}]
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="not a study table"):
        RunTable(tmp_path / "x.csv", ["run_id"]).load()


@pytest.mark.parametrize("name, runs", [("examples/study_pushes.yaml", 16), ("results/part1_pushes/study.yaml", 42),
                                        ("results/survival/study.yaml", 58), ("hmpc/study/robustness.yaml", 411)])
def test_committed_study_files_are_valid(name, runs):
    study = load_study(Path(__file__).resolve().parents[1] / name)
    assert len(study.runs) == runs and len({r.id for r in study.runs}) == runs


def test_random_push_directions_are_a_column_of_their_own_and_drawn_as_such(tmp_path):
    from hmpc.study.study import figures_of
    from hmpc.study.study_figures import draw_study

    study = parse_study({"choreographies": ["part1"], "scenario_grid": {
        "push.time": ["random"], "push.direction": ["random", 90], "push.impulse": [15], "seed": [0, 1]}},
        tmp_path / "s.yaml")
    random_run = study.runs[0]
    assert random_run.inputs()["push_direction"] == "random" and random_run.inputs()["push.0.direction"] == "random"
    assert study.runs[2].inputs()["push_direction"] == 90.0
    rows = []
    for k, run in enumerate(study.runs):  # the figures of summaries as the dance writes them: drawn values
        applied = run.scenario.resolved(0.0, 10.0).as_applied("WAIST")
        summary = {"fell": k == 1, "sim_time": 10.0, "perturbations": applied}
        rows.append(run.inputs() | figures_of(summary))
    drawn = study.runs[0].scenario.resolved(0.0, 10.0).pushes[0]
    assert (rows[0]["push_direction"], rows[0]["push_time"]) == (drawn.direction, drawn.time)
    assert rows[0]["push.0.direction"] == "random" and 0.0 <= drawn.direction < 360.0
    names = sorted(p.name for p in draw_study([r | {"status": "ok"} for r in rows], tmp_path))
    assert names == ["largest_impulse_survived.png", "push_outcomes.png"]


def _descendants(pid: int) -> set[int]:
    """The processes below `pid` (from /proc)."""
    parents = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    out, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - out
        out |= frontier
    return out


def _gone(pids: set[int], timeout: float = 20.0) -> set[int]:
    """Those of `pids` still alive after up to `timeout` s."""
    end = time.monotonic() + timeout
    while True:
        alive = {p for p in pids if Path(f"/proc/{p}").exists()
                 and "zombie" not in Path(f"/proc/{p}/status").read_text(errors="replace").lower()}
        if not alive or time.monotonic() > end:
            return alive
        time.sleep(0.2)


@pytest.fixture(scope="module")
def session():
    """One local Ray with 2 workers for the module's tests; afterwards no Ray process of ours is left."""
    s = RaySession(num_cpus=2)
    s.get()
    yield s
    ours = _descendants(os.getpid())
    s.close()
    assert not _gone(ours), "Ray processes left behind"


def _comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in WALL_COLUMNS and k not in ("run_id", "index", "seed")}


@pytest.mark.slow
def test_tiny_study_is_deterministic_and_resumes(tmp_path, session):
    from hmpc import choreography
    from hmpc.loop.dance import dance
    from hmpc.loop.perturb import parse_scenario
    from hmpc.robot.model import Robot

    study = load_study(_write(tmp_path, TINY))
    out = tmp_path / "out"
    r = run_study(study, out, progress=False, session=session)
    assert (r["runs"], r["finished"], r["failed"], r["launched"], r["interrupted"]) == (4, 4, 0, 4, False)
    rows = read_table(r["table"])
    assert [row["run_id"] for row in rows] == [run.id for run in study.runs]  # run order, not completion order
    assert all(row["status"] == "ok" and row["fell"] is False and row["sim_time"] == 0.5 for row in rows)
    # each scenario's two seeds dance the same (nothing random is drawn): the same figures from two processes
    assert _comparable(rows[0]) == _comparable(rows[1]) and _comparable(rows[2]) == _comparable(rows[3])
    assert rows[2]["push_time"] == 0.2 and rows[2]["com_peak_dev"] > rows[0]["com_peak_dev"]
    # the same run in this process, bit for bit
    robot = Robot.load()
    s = dance(robot, choreography.load("part1", robot), None, duration=0.5, progress=False,
              scenario=parse_scenario({"push": {"time": 0.2, "impulse": 5, "direction": 90}})).summary
    assert rows[2]["com_rms_err"] == s["com_rms_err"] and rows[2]["L_peak_measured"] == s["L_peak"]["measured"]
    assert rows[2]["com_peak_dev"] == s["robustness"]["com_peak_dev"]
    # one mass scale, one push time; two pushed runs (seeds 0 and 1)
    assert [Path(f).name for f in r["figures"]] == ["fall_rate.png", "push_outcomes.png"]
    # resume: nothing is launched (an unreachable Ray address would fail), the table is unchanged
    before = Path(r["table"]).read_bytes()
    again = run_study(study, out, progress=False, address="127.0.0.1:1", draw=False)
    assert (again["launched"], again["resumed"], again["finished"]) == (0, 4, 4)
    assert Path(r["table"]).read_bytes() == before


def fake_runner(attempts: str, run, log_dir):
    """A test runner by the push impulse: 1 gives a row, 2 raises, 3 kills its worker (counting the attempts)."""
    impulse = run.scenario.pushes[0].impulse
    if impulse == 2:
        raise ValueError("boom at 2 N s")
    if impulse == 3:
        with open(attempts, "a") as f:
            f.write("x")
        os._exit(3)
    return {"status": "ok", "error": "", "fell": False, "sim_time": 0.5, "com_rms_err": 0.001 * run.index}


def test_a_run_that_raises_and_a_dead_worker_are_failed_rows(tmp_path, session):
    study = parse_study({"choreographies": ["part1"], "duration": 0.5,
                         "scenario_grid": {"push.impulse": [1, 2, 3, 1.5], "push.time": 0.1}}, None)
    attempts = tmp_path / "attempts"
    runner = functools.partial(fake_runner, str(attempts))
    r = run_study(study, tmp_path / "out", progress=False, runner=runner, session=session)
    assert (r["runs"], r["finished"], r["failed"]) == (4, 4, 2)
    rows = read_table(r["table"])
    assert [row["status"] for row in rows] == ["ok", "error", "crashed", "ok"]  # the study went on after them
    assert rows[1]["error"] == "ValueError: boom at 2 N s"
    assert "WorkerCrashedError" in rows[2]["error"] and attempts.read_text() == "xx"  # retried once by Ray
    assert rows[3]["com_rms_err"] == 0.003 and rows[3]["push_impulse"] == 1.5
    again = run_study(study, tmp_path / "out", progress=False, runner=runner, session=session, draw=False)
    assert again["launched"] == 0 and again["failed"] == 2  # failed rows are finished rows: not rerun


@pytest.mark.slow
def test_sigterm_keeps_finished_rows_and_exits_143(tmp_path):
    text = ("choreographies: [part1]\nduration: 0.5\n"
            "scenario_grid: {push.impulse: [1, 2, 3], push.time: 0.2}\n")
    path, out = _write(tmp_path, text), tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "hmpc", "study", str(path), "--out", str(out), "--num-cpus", "1",
                             "--json", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    table = out / "table.csv"
    end = time.monotonic() + 240
    while time.monotonic() < end and proc.poll() is None:
        if table.is_file() and len(table.read_text().splitlines()) >= 2:
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    ours = _descendants(proc.pid)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    info = json.loads(stdout)
    rows = read_table(table)
    assert info["interrupted"] is True and 1 <= info["finished"] == len(rows) < 3
    ids = [run.id for run in load_study(path).runs]
    assert [row["run_id"] for row in rows] == ids[:len(rows)] and all(row["status"] == "ok" for row in rows)
    assert not _gone(ours), "Ray processes left behind"
