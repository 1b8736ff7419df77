"""A robot whose joints are named after their links (Choreonoid's way; tests/data/robots/namesake.body):
frames by name (hmpc.robot.frames), leg inverse kinematics on it and .pseq import for it; Choreonoid's
SR1 walk on the imported SR1 (skipped without ../shared)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from cli import hmpc
from conftest import reference_file

from hmpc import choreography
from hmpc.errors import InputError
from hmpc.robot.body_import import import_body
from hmpc.robot.frames import BODY_SUFFIX, frame_id, unique_body_names
from hmpc.robot.leg_ik import LegIK
from hmpc.robot.model import Robot

DATA = Path(__file__).resolve().parent / "data"
FOOT = "L_ANKLE_R"  # the left foot link of namesake.body, and the joint that turns it


@pytest.fixture(scope="module")
def namesake(tmp_path_factory) -> Robot:
    out = tmp_path_factory.mktemp("namesake") / "namesake.xml"
    import_body(DATA / "robots" / "namesake.body", out, knee_bend=20.0)
    return Robot.load(out)


def test_a_link_and_its_joint_are_two_frames_of_one_name(namesake):
    pm = namesake.pin_model
    with pytest.raises(ValueError, match="Several frames"):
        pm.getFrameId(FOOT)  # what pinocchio does with the bare name
    body, joint = pm.frames[frame_id(pm, FOOT)], pm.frames[frame_id(pm, FOOT, pin.FrameType.JOINT)]
    assert body.type == pin.FrameType.BODY and joint.type == pin.FrameType.JOINT
    assert body.parentJoint == joint.parentJoint == pm.getJointId(FOOT)
    sole = frame_id(pm, f"{FOOT}_sole", None)  # a name of one frame: taken whatever its type
    assert pm.frames[sole].type == pin.FrameType.OP_FRAME
    with pytest.raises(InputError, match="no frame 'nothing'"):
        frame_id(pm, "nothing")


def test_body_frames_renamed_on_a_copy(namesake, robot):
    pm = namesake.pin_model
    renamed = unique_body_names(pm, keep=namesake.meta.base_link)
    joints = set(pm.names)
    moved = [f.name for f in renamed.frames if f.name.endswith(BODY_SUFFIX)]
    assert len(moved) == namesake.n_dof == 15  # every link but the base is named like its joint
    assert all(f.name in joints for f in pm.frames if f.type == pin.FrameType.BODY and f.name != "WAIST")
    assert renamed.getFrameId(FOOT) == frame_id(pm, FOOT, pin.FrameType.JOINT)  # now one frame of that name
    assert all(a.placement == b.placement and a.parentJoint == b.parentJoint
               for a, b in zip(pm.frames, renamed.frames))
    assert unique_body_names(robot.pin_model, keep=robot.meta.base_link) is robot.pin_model  # humanoid32: no clash
    with pytest.raises(ValueError, match="Several frames"):
        pin.buildReducedModel(pm, [pm.getJointId("CHEST")], pin.neutral(pm))  # pinocchio issue #2313
    reduced = pin.buildReducedModel(renamed, [pm.getJointId("CHEST")], pin.neutral(pm))
    assert reduced.njoints == pm.njoints - 1


def _full_model_sole(robot: Robot, side: str, base: pin.SE3, leg_theta: np.ndarray) -> pin.SE3:
    """World pose of the sole frame for leg angles [rad] and a base-link pose, by pinocchio on the
    full model (the other joints at 0)."""
    pm = robot.pin_model
    q = pin.neutral(pm)
    q[:7] = pin.SE3ToXYZQUAT(base * pm.frames[frame_id(pm, robot.meta.base_link)].placement.inverse())
    for name, value in zip(robot.meta.legs[side], leg_theta):
        q[pm.joints[pm.getJointId(name)].idx_q] = value
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    return data.oMf[frame_id(pm, robot.meta.feet[side].frame, None)]


@pytest.mark.parametrize("side", ["left", "right"])
def test_leg_ik_on_links_named_like_joints(namesake, side):
    ik = LegIK(namesake)
    rng = np.random.default_rng(7)
    leg = ik.legs[side]
    for _ in range(10):
        theta0 = rng.uniform(-0.4, 0.4, 6)
        theta0[3] = rng.uniform(0.2, 1.5)  # the knee bent
        base = pin.SE3(pin.exp3(rng.normal(0.0, 0.3, 3)), rng.normal(0.0, 0.3, 3))
        target = _full_model_sole(namesake, side, base, theta0)
        res = ik.solve(side, base.translation, base.rotation, target.translation, target.rotation, guess=theta0)
        assert res.reachable and res.within_limits, res.message
        reached = _full_model_sole(namesake, side, base, res.theta)
        assert np.linalg.norm(reached.translation - target.translation) < 1e-9
        assert np.linalg.norm(pin.log3(reached.rotation.T @ target.rotation)) < 1e-9
        assert np.all(res.theta >= leg.lo - 1e-9) and np.all(res.theta <= leg.hi + 1e-9)


def test_pseq_feet_on_links_named_like_joints(namesake):
    choreo = choreography.load(DATA / "robots" / "namesake.pseq", namesake)
    offset = np.array([0.02, 0.0, -0.05])  # the body file's sole_center in the foot link
    chest = choreo.joint_names.index("CHEST")
    assert choreo.joints[:, chest] == pytest.approx([0.0, np.radians(20.0)], abs=1e-15)
    # key 0: both links 0.05 m above the ground, level: the soles flat on z = 0 under them
    assert choreo.foot_pos[0] == pytest.approx(np.array([[0.02, 0.08, 0.0], [0.02, -0.08, 0.0]]), abs=1e-12)
    # key 1: the left link 0.1 rad pitched (about +y) at (0.05, 0.08, 0.12), in the air
    c, s = np.cos(0.1), np.sin(0.1)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert choreo.foot_pos[1, 0] == pytest.approx(np.array([0.05, 0.08, 0.12]) + rot @ offset, abs=1e-12)
    assert np.abs(choreo.foot_quat[1, 0]) == pytest.approx([np.cos(0.05), 0, np.sin(0.05), 0], abs=1e-12)
    assert choreo.contact.tolist() == [[True, True], [False, True]]


def test_sr1_walk_reads_on_the_imported_sr1(tmp_path):
    body = reference_file("choreonoid", "SR1", "SR1.body")
    out = tmp_path / "SR1.xml"
    import_body(body, out, knee_bend=20.0)
    res = hmpc("choreo", "info", body.parent / "SR1WalkPattern2.pseq", "--robot", out, "--json")
    assert res.code == 0, res.stderr
    info = res.json
    assert info["n_keyframes"] == 15  # the file's 15 keys at distinct times, 0 to 13.29 s
    assert info["duration"] == pytest.approx(13.29, abs=1e-9)
    assert [step["foot"] for step in info["lift_offs"]] == ["right", "left", "right", "left"]
