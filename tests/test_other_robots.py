"""Robots other than humanoid32 dance from their metadata alone: Choreonoid's SR1 (130.8 kg, hips roll-pitch-yaw,
7-joint arms) imported from its .body file walks its own walk pattern to the end (skipped without ../shared)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from cli import hmpc
from conftest import reference_file

from hmpc import choreography
from hmpc.loop.sim import foot_assembly
from hmpc.robot.model import Robot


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
