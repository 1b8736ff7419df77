"""MuJoCo simulation of a torque-controlled robot on flat ground, and on terrain.

Physics steps of 0.25 ms, a control cycle of 1 ms with the joint torques held
between cycles (the paper's setting). The simulator knows nothing of controllers or
solvers: it takes torques [N m] in hmpc joint order and gives back the full state
(hmpc.robot.model.RobotState), the contact wrenches on the feet and a fall verdict.

Perturbations (`hmpc.loop.perturb`): pushes as external forces on a body's CoM (MuJoCo ``xfrc_applied``)
over the physics steps their window covers, a model error applied to the simulated links' masses, inertias
and CoMs, and scaled torque limits. Without them the simulation is what it was, step for step.

The ground (floor and terrain) has contact priority: its friction and contact stiffness (`SimConfig`) are every
foot contact's, whatever the robot's geoms say (MuJoCo would otherwise take the larger friction and mix the
stiffnesses, so a floor less slippery than the soles' friction had no effect).

Terrain (`hmpc.loop.terrain`): the contact surfaces of a choreography that are not the floor become static boxes
of the world body (`terrain0`, ...), with the floor's contact stiffness and the surface's friction. The feet may
stand on them; any other body touching one is a fall, as on the floor. Without terrain (none given, or only the
floor) the model is the flat-ground one, bit for bit.
"""

from __future__ import annotations

import ctypes as ct
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hmpc.errors import InputError
from hmpc.loop.perturb import ModelError, Push
from hmpc.loop.terrain import Surface, TerrainBox, add_terrain, sole_extent, terrain_boxes
from hmpc.native.build import DEFAULT_FLAGS, compile_source
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState


@dataclass(frozen=True)
class SimConfig:
    timestep: float = 0.00025  # s, physics step
    control_period: float = 0.001  # s, torques held this long
    friction: float = 1.0  # sliding friction of the floor (rubber soles on a hard floor)
    # s, MuJoCo solref time constant of ground contacts (critically damped); the value contacts have had since the
    # first runs, when MuJoCo mixed the floor's 0.004 with the robot geoms' default 0.02
    contact_timeconst: float = 0.012
    gravity: float = 9.80665  # m/s^2


@dataclass
class FootWrench:
    """Total contact force [N] on one foot from the ground (floor and terrain), in the world, and its centre of
    pressure [m, world]: the contact points weighted by their normal forces, on the surface's plane when the foot
    touches one surface (nan where the foot carries no load)."""

    force: np.ndarray
    cop: np.ndarray


def foot_assembly(model: mujoco.MjModel, foot: int, tol: float = 1e-3) -> list[int]:
    """The bodies of a foot: the foot link `foot` and the ancestors that share its origin (within `tol` [m] at
    every joint angle: each one's offset in its parent is below tol), the intermediate links of an ankle whose
    axes intersect. Their shapes sit at the sole (SR1's ankle-pitch link: 5 mm above it), so their ground contacts
    are the foot's, not a fall."""
    bodies = [foot]
    while np.linalg.norm(model.body_pos[bodies[-1]]) < tol and model.body_parentid[bodies[-1]] > 0:
        bodies.append(int(model.body_parentid[bodies[-1]]))
    return bodies


def contact_pairs(model: mujoco.MjModel, ground: np.ndarray, feet: list[list[int]]) -> np.ndarray:
    """What a contact between geom1 = g and geom2 = h is, as a table (ngeom, ngeom) int8 of codes: the ground
    (geoms where `ground` is true) under foot j (a body of `feet[j]`, `foot_assembly`) as geom2: j, as geom1:
    len(feet) + j; the ground touching another body's geom: 2 len(feet); anything else: -1."""
    n = len(feet)
    foot = np.full(model.ngeom, -1)
    for j, bodies in enumerate(feet):
        foot[np.isin(model.geom_bodyid, bodies)] = j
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
    floor.contype, floor.conaffinity, floor.priority = 1, 1, 1  # the ground's contact parameters count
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
        self._pair = contact_pairs(m, ground, [foot_assembly(m, self.foot_bodies[side]) for side in SIDES])
        self._contacts = contacts_library()
        self._wrench = np.zeros((len(SIDES), 7))  # hmpc_foot_wrenches' output: force, CoP, normal force per foot
        self._wrench_args = (ct.c_void_p(struct_address(m)), ct.c_void_p(struct_address(self.data)),
                             ct.c_void_p(self._pair.ctypes.data), ct.c_int(len(SIDES)),
                             ct.c_void_p(self._wrench.ctypes.data))
        self.base_body = m.body(robot.meta.base_link).id
        # hmpc joint order -> MuJoCo addresses in this (recompiled) model (intp: numpy's own index type)
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in robot.joint_names], dtype=np.intp)
        self.dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in robot.joint_names], dtype=np.intp)
        self.actuator_index = np.array([m.actuator(n).id for n in robot.joint_names], dtype=np.intp)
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
        limit = self.torque_limit
        self.data.ctrl[self.actuator_index] = np.minimum(np.maximum(torque, -limit), limit)  # np.clip, cheaper
        t, period = self.time, self.config.control_period
        if not self.pushes or not any(p.time < t + period and t < p.time + p.duration for p in self.pushes):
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
        """Ground contact force on each foot and its centre of pressure (`FootWrench`, by side)."""
        forces, cops = self.foot_wrench_arrays()
        return {side: FootWrench(forces[j].copy(), cops[j].copy()) for j, side in enumerate(SIDES)}

    def foot_wrench_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """`foot_wrenches` as arrays (left, right), the control loop's record: forces (2, 3) [N, world] and
        centres of pressure (2, 3) [m, world; nan without load], mj_contactForce over the contacts in one native
        call (`contacts_library`). Views of one buffer, overwritten by the next call: copy what is kept."""
        self._contacts.hmpc_foot_wrenches(*self._wrench_args)
        return self._wrench[:, :3], self._wrench[:, 3:6]

    def fall(self) -> str | None:
        """Why the robot has fallen (DESIGN §10), or None: the base below half its nominal
        height, or a body other than the feet touching the ground (the floor or a terrain box)."""
        d, m = self.data, self.model
        height = float(d.xpos[self.base_body][2])
        if height < 0.5 * self.robot.meta.nominal_base_height:
            return f"base at {height:.3f} m, below half its nominal height"
        i = self._contacts.hmpc_body_on_ground(*self._wrench_args[:4])
        if i < 0:
            return None
        g1, g2 = d.contact.geom[i]
        ground, other = (g1, g2) if m.geom_bodyid[g1] == 0 else (g2, g1)
        where = "the ground" if ground == self.floor else f"the terrain ({m.geom(ground).name})"
        return f"{m.body(m.geom_bodyid[other]).name} touches {where}"


CONTACTS_C = r"""
#include <math.h>
#include <string.h>
#include <mujoco/mujoco.h>

/* pair[g1 * ngeom + g2]: what a contact between geom1 = g1 and geom2 = g2 is (hmpc.loop.sim.contact_pairs):
   the ground under foot j as geom2: j, as geom1: nfeet + j; the ground and another body: 2 nfeet; else -1. */
static int code(const mjModel* m, const mjContact* con, const signed char* pair) {
  if (con->geom[0] < 0 || con->geom[1] < 0) return -1;  /* a flex */
  return pair[con->geom[0] * m->ngeom + con->geom[1]];
}

/* The ground contacts of each foot j: out[7 j .. 7 j + 2] their force on the foot [N, world], out[7 j + 3 ..
   7 j + 5] their points weighted by their normal forces, over the normal forces' sum (the centre of pressure [m,
   world]; NAN where the sum is 1e-9 N or less), out[7 j + 6] that sum [N]; mj_contactForce for each, in contact
   order. */
int hmpc_foot_wrenches(const mjModel* m, const mjData* d, const signed char* pair, int nfeet, double* out) {
  mjtNum f6[6];
  memset(out, 0, sizeof(double) * 7 * nfeet);
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* con = d->contact + i;
    int c = code(m, con, pair);
    if (c < 0 || c >= 2 * nfeet) continue;
    mj_contactForce(m, d, i, f6);
    double* acc = out + 7 * (c % nfeet);
    for (int k = 0; k < 3; k++) {
      double f = con->frame[k] * f6[0] + con->frame[3 + k] * f6[1] + con->frame[6 + k] * f6[2];
      acc[k] += c < nfeet ? f : -f;  /* the force of geom1 on geom2, turned into the force on the foot */
      acc[3 + k] += f6[0] * con->pos[k];
    }
    acc[6] += f6[0];
  }
  for (int j = 0; j < nfeet; j++) {
    double* acc = out + 7 * j;
    for (int k = 3; k < 6; k++) acc[k] = acc[6] > 1e-9 ? acc[k] / acc[6] : NAN;
  }
  return 0;
}

/* The first contact in which the ground touches a body other than the feet (penetrating: dist < 0), or -1. */
int hmpc_body_on_ground(const mjModel* m, const mjData* d, const signed char* pair, int nfeet) {
  for (int i = 0; i < d->ncon; i++)
    if (code(m, d->contact + i, pair) == 2 * nfeet && d->contact[i].dist < 0) return i;
  return -1;
}
"""


def struct_address(obj: mujoco.MjModel | mujoco.MjData) -> int:
    """The address of the C struct behind a MuJoCo binding object: the bindings' `_address`, their one way of
    handing the struct to other C code (a third-party attribute, not a private member of ours)."""
    return int(getattr(obj, "_address"))  # noqa: B009 (the layer test forbids obj._name: meant for ours)


def contacts_library() -> ct.PyDLL:
    """`CONTACTS_C` compiled against the installed MuJoCo's headers and library (cached, `hmpc.native.build`)
    and loaded (keeping the GIL: calls of microseconds)."""
    with _LOCK:
        if _LIBRARY:
            return _LIBRARY[0]
        root = Path(mujoco.__file__).parent
        shared = sorted(root.glob("libmujoco.so*"))
        if not shared:
            raise RuntimeError(f"no libmujoco.so in {root}")
        flags = (*DEFAULT_FLAGS, "-ffp-contract=off", f"-I{root / 'include'}")
        libraries = (f"-L{root}", f"-l:{shared[0].name}", f"-Wl,-rpath,{root}", "-lm")
        path, _ = compile_source(CONTACTS_C, "hmpc_contacts", flags, key=(mujoco.__version__,), libraries=libraries)
        lib = ct.PyDLL(str(path))
        common = [ct.c_void_p, ct.c_void_p, ct.c_void_p, ct.c_int]  # model, data, pair table, number of feet
        for fn, args in ((lib.hmpc_foot_wrenches, [*common, ct.c_void_p]), (lib.hmpc_body_on_ground, common)):
            fn.restype, fn.argtypes = ct.c_int, args
        _LIBRARY.append(lib)
        return lib


_LOCK = threading.Lock()
_LIBRARY: list[ct.PyDLL] = []
