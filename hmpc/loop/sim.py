"""MuJoCo simulation of a torque-controlled robot on flat ground, and on terrain.

Physics steps of 0.25 ms, a control cycle of 1 ms with the joint torques held
between cycles (the paper's setting). The simulator knows nothing of controllers or
solvers: it takes torques [N m] in hmpc joint order and gives back the full state
(hmpc.robot.model.RobotState), the contact wrenches on the feet and a fall verdict.

Perturbations (`hmpc.loop.perturb`): pushes as external forces on a body's CoM (MuJoCo ``xfrc_applied``)
over the physics steps their window covers, a model error applied to the simulated links' masses, inertias
and CoMs, and scaled torque limits. The floor's friction is `SimConfig.friction`. Without them the
simulation is what it was, step for step.

Terrain (`hmpc.loop.terrain`): the contact surfaces of a choreography that are not the floor become static boxes
of the world body (`terrain0`, ...), with the floor's contact stiffness and the surface's friction. The feet may
stand on them; any other body touching one is a fall, as on the floor. Without terrain (none given, or only the
floor) the model is the flat-ground one, bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from hmpc.errors import InputError
from hmpc.loop.perturb import ModelError, Push
from hmpc.loop.terrain import Surface, TerrainBox, add_terrain, sole_extent, terrain_boxes
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState

_FACETS = np.arange(4)  # the facet forces of a pyramidal condim-3 contact, from its efc_address
_PYRAMIDAL = int(mujoco.mjtCone.mjCONE_PYRAMIDAL)


@dataclass(frozen=True)
class SimConfig:
    timestep: float = 0.00025  # s, physics step
    control_period: float = 0.001  # s, torques held this long
    friction: float = 1.0  # sliding friction of the floor (rubber soles on a hard floor)
    contact_timeconst: float = 0.004  # s, MuJoCo solref time constant of floor contacts (stiff, critically damped)
    gravity: float = 9.80665  # m/s^2


@dataclass
class FootWrench:
    """Total contact force [N] on one foot from the ground (floor and terrain), in the world, and its centre of
    pressure [m, world]: the contact points weighted by their normal forces, on the surface's plane when the foot
    touches one surface (nan where the foot carries no load)."""

    force: np.ndarray
    cop: np.ndarray


def contact_pairs(model: mujoco.MjModel, ground: np.ndarray, feet: list[int]) -> np.ndarray:
    """What a contact between geom1 = g and geom2 = h is, as a table (ngeom, ngeom) int8 of codes: the ground
    (geoms where `ground` is true) under foot j (the body `feet[j]`) as geom2: j, as geom1: len(feet) + j; the
    ground touching another body's geom: 2 len(feet); anything else: -1."""
    n = len(feet)
    foot = np.full(model.ngeom, -1)
    for j, body in enumerate(feet):
        foot[model.geom_bodyid == body] = j
    other = ~ground & (model.geom_bodyid > 0) & (foot < 0)  # a geom of the robot that is not a foot's
    g, h = np.meshgrid(np.arange(model.ngeom), np.arange(model.ngeom), indexing="ij")
    code = np.full((model.ngeom, model.ngeom), -1, dtype=np.int8)
    code[(ground[g] & other[h]) | (other[g] & ground[h])] = 2 * n
    under = ground[g] & (foot[h] >= 0)
    code[under] = foot[h][under]
    over = (foot[g] >= 0) & ground[h]
    code[over] = n + foot[g][over]
    return code


def scene_spec(robot: Robot, config: SimConfig, terrain: Iterable[Surface] = ()) -> tuple[mujoco.MjSpec,
                                                                                         list[TerrainBox]]:
    """The MuJoCo scene of a run, uncompiled: `robot`'s MJCF, the floor plane z = 0 (geom "floor"), the physics
    options of `config` and a box for every surface of `terrain` that is not the floor (`hmpc.loop.terrain`,
    sized for the robot's soles); with the boxes added."""
    spec = mujoco.MjSpec.from_file(str(robot.mjcf_path))
    floor = add_floor(spec, config)
    boxes = terrain_boxes(terrain, sole_extent(robot.meta.feet[side].sole for side in SIDES))
    add_terrain(spec, boxes, floor.solref)
    spec.option.timestep = config.timestep
    spec.option.gravity = [0.0, 0.0, -config.gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return spec, boxes


def add_floor(spec: mujoco.MjSpec, config: SimConfig) -> mujoco.MjsGeom:
    """The floor plane z = 0 (geom "floor" of the world body) with `config`'s friction and contact stiffness."""
    floor = spec.worldbody.add_geom()
    floor.name, floor.type, floor.size = "floor", mujoco.mjtGeom.mjGEOM_PLANE, [0.0, 0.0, 0.05]
    floor.contype, floor.conaffinity = 1, 1
    floor.friction = [config.friction, 0.005, 0.0001]
    floor.solref = [config.contact_timeconst, 1.0]
    return floor


class Simulation:
    """One robot on a floor at z = 0 and the `terrain` surfaces (`hmpc.loop.terrain.Surface`s, e.g. a
    choreography's `surfaces()`; the floor among them is skipped) as boxes; optionally perturbed: `pushes` (their
    times in this simulation's clock, s since `reset`), `model_error` of the simulated robot, torque limits scaled
    by `torque_scale`."""

    def __init__(self, robot: Robot, config: SimConfig | None = None, pushes: tuple[Push, ...] = (),
                 model_error: ModelError | None = None, torque_scale: float = 1.0, terrain: Iterable[Surface] = ()):
        self.robot = robot
        self.config = config = config or SimConfig()
        steps = config.control_period / config.timestep
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError("control_period must be a whole number of physics steps")
        self.substeps = int(round(steps))
        spec, self.terrain = scene_spec(robot, config, terrain)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.floor = m.geom("floor").id
        self.terrain_geoms = [m.geom(f"terrain{i}").id for i in range(len(self.terrain))]
        self.foot_bodies = {side: m.body(robot.meta.feet[side].link).id for side in SIDES}
        ground = np.zeros(m.ngeom, dtype=bool)
        ground[[self.floor, *self.terrain_geoms]] = True
        self._pair = contact_pairs(m, ground, [self.foot_bodies[side] for side in SIDES])
        codes = np.arange(2 * len(SIDES) + 2)  # tables by code: codes 0 .. 2 n, then -1 (indexed as the last)
        self._on_foot = codes < 2 * len(SIDES)
        self._sign = np.where(codes >= len(SIDES), -1.0, 1.0)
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
        """Ground contact force on each foot and its centre of pressure (`FootWrench`), from all contacts at
        once: what `mujoco.mj_contactForce` gives for each, vectorized."""
        con, n_feet = self.data.contact, len(SIDES)
        geom = con.geom[: self.data.ncon]
        code = self._pair[geom[:, 0], geom[:, 1]]
        idx = np.flatnonzero(self._on_foot[code])
        code = code[idx]
        local = contact_forces(self.model, self.data, idx)  # contact frame: normal, tangents
        # rows of the frame: normal, tangents (world); the force of geom1 on geom2, then on the foot
        f = np.einsum("kj,kji->ki", local, con.frame[idx].reshape(-1, 3, 3))
        f *= self._sign[code, None]
        sums = np.zeros((n_feet, 7))  # force, normal force x position, normal force
        np.add.at(sums, code % n_feet, np.concatenate([f, local[:, :1] * con.pos[idx], local[:, :1]], axis=1))
        out = {}
        for j, side in enumerate(SIDES):
            fn = sums[j, 6]
            out[side] = FootWrench(sums[j, :3], sums[j, 3:6] / fn if fn > 1e-9 else np.full(3, np.nan))
        return out

    def fall(self) -> str | None:
        """Why the robot has fallen (DESIGN §10), or None: the base below half its nominal
        height, or a body other than the feet touching the ground (the floor or a terrain box)."""
        d, m = self.data, self.model
        height = float(d.xpos[self.base_body][2])
        if height < 0.5 * self.robot.meta.nominal_base_height:
            return f"base at {height:.3f} m, below half its nominal height"
        n = d.ncon
        geom = d.contact.geom[:n]
        touching = (self._pair[geom[:, 0], geom[:, 1]] == 2 * len(SIDES)) & (d.contact.dist[:n] < 0.0)
        if not touching.any():
            return None
        g1, g2 = geom[int(np.argmax(touching))]
        ground, other = (g1, g2) if m.geom_bodyid[g1] == 0 else (g2, g1)
        where = "the ground" if ground == self.floor else f"the terrain ({m.geom(ground).name})"
        return f"{m.body(m.geom_bodyid[other]).name} touches {where}"


def contact_forces(model: mujoco.MjModel, data: mujoco.MjData, idx: np.ndarray) -> np.ndarray:
    """The forces (k, 3) [N] of the contacts `idx` in their contact frames (normal, first and second tangent),
    as `mujoco.mj_contactForce` gives them: where all are the usual contacts (pyramidal cone, condim 3, among
    the constraints), decoded here from their facet forces at once (normal: the facets' sum; tangent j:
    (f_2j - f_2j+1) mu_j, in MuJoCo's order of operations); else contact by contact by mj_contactForce."""
    con = data.contact
    adr, dim = con.efc_address[idx], con.dim[idx]
    if model.opt.cone == _PYRAMIDAL and (dim == 3).all() and (adr >= 0).all():
        facets = data.efc_force[adr[:, None] + _FACETS]
        out = np.empty((len(idx), 3))
        out[:, 0] = facets.sum(1)
        out[:, 1:] = (facets[:, 0::2] - facets[:, 1::2]) * con.friction[idx, :2]
        return out
    out, force6 = np.zeros((len(idx), 3)), np.zeros(6)
    for row, i in enumerate(idx):
        mujoco.mj_contactForce(model, data, int(i), force6)
        out[row] = force6[:3]
    return out
