"""Self-check of a robot: hmpc's symbolic kinematics against pinocchio and MuJoCo.

At random configurations and velocities (joint angles inside their limits, random
base poses and twists) every quantity is evaluated three ways where the references
allow: by hmpc.robot.kinematics (CasADi), by pinocchio, and by MuJoCo. The worst absolute
error over the samples is reported per quantity, in SI units.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from hmpc.robot.kinematics import SymbolicKinematics
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_to_matrix


def random_states(robot: Robot, count: int, seed: int = 0) -> list[RobotState]:
    """Random states: joint angles uniform within limits (±pi where unlimited), base
    position within 1 m, uniform random base rotation, velocities ~ N(0, 1) SI."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_limits
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    states = []
    for _ in range(count):
        quat = rng.normal(size=4)
        states.append(RobotState(
            pos=rng.uniform(-1.0, 1.0, 3), quat=quat / np.linalg.norm(quat),
            theta=rng.uniform(lo, hi), vel=rng.normal(size=3), omega=rng.normal(size=3),
            dtheta=rng.normal(size=robot.n_dof),
        ))
    return states


def _err(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size != b.size:
        raise ValueError(f"comparing {a.shape} with {b.shape}")
    return float(np.max(np.abs(a.ravel() - b.ravel())))


class _Worst:
    """Running maximum of named errors."""

    def __init__(self) -> None:
        self.max: dict[str, float] = {}

    def add(self, name: str, a, b) -> None:
        self.max[name] = max(self.max.get(name, 0.0), _err(a, b))


def mujoco_composite_inertia(model: mujoco.MjModel, data: mujoco.MjData, com: np.ndarray) -> np.ndarray:
    """Composite inertia about `com` [kg m^2], world axes, from MuJoCo's body frames."""
    acc = np.zeros((3, 3))
    for b in range(1, model.nbody):
        rot = data.ximat[b].reshape(3, 3)
        d = data.xipos[b] - com
        acc += rot @ np.diag(model.body_inertia[b]) @ rot.T + model.body_mass[b] * (d @ d * np.eye(3) - np.outer(d, d))
    return acc


def check_robot(robot: Robot, samples: int = 20, seed: int = 0) -> dict:
    """Compare symbolic, pinocchio and MuJoCo quantities; return the check report."""
    fns = SymbolicKinematics(robot).functions()
    pm, pd = robot.pin_model, robot.pin_model.createData()
    mm, md = robot.mj_model, mujoco.MjData(robot.mj_model)
    root_body = mm.body(robot.meta.base_link).id
    foot_frames = robot.sole_frames
    foot_sites = {s: mm.site(robot.meta.feet[s].frame).id for s in SIDES}
    worst = _Worst()
    for s in random_states(robot, samples, seed):
        q, v = robot.to_pinocchio(s)
        args = (s.pos, s.quat, s.theta)
        vargs = args + (s.vel, s.omega, s.dtheta)

        # -- pinocchio
        pin.forwardKinematics(pm, pd, q, v)
        pin.updateFramePlacements(pm, pd)
        com_pin = pin.centerOfMass(pm, pd, q, v)
        pin.ccrba(pm, pd, q, v)
        hg = pd.hg.copy()
        ig = pd.Ig.inertia.copy()
        sym_com = np.array(fns["com"](*args)).ravel()
        worst.add("com", sym_com, com_pin)
        worst.add("centroidal_momentum", np.concatenate(
            [np.array(x).ravel() for x in fns["centroidal_momentum"](*vargs)]), np.concatenate([hg.linear, hg.angular]))
        sym_inertia = np.array(fns["composite_inertia"](s.quat, s.theta))
        worst.add("composite_inertia", sym_inertia, ig)
        poses = fns["foot_pose"](*args)
        twists = fns["foot_velocity"](*vargs)
        jacs = fns["jacobians"](*args)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        worst.add("com_jacobian", jacs[0], pin.jacobianCenterOfMass(pm, pd, q)[:, 6:])
        for i, side in enumerate(SIDES):
            placement = pd.oMf[foot_frames[side]]
            worst.add("foot_pose", poses[2 * i], placement.translation)
            worst.add("foot_pose", poses[2 * i + 1], placement.rotation)
            twist = pin.getFrameVelocity(pm, pd, foot_frames[side], pin.LOCAL_WORLD_ALIGNED)
            worst.add("foot_velocity", twists[2 * i], twist.linear)
            worst.add("foot_velocity", twists[2 * i + 1], twist.angular)
            jac = pin.getFrameJacobian(pm, pd, foot_frames[side], pin.LOCAL_WORLD_ALIGNED)
            worst.add("foot_jacobian", jacs[1 + i], jac[:3, 6:])

        # local angular momentum: pinocchio with the base at rest at the identity
        q0, v0 = robot.to_pinocchio(RobotState(np.zeros(3), [1, 0, 0, 0], s.theta, dtheta=s.dtheta))
        pin.computeCentroidalMomentum(pm, pd, q0, v0)
        l_hat = np.array(fns["local_angular_momentum"](s.theta, s.dtheta)).ravel()
        worst.add("local_angular_momentum", l_hat, pd.hg.angular)
        # eq. (2): L = I omega + R L_hat, against pinocchio's full centroidal momentum
        worst.add("momentum_decomposition", sym_inertia @ s.omega + quat_to_matrix(s.quat) @ l_hat, hg.angular)

        # -- MuJoCo
        md.qpos[:], md.qvel[:] = robot.to_mujoco(s)
        mujoco.mj_forward(mm, md)
        mujoco.mj_subtreeVel(mm, md)
        worst.add("com", sym_com, md.subtree_com[root_body])
        mj_h = np.concatenate([md.subtree_linvel[root_body] * robot.mass, md.subtree_angmom[root_body]])
        worst.add("centroidal_momentum", np.concatenate(
            [np.array(x).ravel() for x in fns["centroidal_momentum"](*vargs)]), mj_h)
        worst.add("composite_inertia", sym_inertia, mujoco_composite_inertia(mm, md, md.subtree_com[root_body]))
        for i, side in enumerate(SIDES):
            sid = foot_sites[side]
            worst.add("foot_pose", poses[2 * i], md.site_xpos[sid])
            worst.add("foot_pose", poses[2 * i + 1], md.site_xmat[sid].reshape(3, 3))
            res = np.zeros(6)
            mujoco.mj_objectVelocity(mm, md, mujoco.mjtObj.mjOBJ_SITE, sid, res, 0)
            worst.add("foot_velocity", twists[2 * i], res[3:])
            worst.add("foot_velocity", twists[2 * i + 1], res[:3])
        # the free-flyer conventions round-trip through both simulators' layouts
        back_pin = robot.from_pinocchio(q, v)
        back_mj = robot.from_mujoco(md.qpos, md.qvel)
        for back in (back_pin, back_mj):
            worst.add("state_conversion", np.concatenate([back.pos, back.quat, back.theta, back.vel, back.omega,
                                                          back.dtheta]),
                      np.concatenate([s.pos, s.quat, s.theta, s.vel, s.omega, s.dtheta]))
    return {"robot": robot.name, "samples": samples, "seed": seed, "max_err": worst.max}
