"""Robots other than humanoid32 dance from their metadata alone: Choreonoid's SR1 (130.8 kg, hips roll-pitch-yaw,
7-joint arms) imported from its .body file walks its own walk pattern to the end (skipped without ../shared), and
Unitree's G1 (33.3 kg, 29 joints, hips pitch-roll-yaw, no closed-form leg IK) imported from the URDF of
example-robot-data (the `robots` extra; skipped without it) dances the built-in dance, retargeted by role."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import mujoco
import numpy as np
import pytest
from cli import hmpc
from conftest import reference_file

from hmpc import choreography
from hmpc.choreography.retarget import retarget_positions
from hmpc.loop.sim import foot_assembly
from hmpc.robot.check import check_robot
from hmpc.robot.leg_ik import LegIK
from hmpc.robot.model import Robot
from hmpc.robot.urdf_import import import_urdf


def example_robot(relative: str) -> Path:
    """A file of example-robot-data's robots folder, or skip the test where the package is not installed."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[robots]')")
    path = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")) / relative
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path


@pytest.fixture(scope="module")
def g1(tmp_path_factory) -> Robot:
    urdf = example_robot("g1_description/urdf/g1_29dof_rev_1_0.urdf")
    return Robot.load(import_urdf(urdf, tmp_path_factory.mktemp("g1") / "g1.xml").out)


def test_g1_imports_from_its_urdf(g1):
    """29 joints, the mass of the URDF's links (summed here from the file), the feet, legs and roles inferred, and
    the symbolic kinematics agreeing with pinocchio and MuJoCo."""
    urdf = example_robot("g1_description/urdf/g1_29dof_rev_1_0.urdf")
    masses = [float(m.get("value")) for m in ET.parse(urdf).getroot().iter("mass")]
    assert g1.n_dof == 29 and g1.mass == pytest.approx(sum(masses), abs=1e-9)
    assert (g1.meta.feet["left"].link, g1.meta.feet["right"].link) == ("left_ankle_roll_link", "right_ankle_roll_link")
    roles = g1.meta.roles
    assert (roles["l_hip_pitch"], roles["l_knee"], roles["r_ankle_roll"], roles["l_elbow_pitch"]) == \
        ("left_hip_pitch_joint", "left_knee_joint", "right_ankle_roll_joint", "left_elbow_joint")
    report = check_robot(g1, samples=4, seed=3)
    assert max(report["max_err"].values()) < 1e-8


def test_leg_ik_bends_a_stretched_knee_the_way_its_range_allows(g1):
    """G1's knees are stretched at its nominal posture (0 rad, range -0.087 to 2.88 rad) and its legs have no closed
    form: Newton from the guess (the knee bent by +0.3 rad) finds the forward knee within the limits, at the first
    key pose of the built-in dance retargeted to G1 (standing 98 % stretched). From the stretched nominal, Newton
    found the knee bent backward, beyond its limit."""
    ik = LegIK(g1)
    human = Robot.load(None)
    feet = np.array([[[0, 0.08, 0], [0, -0.08, 0]]])
    pose, _ = retarget_positions({"base_pos": np.array([[0, 0, 0.865]]), "base_quat": np.array([[1.0, 0, 0, 0]]),
                                  "foot_pos": feet, "surface_point": feet}, human, g1)
    for i, side in enumerate(("left", "right")):
        knee = g1.meta.legs[side].index(g1.meta.roles[f"{side[0]}_knee"])
        res = ik.solve(side, pose["base_pos"][0], np.eye(3), pose["foot_pos"][0, i], np.eye(3))
        assert res.reachable and res.within_limits and res.residual < 1e-9 and res.theta[knee] > 0.05
        stretched = ik.solve(side, pose["base_pos"][0], np.eye(3), pose["foot_pos"][0, i], np.eye(3),
                             guess=g1.nominal_theta()[[g1.index[n] for n in g1.meta.legs[side]]])
        assert not stretched.within_limits


@pytest.mark.slow
def test_g1_dances_part1_of_the_builtin_dance(g1, tmp_path):
    """Part 1 written for humanoid32 (57 kg, legs 0.879 m), retargeted to G1 (33 kg, legs 0.689 m), its first 8 s
    (the arms' swings and the first three steps; the whole 10.6 s dance too, docs/status.md): no fall, the CoM within
    2 cm RMS of the reference, the ZMP in the support polygon 99 % of the time."""
    res = hmpc("dance", "part1", "--robot", g1.meta.path, "--duration", 8, "--out", tmp_path / "run", "--no-figures",
               "--quiet", "--json")
    assert res.code == 0, res.stderr
    summary = res.json
    assert not summary["fell"] and summary["sim_time"] == pytest.approx(8.0, abs=2e-3)
    assert summary["com_rms_err"] < 0.02 and summary["zmp_in_support"] > 0.99


def test_the_builtin_dance_keeps_its_contacts_on_g1(g1, robot):
    """Retargeted, the built-in dance has humanoid32's contact schedule: each foot free, flat, toe or heel over the
    same intervals, and standing still over the same ones (a stance foot the retargeting slid would be a swing foot,
    and a double stance a flight)."""
    ours, theirs = choreography.load("dance", robot), choreography.load("dance", g1)
    assert np.array_equal(ours.times, theirs.times)
    assert np.array_equal(ours.interval_kinds(), theirs.interval_kinds())
    assert np.array_equal(ours.stance(), theirs.stance())


def test_a_foot_is_its_link_and_the_ankle_links_at_its_origin(robot):
    """humanoid32's ankle turns roll then pitch about one point: the foot is the pitch link and the roll link
    between; the shank (0.4 m above) is not."""
    m = robot.mj_model
    for side in ("l", "r"):
        bodies = foot_assembly(m, m.body(f"{side}_ankle_pitch_link").id)
        assert [m.body(b).name for b in bodies] == [f"{side}_ankle_pitch_link", f"{side}_ankle_roll_link"]
        assert np.linalg.norm(m.body_pos[m.body(f"{side}_ankle_roll_link").id]) > 0.1


@pytest.mark.slow
def test_sr1_walks_its_walk_pattern(tmp_path):
    """SR1WalkPattern2: 13.29 s, four steps, key intervals of up to 3 s (split into CD-MPC stages of at most 5 T),
    the default torque limits of the import. It walks to the end; the measured soles end where the choreography
    puts them, to 2 cm (MuJoCo's soft contacts let stance feet creep by millimetres a step); the CoM follows the
    CD-MPC plan to 1 cm RMS and the ZMP stays in the support polygon."""
    body = reference_file("choreonoid", "SR1", "SR1.body")
    walk = body.parent / "SR1WalkPattern2.pseq"
    out = tmp_path / "SR1.xml"
    assert hmpc("robot", "import-body", body, "-o", out).code == 0
    res = hmpc("dance", walk, "--robot", out, "--out", tmp_path / "run", "--no-figures", "--quiet", "--json")
    assert res.code == 0, res.stderr
    summary = res.json
    assert not summary["fell"] and summary["sim_time"] == pytest.approx(13.29, abs=2e-3)
    assert summary["com_rms_err_cd"] < 0.01 and summary["zmp_in_support"] > 0.99
    assert summary["torque_saturation_share"] < 0.01
    robot = Robot.load(out)
    walk_c = choreography.load(walk, robot)
    log = np.load(tmp_path / "run" / "log.npz")
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    d.qpos[:7] = np.concatenate([log["base_pos"][-1], log["base_quat"][-1]])
    d.qpos[[m.jnt_qposadr[m.joint(n).id] for n in robot.joint_names]] = log["theta"][-1]
    mujoco.mj_kinematics(m, d)
    for i, side in enumerate(("left", "right")):
        sole = d.site_xpos[m.site(robot.meta.feet[side].frame).id]
        assert np.linalg.norm(sole[:2] - walk_c.foot_pos[-1, i, :2]) < 0.02, side
