"""MuJoCo simulation of a torque-controlled robot on flat ground.

Physics steps of 0.25 ms, a control cycle of 1 ms with the joint torques held
between cycles (the paper's setting). The simulator knows nothing of controllers or
solvers: it takes torques [N m] in hmpc joint order and gives back the full state
(hmpc.robot.model.RobotState), the contact wrenches on the feet and a fall verdict.

Perturbations (`hmpc.loop.perturb`): pushes as external forces on a body's CoM (MuJoCo ``xfrc_applied``)
over the physics steps their window covers, a model error applied to the simulated links' masses, inertias
and CoMs, and scaled torque limits. The floor's friction is `SimConfig.friction`. Without them the
simulation is what it was, step for step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hmpc.errors import InputError
from hmpc.loop.perturb import ModelError, Push
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState


@dataclass(frozen=True)
class SimConfig:
    timestep: float = 0.00025  # s, physics step
    control_period: float = 0.001  # s, torques held this long
    friction: float = 1.0  # sliding friction of the floor (rubber soles on a hard floor)
    contact_timeconst: float = 0.004  # s, MuJoCo solref time constant of floor contacts (stiff, critically damped)
    gravity: float = 9.80665  # m/s^2


@dataclass
class FootWrench:
    """Total contact force [N] on one foot, in the world, and its centre of pressure [m]
    on the ground (nan where the foot carries no load)."""

    force: np.ndarray
    cop: np.ndarray


class Simulation:
    """One robot on a floor at z = 0; optionally perturbed: `pushes` (their times in this simulation's clock,
    s since `reset`), `model_error` of the simulated robot, torque limits scaled by `torque_scale`."""

    def __init__(self, robot: Robot, config: SimConfig | None = None, pushes: tuple[Push, ...] = (),
                 model_error: ModelError | None = None, torque_scale: float = 1.0):
        self.robot = robot
        self.config = config = config or SimConfig()
        steps = config.control_period / config.timestep
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError("control_period must be a whole number of physics steps")
        self.substeps = int(round(steps))
        spec = mujoco.MjSpec.from_file(str(robot.mjcf_path))
        floor = spec.worldbody.add_geom()
        floor.name, floor.type, floor.size = "floor", mujoco.mjtGeom.mjGEOM_PLANE, [0.0, 0.0, 0.05]
        floor.contype, floor.conaffinity = 1, 1
        floor.friction = [config.friction, 0.005, 0.0001]
        floor.solref = [config.contact_timeconst, 1.0]
        spec.option.timestep = config.timestep
        spec.option.gravity = [0.0, 0.0, -config.gravity]
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.floor = m.geom("floor").id
        self.foot_bodies = {side: m.body(robot.meta.feet[side].link).id for side in SIDES}
        self.base_body = m.body(robot.meta.base_link).id
        # hmpc joint order -> MuJoCo addresses in this (recompiled) model
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in robot.joint_names])
        self.dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in robot.joint_names])
        self.actuator_index = np.array([m.actuator(n).id for n in robot.joint_names])
        self.torque_limit = robot.torque_limit * torque_scale  # N m (x 1.0: exactly the limits)
        if any(p.time is None for p in pushes):
            raise ValueError("Simulation: a push needs its time (Scenario.resolved draws random ones)")
        self.pushes = tuple(pushes)
        self.push_bodies = [self._body(p.body or robot.meta.base_link, "push body") for p in self.pushes]
        self.push_force = np.zeros(3)  # N, world: the pushes' force averaged over the last control cycle
        if model_error is not None:
            self._apply_model_error(model_error)

    def _body(self, name: str, what: str) -> int:
        """The id of the body `name` (an InputError naming `what` where the robot has none)."""
        try:
            return self.model.body(name).id
        except KeyError:
            raise InputError(None, f"{what} {name!r}: not a link of {self.robot.name}") from None

    def _apply_model_error(self, error: ModelError) -> None:
        """Scale every link's mass and inertia and move its CoM (world axes at the nominal posture; a link of
        `error.links`: its own scale and an offset in its frame), then recompute MuJoCo's derived constants."""
        m = self.model
        self.reset(self.robot.nominal_state())
        overrides = {self._body(name, "model_error link"): e for name, e in error.links.items()}
        offset = np.asarray(error.com_offset, dtype=float)
        for b in range(1, m.nbody):
            link = overrides.get(b)
            scale = error.mass_scale if link is None else link.mass_scale
            shift = self.data.xmat[b].reshape(3, 3).T @ offset if link is None else np.asarray(link.com_offset)
            m.body_mass[b] *= scale
            m.body_inertia[b] *= scale
            m.body_ipos[b] += shift
        mujoco.mj_setConst(m, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self, state: RobotState) -> None:
        mujoco.mj_resetData(self.model, self.data)
        qpos, qvel = self.robot.to_mujoco(state)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)

    def step(self, torque: np.ndarray) -> None:
        """Advance one control cycle with `torque` [N m] (hmpc order), clipped to the limits."""
        self.data.ctrl[self.actuator_index] = np.clip(torque, -self.torque_limit, self.torque_limit)
        t, period = self.time, self.config.control_period
        if not any(p.time < t + period and t < p.time + p.duration for p in self.pushes):
            self.push_force = np.zeros(3)
            mujoco.mj_step(self.model, self.data, nstep=self.substeps)
            return
        impulse = np.zeros(3)
        for _ in range(self.substeps):  # a push starts and ends on physics steps
            xfrc = self.data.xfrc_applied
            xfrc[:] = 0.0
            for p, body in zip(self.pushes, self.push_bodies):
                if p.active(self.time):
                    xfrc[body, :3] += p.force
                    impulse += p.force * self.config.timestep
            mujoco.mj_step(self.model, self.data)
        self.data.xfrc_applied[:] = 0.0
        self.push_force = impulse / period

    def state(self) -> RobotState:
        """The full robot state, as the controller's feedback."""
        return self.robot.from_mujoco(self.data.qpos, self.data.qvel)

    def foot_wrenches(self) -> dict[str, FootWrench]:
        """Floor contact force on each foot and its centre of pressure."""
        m, d = self.model, self.data
        totals = {side: [np.zeros(3), np.zeros(3), 0.0] for side in SIDES}
        force6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            if self.floor not in (con.geom1, con.geom2):
                continue
            other = con.geom2 if con.geom1 == self.floor else con.geom1
            body = m.geom_bodyid[other]
            for side, foot in self.foot_bodies.items():
                if body == foot:
                    mujoco.mj_contactForce(m, d, i, force6)
                    frame = con.frame.reshape(3, 3)  # rows: normal, tangents (world)
                    f = frame.T @ force6[:3]  # force of geom1 on geom2, world
                    f = f if con.geom2 == other else -f
                    acc = totals[side]
                    acc[0] += f
                    acc[1] += f[2] * con.pos
                    acc[2] += f[2]
        out = {}
        for side, (force, moment, fz) in totals.items():
            cop = moment / fz if fz > 1e-9 else np.full(3, np.nan)
            out[side] = FootWrench(force, cop)
        return out

    def fall(self) -> str | None:
        """Why the robot has fallen (DESIGN §10), or None: the base below half its nominal
        height, or a body other than the feet touching the ground."""
        d, m = self.data, self.model
        height = float(d.xpos[self.base_body][2])
        if height < 0.5 * self.robot.meta.nominal_base_height:
            return f"base at {height:.3f} m, below half its nominal height"
        feet = set(self.foot_bodies.values())
        for i in range(d.ncon):
            con = d.contact[i]
            if self.floor in (con.geom1, con.geom2):
                other = con.geom2 if con.geom1 == self.floor else con.geom1
                body = m.geom_bodyid[other]
                if body not in feet and con.dist < 0.0:
                    return f"{m.body(body).name} touches the ground"
        return None
