"""The robot object: one MJCF loaded into pinocchio and MuJoCo, with its metadata.

Conventions (the only place where they are converted):

* hmpc joint order is pinocchio's order of the actuated joints (MJCF document order).
* `RobotState` is hmpc's state: base position p [m] and quaternion (w, x, y, z) of the
  base link in the world, base linear velocity v [m/s] of the base origin and base
  angular velocity omega [rad/s], both in the **world** frame, joint angles theta [rad]
  and rates dtheta [rad/s] in hmpc order.
* pinocchio's free flyer: q = (p, x, y, z, w, theta), v = (R^T v, R^T omega, dtheta)
  (local frame).
* MuJoCo's free joint: qpos = (p, w, x, y, z, theta), qvel = (v, R^T omega, dtheta)
  (world linear, local angular velocity).
"""

from __future__ import annotations

import re
from functools import cached_property
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from hmpc.errors import InputError
from hmpc.robot.meta import SIDES, RobotMeta, metadata_path_for
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_to_matrix

DEFAULT_ROBOT = "humanoid32"


def robots_dir() -> Path:
    """The folder of the registered robots (the `robots` package data)."""
    return Path(str(resources.files("robots")))


def registered_robots() -> list[str]:
    return sorted(p.name[: -len(".robot.yaml")] for p in robots_dir().glob("*.robot.yaml"))


class Robot:
    """A humanoid: pinocchio model (numeric reference), MuJoCo model, metadata and maps."""

    def __init__(self, meta: RobotMeta):
        self.meta = meta
        self.mjcf_path = meta.mjcf
        self.mj_model = _load_mujoco(self.mjcf_path)  # first: its XML errors read best
        self.pin_model = _load_pinocchio(self.mjcf_path)
        pm = self.pin_model
        if pm.njoints < 2 or pm.joints[1].shortname() != "JointModelFreeFlyer":
            raise InputError(self.mjcf_path, "the root body must have a free joint")
        self.joint_names: list[str] = [pm.names[j] for j in range(2, pm.njoints)]
        for j in range(2, pm.njoints):
            if pm.joints[j].nq != 1 or pm.joints[j].nv != 1:
                raise InputError(self.mjcf_path, f"joint {pm.names[j]!r} is not a revolute (hinge) joint")
        self.n_dof = len(self.joint_names)
        self.index = {name: i for i, name in enumerate(self.joint_names)}
        # MuJoCo addresses of each hmpc joint (intp: numpy's own index type, four times cheaper to index with)
        m = self.mj_model
        self.mj_qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.joint_names], dtype=np.intp)
        self.mj_dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in self.joint_names], dtype=np.intp)
        self.mj_actuator_index = self._actuator_map()
        self._check_meta()

    # ---- loading -------------------------------------------------------------------
    @classmethod
    def load(cls, spec: str | Path | None = None) -> Robot:
        """Load by registered name, MJCF path or metadata path (None: the default robot)."""
        return cls(RobotMeta.load(resolve_metadata(spec)))

    def _check_meta(self) -> None:
        meta, m, where = self.meta, self.mj_model, self.meta.path
        body_names = {m.body(i).name for i in range(m.nbody)}
        if meta.base_link not in body_names:
            raise InputError(where, f"base link {meta.base_link!r} is not a body of {self.mjcf_path.name}")
        for side in SIDES:
            foot = meta.feet[side]
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, foot.frame) < 0:
                raise InputError(where, f"{side} foot frame {foot.frame!r} is not a site of {self.mjcf_path.name}")
        for group, joints in meta.groups.items():
            for j in joints:
                if j not in self.index:
                    raise InputError(where, f"group {group}: {j!r} is not a joint of {self.mjcf_path.name}")
        for j in list(meta.choreonoid_ids) + list(meta.nominal_joints) + list(meta.roles.values()):
            if j not in self.index:
                raise InputError(where, f"{j!r} is not a joint of {self.mjcf_path.name}")
        ids = list(meta.choreonoid_ids.values())
        if len(set(ids)) != len(ids):
            raise InputError(where, "choreonoid_ids repeat an id")

    def _actuator_map(self) -> np.ndarray:
        """Actuator index of each hmpc joint (-1 where a joint has none)."""
        m = self.mj_model
        out = -np.ones(self.n_dof, dtype=int)
        for a in range(m.nu):
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                name = m.joint(m.actuator_trnid[a, 0]).name
                if name in self.index:
                    out[self.index[name]] = a
        return out

    # ---- figures ------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.meta.name

    @cached_property
    def mass(self) -> float:
        return float(sum(self.pin_model.inertias[j].mass for j in range(self.pin_model.njoints)))

    def subtree_mass(self, joint_name: str) -> float:
        """Mass [kg] moved by a joint (the bodies of its subtree)."""
        pm = self.pin_model
        j0 = pm.getJointId(joint_name)
        return float(sum(pm.inertias[j].mass for j in pm.subtrees[j0]))

    @cached_property
    def limb_mass(self) -> dict[str, float]:
        """Mass [kg] of each arm and leg: the subtree of the limb's first joint (0 for a robot without it)."""
        groups = {"arm": self.meta.arms, "leg": self.meta.legs}
        return {
            f"{side}_{limb}": self.subtree_mass(groups[limb][side][0]) if groups[limb][side] else 0.0
            for limb in ("arm", "leg")
            for side in SIDES
        }

    @cached_property
    def joint_damping(self) -> np.ndarray:
        """Viscous damping [N m s/rad] of each joint (pinocchio's model, after the free flyer's 6)."""
        return np.array(self.pin_model.damping[6:])

    @cached_property
    def torque_limit(self) -> np.ndarray:
        """Torque limit [N m] of each joint (inf where the MJCF sets none)."""
        m = self.mj_model
        out = np.full(self.n_dof, np.inf)
        for i, a in enumerate(self.mj_actuator_index):
            if a >= 0 and m.actuator_ctrllimited[a]:
                out[i] = float(np.max(np.abs(m.actuator_ctrlrange[a])) * abs(m.actuator_gear[a, 0]))
        return out

    @cached_property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint angle limits [rad] in hmpc order (inf where unlimited)."""
        m = self.mj_model
        lo, hi = np.full(self.n_dof, -np.inf), np.full(self.n_dof, np.inf)
        for i, n in enumerate(self.joint_names):
            jid = m.joint(n).id
            if m.jnt_limited[jid]:
                lo[i], hi[i] = m.jnt_range[jid]
        return lo, hi

    def choreonoid_index(self) -> dict[int, int]:
        """hmpc joint index of each Choreonoid joint id."""
        return {cid: self.index[name] for name, cid in self.meta.choreonoid_ids.items()}

    def nominal_theta(self) -> np.ndarray:
        theta = np.zeros(self.n_dof)
        for name, value in self.meta.nominal_joints.items():
            theta[self.index[name]] = value
        return theta

    def nominal_state(self) -> RobotState:
        """Standing in the nominal posture, base above the origin, soles on z = 0."""
        return RobotState(
            pos=np.array([0.0, 0.0, self.meta.nominal_base_height]),
            quat=np.array([1.0, 0.0, 0.0, 0.0]),
            theta=self.nominal_theta(),
        )

    @cached_property
    def cd_length_scale(self) -> float:
        """The CD-MPC's length scale l [m] (`formulations.common.Scales`): the metadata's `scales.cd_length`
        where given (humanoid32: 0.9, the value its weights were tuned with), else the world height of the
        CoM in the nominal state."""
        if self.meta.cd_length_scale is not None:
            return self.meta.cd_length_scale
        q, _ = self.to_pinocchio(self.nominal_state())
        return float(pin.centerOfMass(self.pin_model, self.pin_model.createData(), q)[2])

    @cached_property
    def sole_frames(self) -> dict[str, int]:
        """The pinocchio frame id of each foot's sole frame, by side."""
        return {side: self.pin_model.getFrameId(self.meta.feet[side].frame) for side in SIDES}

    @cached_property
    def _sole_data(self) -> pin.Data:
        return self.pin_model.createData()

    def sole_positions(self, state: RobotState) -> np.ndarray:
        """(2, 3) [m, world]: the sole frames' origins (left, right) of `state`, by pinocchio's kinematics (one data
        object of this robot: not for concurrent calls)."""
        data = self._sole_data
        q, _ = self.to_pinocchio(state)
        pin.framesForwardKinematics(self.pin_model, data, q)
        return np.array([data.oMf[self.sole_frames[side]].translation for side in SIDES])

    # ---- the free-flyer conventions -------------------------------------------------
    def to_pinocchio(self, s: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of pinocchio from an hmpc state."""
        w, x, y, z = s.quat / np.linalg.norm(s.quat)
        rot_t = s.rot.T
        q = np.concatenate([s.pos, [x, y, z, w], s.theta])
        v = np.concatenate([rot_t @ s.vel, rot_t @ s.omega, s.dtheta])
        return q, v

    def from_pinocchio(self, q: np.ndarray, v: np.ndarray) -> RobotState:
        x, y, z, w = q[3:7]
        quat = np.array([w, x, y, z])
        rot = quat_to_matrix(quat)
        return RobotState(q[:3].copy(), quat, q[7:].copy(), rot @ v[:3], rot @ v[3:6], v[6:].copy())

    def to_mujoco(self, s: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) of MuJoCo from an hmpc state."""
        m = self.mj_model
        qpos, qvel = np.zeros(m.nq), np.zeros(m.nv)
        qpos[:3], qpos[3:7] = s.pos, s.quat / np.linalg.norm(s.quat)
        qvel[:3], qvel[3:6] = s.vel, s.rot.T @ s.omega
        qpos[self.mj_qpos_index] = s.theta
        qvel[self.mj_dof_index] = s.dtheta
        return qpos, qvel

    def from_mujoco(self, qpos: np.ndarray, qvel: np.ndarray) -> RobotState:
        """An hmpc state of MuJoCo's (qpos, qvel) (float64 arrays, as MjData has them), sharing no memory with them
        (the control loop's feedback: one copy of each part, the joints by one fancy index)."""
        quat = qpos[3:7].copy()
        return RobotState(qpos[:3].copy(), quat, qpos[self.mj_qpos_index], qvel[:3].copy(),
                          quat_to_matrix(quat) @ qvel[3:6], qvel[self.mj_dof_index])


def resolve_metadata(spec: str | Path | None) -> Path:
    """The metadata path of a ROBOT argument: registered name, MJCF path or metadata path."""
    if spec is None:
        spec = DEFAULT_ROBOT
    text = str(spec)
    path = Path(text)
    if text.endswith((".yaml", ".yml")):
        if not path.is_file():
            raise InputError(path, "no such robot metadata file")
        return path
    if text.endswith(".xml"):
        if not path.is_file():
            raise InputError(path, "no such MJCF file")
        meta = metadata_path_for(path)
        if not meta.is_file():
            raise InputError(
                path, f"no robot metadata beside it (expected {meta.name}; `hmpc robot import-body` writes one)"
            )
        return meta
    if re.fullmatch(r"[A-Za-z0-9_\-]+", text):
        meta = robots_dir() / f"{text}.robot.yaml"
        if meta.is_file():
            return meta
        known = ", ".join(registered_robots())
        raise InputError(None, f"unknown robot {text!r} (registered: {known}; or give an MJCF or metadata path)")
    raise InputError(path, "not a robot: give a registered name, an .xml MJCF or a .robot.yaml metadata file")


def _first_line(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return " ".join(lines[:2]) if lines else type(exc).__name__


def _load_mujoco(path: Path) -> mujoco.MjModel:
    if not path.is_file():
        raise InputError(path, "no such MJCF file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise InputError(path, f"MuJoCo cannot load it: {_first_line(exc)}") from None


def _load_pinocchio(path: Path) -> pin.Model:
    if not path.is_file():
        raise InputError(path, "no such MJCF file")
    try:
        return pin.buildModelFromMJCF(str(path))
    except Exception as exc:  # pinocchio raises plain RuntimeError / ValueError variants
        raise InputError(path, f"pinocchio cannot load it: {_first_line(exc)}") from None
