"""The MuJoCo simulation: stepping, contact wrenches and fall detection."""

from __future__ import annotations

import numpy as np
import pytest

from hmpc.loop.sim import SimConfig, Simulation


def _stand(robot, seconds: float):
    """Hold the nominal posture with a joint PD servo (test scaffolding, not the controller)."""
    sim = Simulation(robot)
    sim.reset(robot.nominal_state())
    theta0 = robot.nominal_theta()
    legs = [robot.index[j] for side in ("left", "right") for j in robot.meta.legs[side]]
    kp, kd = np.full(robot.n_dof, 300.0), np.full(robot.n_dof, 10.0)
    kp[legs], kd[legs] = 3000.0, 60.0
    forces, cops, coms = [], [], []
    for _ in range(int(round(seconds / sim.config.control_period))):
        s = sim.state()
        sim.step(kp * (theta0 - s.theta) - kd * s.dtheta)
        w = sim.foot_wrenches()
        total = w["left"].force + w["right"].force
        forces.append(total)
        cops.append((w["left"].cop * w["left"].force[2] + w["right"].cop * w["right"].force[2]) / total[2])
        coms.append(sim.data.subtree_com[sim.base_body].copy())
    return sim, np.array(forces), np.array(cops), np.array(coms)


def test_control_cycle_is_four_physics_steps(robot):
    sim = Simulation(robot)
    sim.reset(robot.nominal_state())
    assert sim.substeps == 4 and sim.model.opt.timestep == 0.00025
    sim.step(np.zeros(robot.n_dof))
    assert sim.time == pytest.approx(0.001, abs=1e-15)
    with pytest.raises(ValueError):
        Simulation(robot, SimConfig(control_period=0.0011))


def test_standing_robot_carries_its_weight_over_its_cop(robot):
    sim, forces, cops, coms = _stand(robot, 3.0)
    assert sim.fall() is None
    # the servo leaves a slow sway (about 1 s period, CoP swinging by cm): average over
    # the last 2 s, after the landing transient
    late = slice(1000, None)
    weight = robot.mass * sim.config.gravity
    assert forces[late, 2].mean() == pytest.approx(weight, rel=1e-3)
    # static balance: the centre of pressure is under the centre of mass
    assert np.abs(cops[late, :2].mean(0) - coms[late, :2].mean(0)).max() < 2e-3
    # the centre of pressure lies on the ground
    assert np.abs(cops[late, 2]).max() < 1e-3


def test_torques_are_clipped_to_the_limits(robot):
    sim = Simulation(robot)
    sim.reset(robot.nominal_state())
    sim.step(np.full(robot.n_dof, 1e6))
    assert np.array_equal(sim.data.ctrl[sim.actuator_index], robot.torque_limit)


def test_a_control_cycle_is_mujocos_substeps_one_by_one_bit_for_bit(robot):
    """`Simulation.step` (one mj_step of nstep = 4, the torques clipped by np.minimum/np.maximum) against the plain
    way: np.clip, four mj_step calls; the states equal exactly over 200 cycles of torques beyond and within the
    limits, and the state read back as the feedback shares no memory with MuJoCo's arrays."""
    import mujoco

    sim = Simulation(robot)
    sim.reset(robot.nominal_state())
    m, ref = sim.model, mujoco.MjData(sim.model)
    mujoco.mj_copyData(ref, m, sim.data)
    rng = np.random.default_rng(5)
    for _ in range(200):
        tau = rng.normal(size=robot.n_dof) * 1.5 * robot.torque_limit
        sim.step(tau)
        ref.ctrl[sim.actuator_index] = np.clip(tau, -robot.torque_limit, robot.torque_limit)
        for _ in range(4):
            mujoco.mj_step(m, ref)
    assert np.array_equal(sim.data.qpos, ref.qpos) and np.array_equal(sim.data.qvel, ref.qvel)
    state = sim.state()
    for part in (state.pos, state.quat, state.theta, state.vel, state.omega, state.dtheta):
        assert not np.shares_memory(part, sim.data.qpos) and not np.shares_memory(part, sim.data.qvel)


def test_a_limp_robot_falls_and_says_why(robot):
    sim = Simulation(robot)
    sim.reset(robot.nominal_state())
    reason = None
    for _ in range(3000):
        sim.step(np.zeros(robot.n_dof))
        reason = sim.fall()
        if reason:
            break
    assert reason is not None and ("touches the ground" in reason or "below half" in reason)
    assert sim.time < 3.0
