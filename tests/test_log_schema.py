"""hmpc.loop.log_schema: the run log's keys written, loaded and checked by one set of rules, and what is
derived from a log (yaw, footsteps, support polygons) against independent computations."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from run_logs import JOINTS, NU, RIGHT_YAW, quat_z, rot_z, synthetic_log, write_run

from hmpc.errors import InputError
from hmpc.loop import log_schema
from hmpc.loop.hybrid import HybridOptions
from hmpc.loop.log_schema import F32_RTOL, SPECS, STORED

SOLE = (-0.10, 0.15, -0.05, 0.05)  # humanoid32's sole rectangle [m], sole frame
SOLES = {"left": SOLE, "right": SOLE}


def test_the_table_defines_each_key_once_with_a_unit_and_a_dtype():
    names = [k.name for k in log_schema.KEYS]
    assert len(names) == len(set(names)) == len(SPECS)
    assert {k.group for k in log_schema.KEYS} == {"raw", "signal", "solve", "run"}
    assert all(k.dtype in ("f8", "f4", "bool", "i4", "i8", "U") and k.doc for k in log_schema.KEYS)
    assert all(k.shape[0] == "n" for k in log_schema.KEYS if k.group in ("raw", "signal"))
    assert set(STORED) == set(names) - {"wb_x", "wb_r_bar", "ref_base_quat"}  # in memory only: the applied WB-MPC
    # state, and the reference base orientation the summary compares with
    table = log_schema.key_table()
    assert all(f"| `{name}` |" in table for name in names)


def test_round_trip_keeps_every_stored_key_in_its_dtype(tmp_path):
    log = synthetic_log(n=50)
    path = log_schema.write(tmp_path / "log.npz", log)
    back = log_schema.load(path, JOINTS)
    assert set(back) == set(STORED)
    for name in STORED:
        spec, stored, original = SPECS[name], back[name], np.asarray(log[name])
        assert stored.dtype == np.dtype(log_schema.STORAGE[spec.dtype]) or spec.dtype == "U", name
        assert stored.shape == original.shape, name
        if spec.dtype == "f4":
            assert_within_float32(stored, original, name)
        else:
            assert np.array_equal(stored, original.astype(stored.dtype), equal_nan=stored.dtype.kind == "f"), name
    assert log_schema.validate(back, path) == {"n": 50, "j": 32, "nu": NU, "s": 2 + 12, "k": 5}
    assert log_schema.read_json(back, "options") == json.loads(json.dumps(asdict(HybridOptions())))
    assert log_schema.read_json(back, "run_info")["choreography"] == "synthetic"
    assert log_schema.signals(back).t is back["t"]


def assert_within_float32(stored: np.ndarray, original: np.ndarray, name: str) -> None:
    """Stored float32 values within F32_RTOL of the float64 ones, NaN where they are NaN."""
    nan = np.isnan(original)
    assert np.array_equal(np.isnan(stored), nan), name
    err = np.abs(stored.astype(float) - original)[~nan]
    assert np.all(err <= F32_RTOL * np.abs(original[~nan])), (name, np.max(err / np.abs(original[~nan]) + 1e-300))


def test_float32_keys_round_to_nearest_over_many_magnitudes(tmp_path):
    """A relative error of at most 2^-24 is float32's round to nearest: a truncating cast (2^-23)
    or a narrower type would break it on these values."""
    rng = np.random.default_rng(7)
    log = synthetic_log(n=2000)
    for name in ("com", "L", "foot_force", "cd_zmp"):
        shape = log[name].shape
        log[name] = rng.uniform(-1.0, 1.0, shape) * 10.0 ** rng.uniform(-6, 4, shape)
    back = log_schema.load(log_schema.write(tmp_path / "log.npz", log))
    for name in ("com", "L", "foot_force", "cd_zmp"):
        assert_within_float32(back[name], log[name], name)
        assert np.max(np.abs(back[name] - log[name]) / np.abs(log[name])) > 0.5 * F32_RTOL  # the tolerance is tight


def broken(tmp_path: Path, change) -> Path:
    """A valid log file changed by `change(arrays)` and saved again as a plain .npz."""
    path = write_run(tmp_path / "run", synthetic_log(n=10)) / "log.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez_compressed(path, **arrays)
    return path


@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("wb_L"), r"wb_L: missing \(not a complete run log\)"),
    (lambda a: a.update(com=a["com"][:, :2]), r"com: shape \(10, 2\), expected \(n, 3\) with n = 10"),
    (lambda a: a.update(wb_zmp=a["wb_zmp"][:-1]), r"wb_zmp: shape \(9, 2\), expected \(n, 2\) with n = 10"),
    (lambda a: a.update(ref_theta=a["ref_theta"][:, 1:]), r"ref_theta: shape \(10, 31\), expected \(n, j\) with "
                                                          r"n = 10, j = 32"),
    (lambda a: a.update(com=a["com"].astype(float)), r"com: dtype float64, expected float32"),
    (lambda a: a.pop("schema_version"), r"schema_version: missing: a run log of an older hmpc"),
    (lambda a: a.update(schema_version=np.array(1)), r"schema_version: 1, this hmpc reads version 2"),
    (lambda a: a.update(extra=np.zeros(3)), r"extra: not a key of run log schema version 2"),
    (lambda a: a.update(options=np.array("{")), r"options: not a JSON object"),
])
def test_a_bad_log_is_one_line_naming_the_file_and_the_key(tmp_path, change, message):
    path = broken(tmp_path, change)
    with pytest.raises(InputError, match=message) as exc:
        log_schema.load(path)
    assert exc.value.path == str(path) and str(exc.value).startswith(f"{path}: ") and "\n" not in str(exc.value)


def test_a_missing_or_unreadable_file_is_input_error(tmp_path):
    with pytest.raises(InputError, match="no such run log"):
        log_schema.load(tmp_path / "log.npz")
    (tmp_path / "log.npz").write_text("not a zip")
    with pytest.raises(InputError, match="not a run log"):
        log_schema.load(tmp_path / "log.npz")


def test_hmpc_plot_of_a_log_of_an_older_hmpc_exits_2_naming_file_and_key(tmp_path, capsys):
    from hmpc.cli import main

    old = {k: v for k, v in synthetic_log(n=10).items() if k not in ("schema_version", "options", "run_info")}
    (tmp_path / "old").mkdir()
    np.savez_compressed(tmp_path / "old" / "log.npz", **old)  # as hmpc wrote logs before the schema
    assert main(["plot", str(tmp_path / "old")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"hmpc: error: {tmp_path / 'old' / 'log.npz'}: schema_version: missing")


def test_writing_checks_the_log_too(tmp_path):
    log = synthetic_log(n=10)
    log["zmp"] = log["zmp"][:, :1]
    with pytest.raises(InputError, match=r"the log to write to .*log\.npz: zmp: shape \(10, 1\)"):
        log_schema.write(tmp_path / "log.npz", log)
    assert not (tmp_path / "log.npz").exists()


def test_complete_gives_a_run_without_a_cycle_every_key_with_zero_rows(tmp_path):
    log = {k: v for k, v in synthetic_log(n=10).items() if SPECS[k].group in ("solve", "run")}
    full = log_schema.complete(log, {"j": 32, "nu": NU, "nx": 76})
    assert full["theta"].shape == (0, 32) and full["wb_u"].shape == (0, NU) and full["ref_stance"].dtype == bool
    back = log_schema.load(log_schema.write(tmp_path / "log.npz", full))
    assert log_schema.validate(back, "here")["n"] == 0
    with pytest.raises(InputError, match="t: no control cycle logged"):
        log_schema.require_rows(back, "here", "draw")


# ---- derived ---------------------------------------------------------------------------------


def test_yaw_equals_the_closed_form_of_unit_quaternions():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    np.testing.assert_allclose(log_schema.yaw(q), np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
                               rtol=0, atol=1e-12)
    angles = np.linspace(-3.1, 3.1, 13)
    np.testing.assert_allclose([log_schema.yaw(quat_z(a)) for a in angles], angles, atol=1e-12)
    for a in angles:
        np.testing.assert_allclose(log_schema.yaw_matrix(a), rot_z(a), atol=1e-15)


def test_footsteps_are_the_reference_stance_phases():
    n = 400
    log = synthetic_log(n=n)
    steps = log_schema.footsteps(log)
    # by construction (run_logs.synthetic_log): the left sole stands at x = 0 over rows 0..100, steps,
    # and stands at x = 0.2 over rows 200..399; the right one stands all along, yawed
    expected = [("left", 0, 101, (0.0, 0.08, 0.0), 0.0), ("right", 0, n, (0.0, -0.08, 0.0), RIGHT_YAW),
                ("left", 200, n, (0.2, 0.08, 0.0), 0.0)]
    assert [(s.side, s.i0, s.i1) for s in steps] == [e[:3] for e in expected]
    for step, (_, i0, i1, center, yaw) in zip(steps, expected):
        assert step.t0 == pytest.approx(0.001 * i0, abs=1e-15) and step.t1 == pytest.approx(0.001 * (i1 - 1))
        np.testing.assert_allclose(step.center, center, atol=1e-12)
        assert step.yaw == pytest.approx(yaw, abs=1e-12)
    assert log_schema.footsteps({**log, "ref_stance": np.zeros((n, 2), dtype=bool)}) == []


def test_support_polygon_is_the_hull_of_the_soles_in_contact():
    log = synthetic_log(n=4)
    log["foot_pose_rot"] = np.tile(np.eye(3), (4, 2, 1, 1))
    log["contact"] = np.array([[True, True], [True, False], [False, True], [False, False]])
    both, left, right, flight = (log_schema.support_polygon(log, k, SOLES) for k in range(4))
    # soles at y = +-0.08, x in [-0.10, 0.15], half width 0.05: counter-clockwise from the lowest x, then y
    np.testing.assert_allclose(both, [[-0.10, -0.13], [0.15, -0.13], [0.15, 0.13], [-0.10, 0.13]], atol=1e-12)
    np.testing.assert_allclose(left, [[-0.10, 0.03], [0.15, 0.03], [0.15, 0.13], [-0.10, 0.13]], atol=1e-12)
    np.testing.assert_allclose(right, [[-0.10, -0.13], [0.15, -0.13], [0.15, -0.03], [-0.10, -0.03]], atol=1e-12)
    assert flight.shape == (0, 2)


def test_zmp_in_support_counts_the_cycles_with_the_zmp_in_the_rectangle():
    rng = np.random.default_rng(5)
    n = 300
    log = synthetic_log(n=n)
    log["foot_pose_pos"] = np.tile([[0.0, 0.08, 0.0], [0.0, -0.08, 0.0]], (n, 1, 1))
    log["foot_pose_rot"] = np.tile(np.eye(3), (n, 2, 1, 1))
    log["contact"] = np.ones((n, 2), dtype=bool)
    log["zmp"] = rng.uniform([-0.3, -0.3], [0.3, 0.3], (n, 2))
    log["zmp"][:10] = np.nan  # no vertical load: never in support
    x, y = log["zmp"].T
    inside = (x >= -0.10) & (x <= 0.15) & (np.abs(y) <= 0.13)  # the hull of two side-by-side soles
    assert log_schema.zmp_in_support(log, SOLES) == pytest.approx(inside.sum() / n, abs=1e-15)
    assert 0.1 < inside.mean() < 0.5
