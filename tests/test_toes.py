"""A robot whose legs end in a toe joint (tests/toe_biped.py, ours): its foot is the link the toe hangs from, the
legs' inverse kinematics is the six joints to the ankle, one flat sole spans the heel and the toe, and the built-in
dance's part 1, retargeted, dances on it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from cli import hmpc
from toe_biped import HALF_WIDTH, HEEL_X, TOE_X, write_toe_biped

from hmpc.robot.check import check_robot
from hmpc.robot.leg_ik import LegIK
from hmpc.robot.model import Robot
from hmpc.robot.urdf_import import import_urdf


@pytest.fixture(scope="module")
def toe_biped(tmp_path_factory):
    folder = tmp_path_factory.mktemp("toe_biped")
    res = import_urdf(write_toe_biped(folder), folder / "toe_biped.xml")
    return res, Robot.load(res.out)


def test_the_foot_is_where_the_toe_hangs(toe_biped):
    res, robot = toe_biped
    meta, m = robot.meta, robot.mj_model
    for p, side in (("l", "left"), ("r", "right")):
        assert meta.feet[side].link == f"{p}_foot"
        assert meta.legs[side] == [f"{p}_hip_yaw", f"{p}_hip_roll", f"{p}_hip_pitch", f"{p}_knee",
                                   f"{p}_ankle_pitch", f"{p}_ankle_roll"]
        assert meta.roles[f"{p}_toe"] == f"{p}_toe" and f"{p}_toe" in meta.torso
        # one sole box under the heel's and the toe's boxes, 6 cm below the ankle; the toe's box is visual only
        site = m.site(f"{p}_foot_sole").id
        lo, hi, y_lo, y_hi = meta.feet[side].sole
        assert m.site_pos[site] + np.array([lo, 0, 0]) == pytest.approx([HEEL_X[0], 0, -0.06], abs=1e-12)
        assert m.site_pos[site][0] + hi == pytest.approx(TOE_X[1], abs=1e-12)
        assert (y_lo, y_hi) == pytest.approx((-HALF_WIDTH, HALF_WIDTH), abs=1e-12)
        toe_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(f"{p}_toe_link").id]
        assert toe_geoms and all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in toe_geoms)
        colliding = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(f"{p}_foot").id and m.geom_contype[g]]
        assert [m.geom_type[g] for g in colliding] == [mujoco.mjtGeom.mjGEOM_BOX]
    assert any(n.startswith("left foot: l_foot, the link its toe joint l_toe hangs from") for n in res.notes)
    report = check_robot(robot, samples=3, seed=5)
    assert max(report["max_err"].values()) < 1e-8


def test_leg_ik_of_a_toed_leg(toe_biped):
    """Six leg joints, hips and ankles whose axes meet: the closed form, which gives back random angles' sole
    poses (pinocchio's forward kinematics) within 1e-9, the toe not in the chain."""
    _, robot = toe_biped
    ik = LegIK(robot)
    rng = np.random.default_rng(7)
    for side in ("left", "right"):
        for _ in range(5):
            theta = rng.uniform([-0.3, -0.2, -0.8, 0.3, -0.5, -0.2], [0.3, 0.2, 0.2, 1.5, 0.3, 0.2])
            pos, rot = ik.forward(side, np.zeros(3), np.eye(3), theta)
            res = ik.solve(side, np.zeros(3), np.eye(3), pos, rot, guess=theta)
            back_pos, back_rot = ik.forward(side, np.zeros(3), np.eye(3), res.theta)
            assert res.reachable and res.residual < 1e-9 and res.method == "closed_form"
            assert np.abs(back_pos - pos).max() < 1e-9 and np.abs(back_rot - rot).max() < 1e-9


@pytest.mark.slow
def test_a_toed_robot_dances_part1(toe_biped, tmp_path):
    """Part 1 written for humanoid32 (57 kg, legs 0.879 m), retargeted to the toe biped (26 kg, 0.78 m), its first
    5 s (the arms' swings and the first steps; the whole 10.6 s too, docs/status.md): no fall, the CoM within 2 cm
    RMS of the reference, the ZMP in the support polygon 99 % of the time."""
    _, robot = toe_biped
    res = hmpc("dance", "part1", "--robot", robot.meta.path, "--duration", 5, "--out", tmp_path / "run",
               "--no-figures", "--quiet", "--json")
    assert res.code == 0, res.stderr
    summary = res.json
    assert not summary["fell"] and summary["sim_time"] == pytest.approx(5.0, abs=2e-3)
    assert summary["com_rms_err"] < 0.02 and summary["zmp_in_support"] > 0.99
