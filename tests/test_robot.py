"""The default robot, the robot loader and the free-flyer conventions."""

from __future__ import annotations

import shutil

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import REPO, reference_file

from hmpc.errors import InputError
from hmpc.robot.check import check_robot, random_states
from hmpc.robot.meta import metadata_path_for
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_to_matrix


def test_layout_and_mass(robot):
    meta = robot.meta
    assert robot.n_dof == 32
    assert len(meta.torso) == 2 and len(meta.head) == 2
    assert all(len(meta.arms[s]) == 8 and len(meta.legs[s]) == 6 for s in ("left", "right"))
    grouped = meta.torso + meta.head + sum(meta.arms.values(), []) + sum(meta.legs.values(), [])
    assert sorted(grouped) == sorted(robot.joint_names)
    assert robot.mass == pytest.approx(57.32, abs=1e-9)
    # the paper: each arm about 13 %, each leg about 14 % of the mass (RHP-S1: 13.8 %, 14.3 %)
    for side in ("left", "right"):
        assert robot.limb_mass[f"{side}_arm"] / robot.mass == pytest.approx(0.138, abs=0.001)
        assert robot.limb_mass[f"{side}_leg"] / robot.mass == pytest.approx(0.143, abs=0.001)
    # Choreonoid ids: a permutation of 0..31
    assert sorted(meta.choreonoid_ids.values()) == list(range(32))


def test_actuation_limits_and_drive(robot):
    lo, hi = robot.joint_limits
    assert np.all(np.isfinite(lo)) and np.all(lo < hi)
    for side in ("l", "r"):
        assert lo[robot.index[f"{side}_knee"]] == 0.0  # knees stretch fully
    m = robot.mj_model
    assert m.nu == 32 and np.all(robot.mj_actuator_index >= 0)
    assert np.all(m.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED)  # torque motors
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)
    assert np.all(np.isfinite(robot.torque_limit)) and np.all(robot.torque_limit >= 20.0)
    assert np.all(m.dof_armature[6:] > 0.0) and np.all(m.dof_damping[6:] > 0.0)
    # pinocchio reads the same armature from the same file
    assert np.allclose(robot.pin_model.armature[6:], m.dof_armature[robot.mj_dof_index])


def test_committed_files_match_builder(tmp_path):
    from robots import humanoid32

    xml, meta = humanoid32.write(tmp_path)
    assert xml.read_text() == (REPO / "robots" / xml.name).read_text()
    assert meta.read_text() == (REPO / "robots" / meta.name).read_text()


def test_soles_follow_reference_cop_range(robot):
    cfg = yaml.safe_load(reference_file("dymp_mpc_config", "poseseq.yaml").read_text())
    for side in ("left", "right"):
        x0, x1, y0, y1 = robot.meta.feet[side].sole
        assert (x0, y0) == pytest.approx(cfg["flat_contact_cop_min"][:2])
        assert (x1, y1) == pytest.approx(cfg["flat_contact_cop_max"][:2])
        # the collision box of the foot spans exactly that rectangle, its bottom at the sole frame
        m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
        d.qpos[:], _ = robot.to_mujoco(robot.nominal_state())
        mujoco.mj_forward(m, d)
        gid = m.geom(f"{side[0]}_sole_box").id
        site = m.site(robot.meta.feet[side].frame).id
        half = m.geom_size[gid]
        centre = d.site_xmat[site].reshape(3, 3).T @ (d.geom_xpos[gid] - d.site_xpos[site])
        assert centre[:2] - half[:2] == pytest.approx([x0, y0], abs=1e-12)
        assert centre[:2] + half[:2] == pytest.approx([x1, y1], abs=1e-12)
        assert centre[2] - half[2] == pytest.approx(0.0, abs=1e-12)


def test_nominal_posture_stands_flat(robot):
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    d.qpos[:], d.qvel[:] = robot.to_mujoco(robot.nominal_state())
    mujoco.mj_forward(m, d)
    for side in ("left", "right"):
        site = m.site(robot.meta.feet[side].frame).id
        assert d.site_xpos[site][2] == pytest.approx(0.0, abs=1e-12)
        assert d.site_xmat[site].reshape(3, 3) == pytest.approx(np.eye(3), abs=1e-12)
    lo, hi = robot.joint_limits
    theta = robot.nominal_theta()
    assert np.all((lo <= theta) & (theta <= hi))


def test_symbolic_kinematics_against_pinocchio_and_mujoco(robot):
    report = check_robot(robot, samples=20, seed=1)
    expected = {"com", "foot_pose", "foot_velocity", "centroidal_momentum", "composite_inertia",
                "local_angular_momentum", "momentum_decomposition", "com_jacobian", "foot_jacobian",
                "state_conversion"}
    assert set(report["max_err"]) == expected
    for name, err in report["max_err"].items():
        assert err <= 1e-8, name


def test_free_flyer_conventions_by_integration(robot):
    """Independent of hmpc's code paths: a short step of each simulator's own integrator
    moves the base as hmpc's world-frame velocities say."""
    dt = 1e-7
    for s in random_states(robot, 5, seed=3):
        q, v = robot.to_pinocchio(s)
        q1 = pin.integrate(robot.pin_model, q, v * dt)
        qpos, qvel = robot.to_mujoco(s)
        qpos1 = qpos.copy()
        mujoco.mj_integratePos(robot.mj_model, qpos1, qvel, dt)
        for new in (robot.from_pinocchio(q1, v), robot.from_mujoco(qpos1, qvel)):
            assert (new.pos - s.pos) / dt == pytest.approx(s.vel, abs=1e-6)
            # R1 = exp(omega_world dt) R0  =>  (R1 R0^T - I)/dt = skew(omega_world)
            skew = (new.rot @ s.rot.T - np.eye(3)) / dt
            assert np.array([skew[2, 1], skew[0, 2], skew[1, 0]]) == pytest.approx(s.omega, abs=1e-5)
            assert (new.theta - s.theta) / dt == pytest.approx(s.dtheta, abs=1e-6)


def test_quaternion_matrix_matches_mujoco():
    rng = np.random.default_rng(0)
    for _ in range(10):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        assert quat_to_matrix(quat) == pytest.approx(mat.reshape(3, 3), abs=1e-15)


def test_load_by_name_mjcf_and_metadata(robot):
    by_xml = Robot.load(robot.mjcf_path)
    by_meta = Robot.load(metadata_path_for(robot.mjcf_path))
    for other in (by_xml, by_meta):
        assert other.joint_names == robot.joint_names and other.mass == robot.mass


def _copy_robot(tmp_path, robot):
    xml = tmp_path / "bot.xml"
    shutil.copy(robot.mjcf_path, xml)
    meta = robot.meta.to_dict() | {"mjcf": "bot.xml"}
    metadata_path_for(xml).write_text(yaml.safe_dump(meta))
    return xml


@pytest.mark.parametrize("damage, problem", [
    (lambda xml: xml.write_text("<mujoco><worldbody><body"), "MuJoCo cannot load it"),
    (lambda xml: xml.write_text(xml.read_text().replace('mass="18.8"', 'mass="-18.8"')), "MuJoCo cannot load it"),
    (lambda xml: xml.unlink(), "no such MJCF file"),
    (lambda xml: metadata_path_for(xml).write_text("name: [unclosed"), "YAML syntax error"),
    (lambda xml: metadata_path_for(xml).write_text("name: bot\n"), "missing key"),
    (lambda xml: metadata_path_for(xml).unlink(), "no robot metadata beside it"),
    (lambda xml: metadata_path_for(xml).write_text(metadata_path_for(xml).read_text().replace("l_sole", "l_nose")),
     "is not a site"),
])
def test_bad_robot_input(tmp_path, robot, damage, problem):
    xml = _copy_robot(tmp_path, robot)
    damage(xml)
    with pytest.raises(InputError) as info:
        Robot.load(xml if "metadata beside" in problem or "no such" in problem else metadata_path_for(xml))
    text = str(info.value)
    assert problem in text and "\n" not in text and str(tmp_path) in text


def test_cd_length_scale_from_metadata_or_the_nominal_com(tmp_path, robot):
    assert robot.cd_length_scale == 0.9  # humanoid32's metadata: the scale its CD-MPC weights were tuned with
    xml = _copy_robot(tmp_path, robot)
    meta = yaml.safe_load(metadata_path_for(xml).read_text())
    del meta["scales"]
    metadata_path_for(xml).write_text(yaml.safe_dump(meta))
    derived = Robot.load(xml)
    # the nominal CoM height by MuJoCo (an independent model): the root body's subtree CoM, soles on z = 0
    m, d = derived.mj_model, mujoco.MjData(derived.mj_model)
    d.qpos[:], _ = derived.to_mujoco(derived.nominal_state())
    mujoco.mj_forward(m, d)
    assert derived.cd_length_scale == pytest.approx(d.subtree_com[1][2], abs=1e-12)
    assert 0.85 < derived.cd_length_scale < 1.0  # about a 1.7 m humanoid's CoM
    meta["scales"] = {"cd_length": -1}
    metadata_path_for(xml).write_text(yaml.safe_dump(meta))
    with pytest.raises(InputError, match="scales.cd_length must be a length > 0 m"):
        Robot.load(xml)


def test_unknown_robot_name():
    with pytest.raises(InputError, match="unknown robot 'no_such_bot'"):
        Robot.load("no_such_bot")


def test_state_defaults():
    s = RobotState([0, 0, 1], [1, 0, 0, 0], np.zeros(3))
    assert s.dtheta.shape == (3,) and np.array_equal(s.rot, np.eye(3))
