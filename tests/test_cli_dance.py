"""`hmpc dance` and `hmpc plot` end to end, as a user runs them."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from cli import Result, assert_bad_input, hmpc, hmpc_process, hmpc_signalled

from hmpc.loop import log_schema

FIGURES = ("footsteps.png", "com_zmp.png", "angular_momentum.png", "joint_tracking.png", "cop.png", "solve_times.png")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> tuple[Path, Result]:
    """`hmpc dance part1 --duration 0.08 --json --quiet` (80 control cycles, figures drawn): its folder and result."""
    run = tmp_path_factory.mktemp("cli_dance") / "run"
    return run, hmpc("dance", "part1", "--duration", "0.08", "--out", run, "--json", "--quiet")


def test_dance_writes_log_summary_figures_and_tables(short_run):
    run, res = short_run
    assert res.code == 0, res.stderr
    info = res.json
    assert not info["fell"] and info["sim_time"] > 0.079
    for name in ("summary.json", "log.npz", "timing.md", "timing.csv", *FIGURES):
        assert (run / name).stat().st_size > 0, name
    summary = json.loads((run / "summary.json").read_text())
    rows = (run / "timing.csv").read_text().splitlines()
    wb = next(r.split(",") for r in rows[1:] if r.startswith("WB"))
    assert int(wb[rows[0].split(",").index("solves")]) == summary["n_wb_solves"]
    assert info["files"][:2] == [str(run / "summary.json"), str(run / "log.npz")]
    log = log_schema.load(run / "log.npz")  # checked: every key of the schema, in its dtype
    assert len(log["t"]) == 80 and log["com"].shape == (80, 3) and log["com"].dtype == np.float32
    assert log["theta"].dtype == np.float64 and int(log["schema_version"]) == log_schema.SCHEMA_VERSION
    run_info = log_schema.read_json(log, "run_info")
    assert (run_info["choreography"], run_info["robot"], run_info["duration"]) == ("part1", "humanoid32", 0.08)
    names = ("summary.json", "log.npz", "timing.md", "timing.csv", *FIGURES)
    assert {str(run / n) for n in names} <= set(info["files"]) and all(Path(f).is_file() for f in info["files"])


def test_plot_redraws_the_figures_from_the_log(short_run):
    run, _ = short_run
    for name in FIGURES:
        (run / name).unlink()
    res = hmpc("plot", run, "--json")
    assert res.code == 0, res.stderr
    assert all((run / name).is_file() for name in FIGURES)
    assert set(map(str, (run / n for n in FIGURES))) <= set(res.json["files"])


def test_plot_without_a_log_is_bad_input(tmp_path):
    assert_bad_input(hmpc("plot", tmp_path), "log.npz")
    (tmp_path / "log.npz").write_bytes(b"not an npz")
    assert_bad_input(hmpc("plot", tmp_path), "log.npz")


def test_watch_without_a_display_is_bad_input(short_run):
    """A process started without DISPLAY or WAYLAND_DISPLAY (its environment is the subject: a subprocess)."""
    run, _ = short_run
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    assert_bad_input(hmpc_process("plot", run, "--watch", env=env), "display")


def test_dance_reports_deadlines_and_how_a_realtime_run_kept_pace(tmp_path):
    run = tmp_path / "rt"
    res = hmpc("dance", "part1", "--duration", "0.04", "--mode", "realtime", "--speed", "0.5", "--out", run,
               "--quiet", "--no-figures")
    assert res.code == 0, res.stderr
    s = json.loads((run / "summary.json").read_text())
    assert f"deadline misses: {s['deadline_misses']} of {s['n_wb_solves']} WB-MPC solves" in res.stdout
    skipped = s["realtime"]["skipped_turns"]
    assert (f"{skipped} of the misses are turns skipped" in res.stdout) == (skipped > 0)
    assert f"realtime at speed 0.5: at most {1e3 * s['realtime']['max_lag_s']:.0f} ms" in res.stdout


def test_ctrl_c_during_start_up_exits_130_with_an_empty_summary(tmp_path, monkeypatch, capsys):
    from hmpc.cli import main
    from hmpc.loop.hybrid import HybridController

    def interrupted(self, t, state):  # Ctrl-C while the solvers are built (a first run compiles them)
        raise KeyboardInterrupt

    monkeypatch.setattr(HybridController, "update", interrupted)
    assert main(["dance", "part1", "--duration", "0.1", "--out", str(tmp_path / "run"), "--quiet"]) == 130
    out = capsys.readouterr().out
    assert "interrupted" in out and "no figures: the run stopped before its first control cycle" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["interrupted"] and summary["sim_time"] == 0.0 and summary["rtf"] is None
    log = log_schema.load(tmp_path / "run" / "log.npz")  # a complete log without a row
    assert log["theta"].shape == (0, 32) and log["com"].shape == (0, 3) and len(log["solve_kind"]) == 0
    assert main(["plot", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "log.npz: t: no control cycle logged" in err[0] and "nothing to draw" in err[0]


def test_ctrl_c_mid_dance_exits_130_keeps_the_log_and_prints_no_traceback(tmp_path):
    """A real SIGINT to `python -m hmpc dance` once it dances (its first progress line): exit 130, the summary and
    log of the cycles so far written, the summary printed, no traceback."""
    run = tmp_path / "run"
    res = hmpc_signalled(signal.SIGINT, "dancing [", "dance", "part1", "--duration", "5", "--out", run,
                         "--no-figures")
    assert res.code == 130, res
    assert "Traceback" not in res.stderr and "interrupted" in res.stdout
    summary = json.loads((run / "summary.json").read_text())
    assert summary["interrupted"] and not summary["fell"] and 0.0 < summary["sim_time"] < 5.0
    assert len(np.load(run / "log.npz")["t"]) == round(1000 * summary["sim_time"])


@pytest.mark.parametrize("command", [("dance", "--duration", "0.01"), ("bench", "mpc", "--seconds", "0.1"),
                                     ("bench", "solvers"), ("reproduce",)])
def test_an_output_folder_that_cannot_be_is_bad_input_before_any_work(tmp_path, command):
    a_file = tmp_path / "taken"
    a_file.write_text("")
    assert_bad_input(hmpc(*command, "--out", a_file), str(a_file), "exists and is not a folder")
    beneath_a_file = a_file / "run"
    assert_bad_input(hmpc(*command, "--out", beneath_a_file), str(beneath_a_file), "cannot create the output folder")


def test_sigterm_keeps_the_log(tmp_path):
    """SIGTERM during the dance (a real signal to a real process): exit 143 (128 + 15, as a shell reports it),
    the log and summary of what was danced so far written, as on Ctrl-C."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "term"
    proc = subprocess.Popen([sys.executable, "-m", "hmpc", "dance", "--duration", "30", "--out", str(out),
                             "--no-figures"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:  # the first progress line: the loop is running
            if "dancing [" in line:
                break
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 143, (stdout, stderr)
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["fell"] and 0.0 < summary["sim_time"] < 30.0
    log = np.load(out / "log.npz")
    assert len(log["t"]) == round(summary["sim_time"] / 0.001)
