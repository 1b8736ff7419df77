"""hmpc's built-in dance: what the issue asks of it, and that every key pose is valid; `hmpc.loop.dance`'s result
in memory and the log it writes."""

from __future__ import annotations

import os

import numpy as np
import pytest
from cli import hmpc
from conftest import REPO

from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.rotations import quat_multiply, quat_to_matrix


@pytest.fixture(scope="module")
def dance(robot):
    return choreography.load(None, robot)


def test_committed_yaml_matches_the_generator(tmp_path, monkeypatch):
    from choreography import make_dance

    monkeypatch.setattr(make_dance, "HERE", tmp_path)
    for path in make_dance.write():
        assert path.read_text() == (REPO / "choreography" / path.name).read_text(), path.name


def test_two_parts_as_in_the_paper(robot):
    part1, part2 = choreography.load("part1", robot), choreography.load("part2", robot)
    assert part1.n_keyframes == 26 and part1.duration == pytest.approx(11.0, abs=0.5)
    assert part2.n_keyframes == 81 and part2.duration == pytest.approx(24.0, abs=0.5)


def test_choreo_info_of_the_builtin_dance():
    info = hmpc("choreo", "info", "--json").json
    assert info["n_keyframes"] >= 100 and info["duration"] >= 30.0
    assert info["n_steps"] >= 10
    assert info["max_joint_speed"] >= 3.0
    assert info["feet"] == ["l_sole", "r_sole"]
    assert set(info["contact_phases"]) == {"left", "right"}


def test_moves(dance):
    yaw = np.array([np.arctan2(r[1, 0], r[0, 0]) for r in quat_to_matrix(dance.base_quat)])
    assert yaw.max() - yaw.min() >= 0.5  # a turn
    # side steps of 10 cm: the sideways move of a foot from one contact key frame to its next
    lateral = max(np.abs(np.diff(dance.foot_pos[dance.contact[:, i], i, 1])).max() for i in range(2))
    assert lateral >= 0.09
    j = dance.joint_names.index("torso_yaw")
    assert np.ptp(dance.joints[:, j]) >= 0.6  # torso twists


def test_every_key_pose_is_valid_with_nearly_stretched_knees(robot, dance):
    ref = ReferenceMotion(dance, robot)  # raises for a key frame the legs cannot reach or a limit they break
    lo, hi = robot.joint_limits
    upper = [robot.index[n] for n in dance.joint_names]
    assert np.all((dance.joints >= lo[upper]) & (dance.joints <= hi[upper]))
    for side, legs in ref.key_legs.items():
        knee = legs[:, robot.meta.legs[side].index(f"{side[0]}_knee")]
        assert np.all(knee >= 0.1) and np.median(knee) <= 0.45
    # feet in contact lie flat on the ground (the loader checks it; make sure it is not vacuous)
    assert dance.contact.sum() >= dance.n_keyframes


def test_parts_continue_from_where_the_previous_part_ends(robot):
    """The built-in dance's second part starts where the first ends (side steps moved the dancer):
    no foot slides during the gap, so both stay in stance and the join adds no lift-off."""
    from hmpc.choreography.model import placed_after

    dance, part1, part2 = (choreography.load(n, robot) for n in ("dance", "part1", "part2"))
    k = part1.n_keyframes
    assert np.allclose(dance.foot_pos[k], dance.foot_pos[k - 1], atol=1e-12)
    assert dance.stance()[k - 1].all()
    assert len(dance.lift_offs()) == len(part1.lift_offs()) + len(part2.lift_offs())
    # a part turned and moved away is placed back onto the end of the previous one
    yaw = 0.7
    turned = choreography.Choreography(
        **{**vars(part2), "base_pos": part2.base_pos + [1.0, -2.0, 0.0], "foot_pos": part2.foot_pos + [1.0, -2.0, 0.0],
           "base_quat": quat_multiply([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], part2.base_quat),
           "foot_quat": quat_multiply([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], part2.foot_quat)})
    placed = placed_after(part1, turned)
    assert np.allclose(placed.base_pos[0, :2], part1.base_pos[-1, :2], atol=1e-12)
    assert np.allclose(quat_to_matrix(placed.base_quat[0]), quat_to_matrix(part1.base_quat[-1]), atol=1e-12)


# ---- hmpc.loop.dance: the run's result in memory ------------------------------------------------


@pytest.fixture(scope="module")
def run(robot, tmp_path_factory):
    """A 60 ms dance of part1 without an output folder, run from an empty working directory."""
    from hmpc.loop.dance import dance as run_dance

    cwd, here = tmp_path_factory.mktemp("cwd"), os.getcwd()
    os.chdir(cwd)
    try:
        result = run_dance(robot, choreography.load("part1", robot), duration=0.06, progress=False)
    finally:
        os.chdir(here)
    return result, sorted(cwd.iterdir())


def test_dance_returns_its_result_in_memory_and_writes_nothing(run):
    from hmpc.loop import log_schema

    result, written = run
    assert written == [] and result.paths == {} and result.log_path is None and result.summary_path is None
    assert not result.summary["fell"] and result.summary["sim_time"] == pytest.approx(0.06)
    assert set(result.signals) == {"t", *log_schema.SIGNAL_KEYS} and result.signals.t is result.log["t"]
    assert result.signals.t == pytest.approx(0.001 * np.arange(60), abs=1e-12)
    dims = log_schema.validate(result.log, "the run", stored=False)  # every key, in memory
    assert dims["n"] == 60 and dims["j"] == 32 and dims["s"] == len(result.log["solve_kind"])
    assert all(result.log[k].dtype == np.float64 for k in log_schema.SIGNAL_KEYS if k not in ("contact", "ref_stance"))


def test_the_summary_is_computed_from_the_float64_signals(run):
    result, _ = run
    log, s = result.log, result.summary
    assert s["com_rms_err"] == float(np.sqrt(np.mean(np.sum((log["com"] - log["ref_com"]) ** 2, axis=1))))
    assert s["L_peak"]["measured"] == float(np.linalg.norm(log["L"], axis=1).max())
    assert s["L_peak"]["wb"] == float(np.linalg.norm(log["wb_L"], axis=1).max())
    assert s["n_wb_solves"] == int(np.sum(log["solve_kind"] == "wb")) > 10
    # the base rotation error, by rotation matrices (the angle of R_ref' R from its trace), not quaternions
    from hmpc.rotations import quat_to_matrix

    rel = np.einsum("nji,njk->nik", quat_to_matrix(log["ref_base_quat"]), quat_to_matrix(log["base_quat"]))
    angle = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    assert 0.0 < s["base_rot_rms_err"] < 0.1  # rad: tracked (the start is near the reference)
    assert s["base_rot_rms_err"] == pytest.approx(float(np.sqrt(np.mean(angle**2))), abs=1e-7)  # arccos near 1: 1e-8


def test_the_written_log_holds_the_signals_within_float32_rounding(run, tmp_path):
    from hmpc.loop import log_schema

    result, _ = run
    back = log_schema.load(log_schema.write(tmp_path / "log.npz", result.log))
    for name in log_schema.STORED:
        spec, stored, memory = log_schema.SPECS[name], back[name], np.asarray(result.log[name])
        if spec.dtype == "f4":
            finite = np.isfinite(memory)
            assert stored.dtype == np.float32 and np.array_equal(np.isfinite(stored), finite), name
            err = np.abs(stored.astype(float) - memory)[finite]
            assert np.all(err <= log_schema.F32_RTOL * np.abs(memory[finite])), name
        elif spec.dtype == "f8":
            assert np.array_equal(stored, memory, equal_nan=True), name  # times and the measured state: exact
    com_rms = np.sqrt(np.mean(np.sum((back["com"].astype(float) - back["ref_com"]) ** 2, axis=1)))
    # the figures' precision, or the float32 rounding of the CoMs (each error is off by at most that much)
    rounding = 2 * log_schema.F32_RTOL * float(np.abs(back["com"]).max() + np.abs(back["ref_com"]).max())
    assert com_rms == pytest.approx(result.summary["com_rms_err"], rel=1e-5, abs=rounding)
    run_info = log_schema.read_json(back, "run_info")
    assert run_info["choreography"] == "part1" and run_info["robot"] == "humanoid32" and run_info["mode"] == "sim"
    assert log_schema.read_json(back, "options")["wb"]["horizon"] == 10
