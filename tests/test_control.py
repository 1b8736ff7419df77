"""Inverse dynamics against MuJoCo's forward dynamics (an independent implementation)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hmpc.loop.control import InverseDynamics, Wrench
from hmpc.robot.check import random_states


def test_mujoco_reproduces_the_commanded_motion(robot):
    """MuJoCo, pushed by the torques and by the same wrenches on the feet, accelerates the
    joints as desired and the CoM as the centroidal dynamics says: (sum f)/m + g."""
    rng = np.random.default_rng(7)
    ctrl = InverseDynamics(robot)
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    gravity = m.opt.gravity.copy()
    for state in random_states(robot, 10, seed=5):
        state.dtheta *= 0.3
        ddtheta = rng.normal(scale=2.0, size=robot.n_dof)
        wrenches = {side: Wrench(rng.normal(scale=[30, 30, 250]), rng.normal(scale=5.0, size=3))
                    for side in ("left", "right")}
        cmd = ctrl.command(state, ddtheta, wrenches)
        assert not cmd.saturated
        d.qpos[:], d.qvel[:] = robot.to_mujoco(state)
        d.ctrl[:] = 0.0
        d.ctrl[robot.mj_actuator_index] = cmd.tau
        d.xfrc_applied[:] = 0.0
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for side, w in wrenches.items():
            body = m.body(robot.meta.feet[side].link).id
            site = m.site(robot.meta.feet[side].frame).id
            lever = d.site_xpos[site] - d.xipos[body]  # xfrc_applied acts at the body CoM
            d.xfrc_applied[body, :3] = w.force
            d.xfrc_applied[body, 3:] = w.moment + np.cross(lever, w.force)
        mujoco.mj_forward(m, d)
        assert d.qacc[robot.mj_dof_index] == pytest.approx(ddtheta, abs=1e-8)
        # CoM acceleration from MuJoCo: the time derivative of the CoM velocity, by finite differences
        com_acc = _com_acceleration(m, d)
        expected = sum(w.force for w in wrenches.values()) / robot.mass + gravity
        assert com_acc == pytest.approx(expected, abs=1e-5)


def _com_acceleration(m: mujoco.MjModel, d: mujoco.MjData, h: float = 1e-6) -> np.ndarray:
    """d/dt of the CoM velocity along the current acceleration (central differences)."""
    vels = []
    for sign in (-1.0, 1.0):
        e = mujoco.MjData(m)
        e.qpos[:] = d.qpos
        mujoco.mj_integratePos(m, e.qpos, d.qvel + 0.5 * sign * h * d.qacc, sign * h)
        e.qvel[:] = d.qvel + sign * h * d.qacc
        mujoco.mj_forward(m, e)
        mujoco.mj_subtreeVel(m, e)
        vels.append(e.subtree_linvel[1].copy())
    return (vels[1] - vels[0]) / (2.0 * h)


def test_torques_are_clipped(robot):
    ctrl = InverseDynamics(robot)
    state = robot.nominal_state()
    cmd = ctrl.command(state, np.full(robot.n_dof, 1e4), {})
    assert cmd.saturated and np.all(np.abs(cmd.tau) <= robot.torque_limit)
