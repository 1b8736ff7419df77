"""hmpc.study.report: the study figures and Table II of a run folder, on synthetic logs."""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
import pytest
from run_logs import RIGHT_YAW, rot_z, synthetic_log, write_run

from hmpc.errors import InputError
from hmpc.study.report import DEADLINE_MS, _footprints, draw_run, timing_table

FILES = {"footsteps.png", "com_zmp.png", "angular_momentum.png", "joint_tracking.png", "cop.png", "solve_times.png",
         "timing.md", "timing.csv"}
SOLE = (-0.10, 0.15, -0.05, 0.05)  # humanoid32's sole rectangle [m], sole frame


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
    assert [side for side, _ in prints] == ["left", "right", "left"]  # by start time, left first at a tie
    (_, before), (_, right), (_, after) = prints
    np.testing.assert_allclose(before, [[-0.10, 0.03], [0.15, 0.03], [0.15, 0.13], [-0.10, 0.13]], atol=1e-12)
    np.testing.assert_allclose(after - before, np.tile([0.2, 0.0], (4, 1)), atol=1e-12)
    local = np.array([[-0.10, -0.05], [0.15, -0.05], [0.15, 0.05], [-0.10, 0.05]])
    np.testing.assert_allclose(right, [0.0, -0.08] + local @ rot_z(RIGHT_YAW)[:2, :2].T, atol=1e-12)


def test_missing_key_is_input_error_naming_the_file(tmp_path: Path) -> None:
    folder = write_run(tmp_path / "broken", synthetic_log(n=10))
    with np.load(folder / "log.npz") as data:
        log = {k: data[k] for k in data.files if k not in ("wb_L", "solve_ms")}
    np.savez_compressed(folder / "log.npz", **log)
    with pytest.raises(InputError, match=r"log\.npz: wb_L, solve_ms: missing") as exc:
        draw_run(folder)
    assert exc.value.path == str(folder / "log.npz")
    assert not (folder / "footsteps.png").exists()


def test_a_log_without_a_control_cycle_is_input_error(tmp_path: Path) -> None:
    log = {k: v[:0] if np.ndim(v) and len(v) == 10 and k != "joint_names" else v
           for k, v in synthetic_log(n=10).items()}
    folder = write_run(tmp_path / "empty", log)
    with pytest.raises(InputError, match=r"log\.npz: t: no control cycle logged .*nothing to draw"):
        draw_run(folder)
