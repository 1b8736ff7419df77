"""Retargeting a choreography to another robot (hmpc.choreography.retarget): joints by role with the axes' signs,
limits clipped and reported, lengths scaled by the legs' reach (the built-in dance on other robots:
tests/test_other_robots.py)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from cli import hmpc
from conftest import reference_file
from mesh_files import box_stl
from test_urdf_import import BIPED

from hmpc import choreography
from hmpc.choreography.retarget import JointNaming, Proportions, axis_signs, retarget_positions
from hmpc.robot.body_import import import_body
from hmpc.robot.model import Robot
from hmpc.robot.urdf_import import import_urdf


@pytest.fixture(scope="module")
def sr1(tmp_path_factory) -> Robot:
    body = reference_file("choreonoid", "SR1", "SR1.body")
    return Robot.load(import_body(body, tmp_path_factory.mktemp("sr1") / "SR1.xml").out)


def _yaml(path, keys: list[dict], robot: str = "humanoid32"):
    feet = {"left_foot": {"pos": [0, 0.08, 0], "rpy": [0, 0, 0], "contact": True},
            "right_foot": {"pos": [0, -0.08, 0], "rpy": [0, 0, 0], "contact": True}}
    frames = [{"time": float(i), "base": {"pos": [0, 0, 0.85], "rpy": [0, 0, 0]}, **feet, **k}
              for i, k in enumerate(keys)]
    path.write_text(yaml.safe_dump({"format": "hmpc-choreography", "version": 2, "name": path.stem, "robot": robot,
                                    "keyframes": frames}))
    return path


def test_joints_by_role_clipped_and_reported(sr1, tmp_path):
    """On SR1, humanoid32's l_shoulder_roll is LARM_SHOULDER_R (both turn about +x), a right shoulder roll of 1 rad
    is clipped to SR1's 45 degrees, a neck role SR1 lacks is dropped, and the wrists are never keyed."""
    path = _yaml(tmp_path / "arms.yaml", [{}, {"joints": {"l_shoulder_roll": 0.5, "r_shoulder_roll": 1.0,
                                                          "neck_pitch": 0.2}}])
    c = choreography.load(path, sr1)
    angle = dict(zip(c.joint_names, c.joints[1]))
    assert angle["LARM_SHOULDER_R"] == pytest.approx(0.5, abs=1e-15)
    assert angle["RARM_SHOULDER_R"] == pytest.approx(np.radians(45), abs=1e-12)
    notes = "\n".join(c.notes)
    assert "l_shoulder_roll -> LARM_SHOULDER_R" in notes and "r_shoulder_roll -> RARM_SHOULDER_R" in notes
    assert "joint RARM_SHOULDER_R clipped into its limits [-3.14, 0.785] rad in 1 key frame (by up to 0.215 rad)" \
        in notes
    assert "robot SR1 has no joint for: neck_pitch (dropped)" in notes
    assert "never keyed (held at the nominal posture): WAIST_P" in notes
    assert "lengths scaled from humanoid32 to SR1" in notes
    bad = _yaml(tmp_path / "typo.yaml", [{}, {"joints": {"l_shoulder_rol": 0.5}}])
    res = hmpc("choreo", "check", bad, "--robot", sr1.meta.path)
    assert res.code == 2 and "unknown joint 'l_shoulder_rol'" in res.stderr and str(bad) in res.stderr


def test_a_joint_about_the_negative_axis_takes_the_negative_angle(tmp_path):
    """The URDF biped's l_hip turns about -y (its axis is (0, -1, 0)): its pitch role's angle is negated; humanoid32's
    hip pitch turns about +y."""
    (tmp_path / "meshes").mkdir()
    box_stl(tmp_path / "meshes" / "foot.stl", (-0.07, -0.05, -0.06), (0.13, 0.05, -0.04))
    (tmp_path / "biped.urdf").write_text(BIPED)
    biped = Robot.load(import_urdf(tmp_path / "biped.urdf", tmp_path / "biped.xml").out)
    assert axis_signs(biped)["l_hip"] == -1.0 and axis_signs(biped)["l_knee"] == 1.0
    human = Robot.load(None)
    assert axis_signs(human)["l_hip_pitch"] == 1.0
    assert JointNaming(biped, human).resolve("l_hip_pitch") == ("l_hip", -1.0)
    assert JointNaming(biped).resolve("l_hip_pitch") == ("l_hip", -1.0)


def test_lengths_scale_by_the_legs_reach(sr1):
    """humanoid32 (legs 0.879 m from hip joint to sole, stretched) to SR1 (0.3535 + 0.3 + 0.055 m, read off
    SR1.body): s = 0.7085 / 0.879; humanoid32's nominal stance maps onto SR1's (feet 5 cm ahead of the base,
    0.09 m to the side), a foot on the floor stays on it and the travel scales by s, turned with the base."""
    human = Robot.load(None)
    assert Proportions.of(sr1).reach == pytest.approx(0.3535 + 0.3 + 0.055, abs=1e-12)
    s = (0.3535 + 0.3 + 0.055) / Proportions.of(human).reach
    yaw = 0.7
    quat = np.array([[1, 0, 0, 0], [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]], dtype=float)
    base = np.array([[0, 0, 0.879], [0.4, 0.1, 0.80]])
    turn = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    feet = np.zeros((2, 2, 3))
    feet[0, :, 1] = (0.08, -0.08)
    feet[1, :, :2] = base[1, :2] + (turn @ np.array([[0.1, 0.08], [0.0, -0.08]]).T).T
    feet[1, 1, 2] = 0.05  # the right foot lifted
    out, note = retarget_positions({"base_pos": base, "base_quat": quat, "foot_pos": feet, "surface_point": feet},
                                   human, sr1)
    assert out["base_pos"][0] == pytest.approx([0, 0, 0.7085], abs=1e-12)  # stretched to stretched
    assert out["base_pos"][1] == pytest.approx([0.4 * s, 0.1 * s, 0.80 * s], abs=1e-12)
    assert out["foot_pos"][0] == pytest.approx(np.array([[0.05, 0.09, 0], [0.05, -0.09, 0]]), abs=1e-12)
    rel = (turn.T @ (out["foot_pos"][1, :, :2] - out["base_pos"][1, :2]).T).T
    assert rel == pytest.approx(np.array([[0.05 + 0.1 * s, 0.09], [0.05, -0.09]]), abs=1e-12)
    assert out["foot_pos"][1, :, 2] == pytest.approx([0, 0.05 * s], abs=1e-15)
    assert note.startswith("lengths scaled from humanoid32 to SR1 by 0.806")


def test_a_standing_foot_stays_while_the_base_turns_over_it(sr1):
    """The base turns by 0.5 rad over both feet, which stand still, then the right foot steps: both stay where
    they stood (exactly, so the retargeted choreography keeps its stance), and the step lands where the turned base
    puts it, as if the key frame stood alone (its swing absorbs the turn)."""
    human = Robot.load(None)
    yaw = np.array([0.0, 0.25, 0.5, 0.5])
    quat = np.column_stack([np.cos(yaw / 2), np.zeros((4, 2)), np.sin(yaw / 2)])
    base = np.tile([0.0, 0.0, 0.85], (4, 1))
    feet = np.tile(np.array([[0.0, 0.08, 0.0], [0.0, -0.08, 0.0]]), (4, 1, 1))
    feet[3, 1, 0] = 0.1
    out, _ = retarget_positions({"base_pos": base, "base_quat": quat, "foot_pos": feet, "surface_point": feet},
                                human, sr1)
    assert np.all(out["foot_pos"][1:, 0] == out["foot_pos"][0, 0])
    assert np.all(out["foot_pos"][1:3, 1] == out["foot_pos"][0, 1])
    alone, _ = retarget_positions({"base_pos": base[3:], "base_quat": quat[3:], "foot_pos": feet[3:],
                                   "surface_point": feet[3:]}, human, sr1)
    assert out["foot_pos"][3, 1] == pytest.approx(alone["foot_pos"][0, 1], abs=1e-15)
    assert np.linalg.norm(out["foot_pos"][3, 0] - alone["foot_pos"][0, 0]) > 0.01  # held, not where it would be
