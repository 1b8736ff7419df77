"""A choreography written for one robot danced by another: joints by role, lengths by size (docs/choreography.md).

* **Joints.** A key frame names a joint of the robot, else a role (`hmpc.robot.roles`) the robot's metadata gives
  one of its joints, else a joint of the choreography's own robot (its ``robot:`` field, where hmpc can load it)
  through that robot's role. A role's angle turns about the role's base axis (x, y, z at the zero posture); a joint
  that turns about the negative axis takes the negative angle, on either robot. Roles the robot has no joint for,
  angles beyond its joint limits (clipped) and joints the choreography never keys are noted.
* **Lengths.** Where the choreography's robot is another, its positions scale by s = the ratio of the legs'
  reaches: the base's travel and its height above the hips, and each foot's offset from the base (in the base's
  heading frame) from its nominal one (`retarget_positions`). A foot on the floor stays on it, and a foot that
  stands still stands still.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from hmpc.robot.meta import SIDES
from hmpc.robot.roles import vocabulary
from hmpc.rotations import quat_to_matrix

VOCABULARY = frozenset(vocabulary())
AXES = {"roll": 0, "pitch": 1, "yaw": 2, "knee": 1, "toe": 1}  # a role's base axis, by its last word


def axis_signs(robot) -> dict[str, float]:
    """+1 or -1 for every joint with a role (`RobotMeta.role_joints`): whether its axis points along the role's base
    axis or against it at the zero posture (base at the identity); +1 for roles without an axis (the hand)."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    base = d.xmat[m.body(robot.meta.base_link).id].reshape(3, 3)
    signs = {}
    for role, joint in robot.meta.role_joints.items():
        axis = AXES.get(role.rsplit("_", 1)[-1])
        world = d.xaxis[m.joint(joint).id]
        signs[joint] = 1.0 if axis is None else float(np.sign(base[:, axis] @ world) or 1.0)
    return signs


@dataclass
class JointNaming:
    """How the joint names of a choreography map onto `robot`'s joints, where it was written for `source` (a Robot,
    or None: the same robot, or one hmpc cannot load)."""

    robot: object
    source: object | None = None
    lacking: list[str] = field(default_factory=list)  # names with no joint on the robot, in first-seen order
    by_role: dict[str, str] = field(default_factory=dict)  # name -> joint, where taken through a role

    def __post_init__(self):
        meta = self.robot.meta
        self._roles = meta.role_joints
        self._signs = axis_signs(self.robot)
        self._source_roles, self._source_signs = {}, {}
        if self.source is not None:
            self._source_roles = {joint: role for role, joint in self.source.meta.role_joints.items()}
            self._source_signs = axis_signs(self.source)

    def resolve(self, name: str) -> tuple[str, float] | None:
        """(the robot's joint, the factor its angle takes) of a choreography's joint name; None where it names a
        role, or a joint of the source robot, that the robot has no joint for (recorded in `lacking`). KeyError
        where it names none of these."""
        if name in self.robot.index and self.source is None:
            return name, 1.0
        role, sign = name, 1.0
        if name in self._source_roles:
            role, sign = self._source_roles[name], self._source_signs.get(name, 1.0)
        elif name in self.robot.index:
            return name, 1.0
        elif name not in VOCABULARY:
            raise KeyError(name)
        joint = self._roles.get(role)
        if joint is None:
            if name not in self.lacking:
                self.lacking.append(name)
            return None
        if joint != name:
            self.by_role[name] = joint
        return joint, sign * self._signs.get(joint, 1.0)

    def notes(self, names: list[str], keyed: set[str]) -> list[str]:
        """What the naming did: joints taken by role, names the robot lacks, and (where anything was retargeted) the
        robot's joints among `names` that the choreography never keys."""
        out = []
        if self.by_role:
            out.append("joints by role: " + ", ".join(f"{a} -> {b}" for a, b in self.by_role.items()))
        if self.lacking:
            out.append(f"robot {self.robot.name} has no joint for: {', '.join(self.lacking)} (dropped)")
        never = [n for n in names if n not in keyed]
        if (self.by_role or self.lacking or self.source is not None) and never:
            out.append(f"never keyed (held at the nominal posture): {', '.join(never)}")
        return out


def clip_to_limits(joints: np.ndarray, names: list[str], robot) -> tuple[np.ndarray, list[str]]:
    """Key-frame angles (K, J) [rad] of joints `names` clipped into the robot's joint limits, and a note per joint
    clipped (in how many key frames, by how much at most)."""
    lo, hi = robot.joint_limits
    idx = [robot.index[n] for n in names]
    clipped = np.clip(joints, lo[idx], hi[idx])
    notes = []
    for j in np.flatnonzero(np.any(clipped != joints, axis=0)):
        rows = np.flatnonzero(clipped[:, j] != joints[:, j])
        worst = float(np.max(np.abs(clipped[rows, j] - joints[rows, j])))
        notes.append(f"joint {names[j]} clipped into its limits [{lo[idx[j]]:.3g}, {hi[idx[j]]:.3g}] rad in "
                     f"{len(rows)} key frame{'s' * (len(rows) != 1)} (by up to {worst:.3g} rad)")
    return clipped, notes


@dataclass(frozen=True)
class Proportions:
    """A robot's lengths for retargeting [m]: the leg's reach (the height of the first hip joint over the sole at the
    zero posture, where humanoids' legs are stretched: URDF's and Choreonoid's convention), the base's height over
    that hip joint, and each sole's horizontal offset from the base (2, 2) in the nominal state."""

    reach: float
    base_over_hip: float
    feet: np.ndarray

    @classmethod
    def of(cls, robot) -> Proportions:
        m = robot.mj_model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)  # the zero posture, the base at the origin
        hips = [d.xanchor[m.joint(robot.meta.legs[side][0]).id][2] for side in SIDES]
        soles = [d.site_xpos[m.site(robot.meta.feet[side].frame).id][2] for side in SIDES]
        reach = float(np.mean(hips) - np.mean(soles))
        base_over_hip = float(d.xpos[m.body(robot.meta.base_link).id][2] - np.mean(hips))
        state = robot.nominal_state()
        feet = robot.sole_positions(state)[:, :2] - state.pos[:2]
        return cls(reach, base_over_hip, feet)


STILL = 1e-9  # m: a foot whose key positions differ by no more stands still (as `Choreography.stance` reads them)


def retarget_positions(arrays: dict[str, np.ndarray], source, robot) -> tuple[dict[str, np.ndarray], str]:
    """The key frames' base and foot positions (and the surface points under the feet) of a choreography of
    `source` scaled to `robot`, and a note saying by how much. With s the ratio of the legs' reaches
    (`Proportions`): the base's horizontal travel scales by s and its hip height (the base height less its height
    over the hip) by s; each foot's horizontal offset from the base, in the base's heading frame, keeps the robot's
    nominal offset plus s times the source's deviation from its own; foot heights scale by s (a foot on the floor
    stays on it). A foot that stands still from one key frame to the next in the source stands still in the result
    (where it was at the first of them): the nominal offset turns with the base, so a base that turns over a
    standing foot would otherwise slide it by (1 - s) times the turn, and a sliding foot is no stance.
    `arrays`: base_pos (K, 3), base_quat (K, 4), foot_pos (K, 2, 3), surface_point (K, 2, 3)."""
    src, dst = Proportions.of(source), Proportions.of(robot)
    s = dst.reach / src.reach
    base = np.asarray(arrays["base_pos"], dtype=float)
    yaw = _heading(np.asarray(arrays["base_quat"], dtype=float))[:, :2, :2]  # (K, 2, 2) rotations about z
    new_base = np.column_stack([s * base[:, :2], dst.base_over_hip + s * (base[:, 2] - src.base_over_hip)])
    feet = np.asarray(arrays["foot_pos"], dtype=float)
    new_feet = np.empty_like(feet)
    for i in range(len(SIDES)):
        rel = np.einsum("kji,kj->ki", yaw, feet[:, i, :2] - base[:, :2])  # in the heading frame
        new_rel = dst.feet[i] + s * (rel - src.feet[i])
        new_feet[:, i, :2] = new_base[:, :2] + np.einsum("kij,kj->ki", yaw, new_rel)
        new_feet[:, i, 2] = s * feet[:, i, 2]
        for k in np.flatnonzero(np.abs(np.diff(feet[:, i], axis=0)).max(-1) <= STILL):
            new_feet[k + 1, i] = new_feet[k, i]
    out = dict(arrays, base_pos=new_base, foot_pos=new_feet,
               surface_point=new_feet + s * (np.asarray(arrays["surface_point"], dtype=float) - feet))
    return out, (f"lengths scaled from {source.name} to {robot.name} by {s:.4g}, the ratio of their legs' reach "
                 f"({src.reach:.4g} -> {dst.reach:.4g} m)")


def _heading(quat: np.ndarray) -> np.ndarray:
    """Rotations about z (K, 3, 3) by the heading (yaw of the x axis) of base orientations (K, 4)."""
    r = quat_to_matrix(quat)
    psi = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    c, s = np.cos(psi), np.sin(psi)
    out = np.zeros((len(psi), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out
