"""hmpc.study.report: the study figures and Table II of a run folder, on synthetic logs."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from hmpc.errors import InputError
from hmpc.study.report import DEADLINE_MS, _footprints, draw_run, load_log, timing_table

FILES = {"footsteps.png", "com_zmp.png", "angular_momentum.png", "joint_tracking.png", "solve_times.png",
         "timing.md", "timing.csv"}
JOINTS = ["torso_yaw", "torso_pitch", "l_hip_pitch", "l_knee", "r_hip_pitch", "r_knee"] + [f"j{i}" for i in range(26)]
SOLE = (-0.10, 0.15, -0.05, 0.05)  # humanoid32's sole rectangle [m], sole frame
RIGHT_YAW = 0.3  # rad


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def synthetic_log(n: int = 400, cd_starts: tuple[float, ...] = (0.0, 0.2), flight: slice = slice(150, 200)) -> dict:
    """Every key `hmpc dance` writes, with its shape and dtype (1 kHz rows). The left sole steps
    0.2 m forward between rows n/4 and n/2 (two stance phases); the right sole stands still, yawed
    by RIGHT_YAW; the ZMP of every source is NaN over `flight`."""
    t = 0.001 * np.arange(n)
    s = np.clip((np.arange(n) - n / 4) / (n / 4), 0.0, 1.0)
    left = np.stack([0.2 * s, np.full(n, 0.08), 0.05 * np.sin(np.pi * s)], 1)
    right = np.tile([0.0, -0.08, 0.0], (n, 1))
    feet = np.stack([left, right], 1)
    rot = np.tile(np.stack([np.eye(3), _rot_z(RIGHT_YAW)]), (n, 1, 1, 1))
    com = np.stack([0.1 * s, 0.02 * np.sin(2 * np.pi * t), np.full(n, 0.93)], 1)
    zmp = com[:, :2] + 0.01
    zmp[flight] = np.nan
    wave = np.stack([np.sin(t), np.cos(t), 0.1 * t], 1)
    theta = 0.1 * np.sin(np.outer(t, np.arange(1, 33)))
    log = {
        "t": t, "com": com, "L": wave, "L_hat": 0.5 * wave, "zmp": zmp,
        "foot_force": np.tile([0.0, 0.0, 300.0], (n, 2, 1)), "contact": np.ones((n, 2)),
        "foot_pose_pos": feet, "foot_pose_rot": rot, "theta": theta,
        "base_pos": com + [0.0, 0.0, -0.07], "base_quat": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        "tau": np.zeros((n, 32)), "saturated": np.zeros(n),
        "ref_com": com + 0.001, "ref_L": 1.1 * wave, "ref_L_hat": 0.4 * wave, "ref_theta": theta + 0.01,
        "ref_foot_pos": feet, "ref_zmp": zmp - 0.002,
        "cd_com": com - 0.001, "cd_L": 0.9 * wave, "cd_zmp": zmp + 0.002, "cd_foot_pos": feet,
        "wb_com": com + 0.0005, "wb_L": 0.95 * wave, "wb_zmp": zmp + 0.001,
    }
    wb_starts = 0.004 * np.arange(n // 4)
    starts = np.concatenate([cd_starts, wb_starts])
    order = np.argsort(starts, kind="stable")
    kinds = np.array(["cd"] * len(cd_starts) + ["wb"] * len(wb_starts))
    log |= {
        "solve_kind": kinds[order], "solve_start": starts[order],
        "solve_ms": np.linspace(5.0, 40.0, len(starts))[order],
        "solve_iterations": np.arange(1, len(starts) + 1, dtype=np.int64)[order],
        "solve_ok": np.ones(len(starts), dtype=bool), "solve_thread": (np.arange(len(starts)) % 5)[order],
        "key_times": np.array([0.0, 0.1, 0.25, 0.4, 1.0]), "joint_names": np.array(JOINTS),
    }
    return log


def write_run(folder: Path, log: dict, summary: dict | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(folder / "log.npz", **log)
    if summary is not None:
        (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def png_size(path: Path) -> tuple[int, int]:
    """Width and height [px] from a PNG's IHDR chunk (after checking the signature)."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", path
    return struct.unpack(">II", head[16:24])


def check_outputs(folder: Path, paths: list[Path]) -> None:
    assert {p.name for p in paths} == FILES and all(p.parent == folder for p in paths)
    for p in paths:
        assert p.is_file() and p.stat().st_size > 0, p
        if p.suffix == ".png":
            width, height = png_size(p)
            assert width >= 600 and height >= 400 and p.stat().st_size > 20_000, (p, width, height)
    with (folder / "timing.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["mpc"] for r in rows] == ["CD-MPC", "WB-MPC"]
    md = (folder / "timing.md").read_text().splitlines()
    assert md[0].startswith("Table II") and md[1] == "" and len(md) == 8 and md[-1].startswith("not ok:")
    assert all(line.startswith("| ") and line.endswith(" |") for line in md[2:3] + md[4:6])


def test_draw_run_writes_every_figure_and_table(tmp_path: Path) -> None:
    folder = write_run(tmp_path / "run", synthetic_log(), {"robot": "humanoid32", "choreography": "synthetic",
                                                             "sim_time": 0.4, "fell": False})
    check_outputs(folder, draw_run(folder))


def test_short_log_without_cd_solves_or_summary(tmp_path: Path) -> None:
    log = synthetic_log(n=3, cd_starts=(), flight=slice(0, 3))  # fell at once: 3 rows, no ZMP, no CD solve
    folder = write_run(tmp_path / "short", log)
    check_outputs(folder, draw_run(folder))
    cd = next(csv.DictReader((folder / "timing.csv").open()))
    assert cd["solves"] == "0" and cd["mean_ms"] == "" and "| CD-MPC | 0 | – |" in (folder / "timing.md").read_text()


def test_timing_table_equals_numpy() -> None:
    ms = np.array([30.0, 12.0, 20.0, 25.0, 18.0, 50.0, 8.0])
    log = {"solve_kind": np.array(["cd", "wb", "wb", "cd", "wb", "wb", "wb"]), "solve_ms": ms,
           "solve_iterations": np.array([10, 2, 3, 14, 2, 5, 1]),
           "solve_ok": np.array([True, True, False, False, True, True, False])}
    cd_row, wb_row = timing_table(log)
    wb = log["solve_kind"] == "wb"
    for row, sel in ((cd_row, ~wb), (wb_row, wb)):
        assert row["solves"] == sel.sum()
        assert row["mean_ms"] == pytest.approx(ms[sel].mean())
        assert row["median_ms"] == pytest.approx(np.median(ms[sel]))
        assert row["max_ms"] == pytest.approx(ms[sel].max())
        assert row["iterations_median"] == pytest.approx(np.median(log["solve_iterations"][sel]))
        assert row["ms_per_iteration"] == pytest.approx(ms[sel].sum() / log["solve_iterations"][sel].sum())
        assert row["failures"] == np.sum(~log["solve_ok"][sel])
    assert cd_row["mpc"] == "CD-MPC" and cd_row["over_deadline_share"] is None
    assert wb_row["over_deadline_share"] == pytest.approx(1 / 5)  # 50 ms; 20 ms is on time
    assert timing_table(log, deadline_ms=10.0)[1]["over_deadline_share"] == pytest.approx(4 / 5)
    assert DEADLINE_MS == 20.0


def test_timing_table_without_solves_of_a_kind() -> None:
    log = {"solve_kind": np.array(["wb", "wb"]), "solve_ms": np.array([1.0, 3.0]),
           "solve_iterations": np.array([0, 0]), "solve_ok": np.array([True, True])}
    cd_row, wb_row = timing_table(log)
    assert cd_row["solves"] == 0 and cd_row["failures"] == 0
    assert all(cd_row[k] is None for k in ("mean_ms", "median_ms", "max_ms", "iterations_median",
                                           "ms_per_iteration", "over_deadline_share"))
    assert wb_row["mean_ms"] == 2.0 and wb_row["ms_per_iteration"] is None  # no iteration to divide by


def test_footprints_one_per_reference_stance_phase() -> None:
    log = synthetic_log(n=400)
    prints = _footprints(log, {"left": SOLE, "right": SOLE})
    assert [side for side, _ in prints] == ["left", "left", "right"]
    (_, before), (_, after), (_, right) = prints
    np.testing.assert_allclose(before, [[-0.10, 0.03], [0.15, 0.03], [0.15, 0.13], [-0.10, 0.13]], atol=1e-12)
    np.testing.assert_allclose(after - before, np.tile([0.2, 0.0], (4, 1)), atol=1e-12)
    local = np.array([[-0.10, -0.05], [0.15, -0.05], [0.15, 0.05], [-0.10, 0.05]])
    np.testing.assert_allclose(right, [0.0, -0.08] + local @ _rot_z(RIGHT_YAW)[:2, :2].T, atol=1e-12)


def test_missing_key_is_input_error_naming_the_file(tmp_path: Path) -> None:
    log = synthetic_log(n=10)
    del log["wb_L"], log["solve_ms"]
    folder = write_run(tmp_path / "broken", log)
    with pytest.raises(InputError, match=r"log\.npz: not a complete run log: missing wb_L, solve_ms") as exc:
        draw_run(folder)
    assert exc.value.path == str(folder / "log.npz")
    assert not (folder / "footsteps.png").exists()


def test_unreadable_or_ragged_log_is_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such run log"):
        load_log(tmp_path / "log.npz")
    (tmp_path / "log.npz").write_text("not a zip")
    with pytest.raises(InputError, match="not a run log"):
        load_log(tmp_path / "log.npz")
    log = synthetic_log(n=10)
    log["wb_zmp"] = log["wb_zmp"][:-1]
    write_run(tmp_path / "ragged", log)
    with pytest.raises(InputError, match="wb_zmp do not have one row per time t"):
        load_log(tmp_path / "ragged" / "log.npz")
