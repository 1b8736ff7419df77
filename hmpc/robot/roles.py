"""Joint roles: one vocabulary for what the joints of any humanoid do, so that a choreography
written for one robot can be retargeted by role to another.

A role is a side prefix (``l_``, ``r_``; none for the torso and neck), a place and, for most
places, the axis the joint turns about at the zero posture in the base frame (x forward, y left,
z up): roll (x), pitch (y) or yaw (z). `vocabulary` lists every role; docs/robots.md explains it.

`infer_roles` reads the roles off the limb groups and the geometry at the zero posture:

* legs (hip to foot): the knee is the pitch joint farthest from both ends of the leg (the first
  joint and the foot); joints before it are ``hip_*``, joints after it near the ankle are
  ``ankle_*``, a pitch joint beyond the ankle is the ``toe``;
* arms (shoulder to hand): the elbow is the pitch joint farthest from both ends (the first and the
  last joint); joints before it are ``shoulder_*``, joints at the elbow after it ``elbow_*``, the
  joints at the next place (the wrist) ``wrist_*``, the first joint beyond the wrist the ``hand``;
* the torso joints above the arms and head are ``torso_*``, the head's ``neck_*``.

"Near" means within `PLACE` times the limb's length. A joint whose axis is not within
`ALIGNED_DEG` of x, y or z, or that repeats a role of its place, gets no role (the notes say so).
"""

from __future__ import annotations

import numpy as np

from hmpc.robot.meta import SIDES
from hmpc.robot.spec import RobotSpec, link_poses

AXIS_NAMES = ("roll", "pitch", "yaw")  # about the base x, y, z axes at the zero posture
ALIGNED_DEG = 20.0  # [deg] largest angle between a joint axis and the base axis it is named after
PLACE = 0.1  # joints closer than this fraction of the limb's length sit at one place (hip, ankle, ...)
MIN_BEND_ARM = 0.2  # a knee or elbow lies at least this fraction of the limb's length from both ends
PREFIX = {"left": "l_", "right": "r_"}

PLACES = {  # place -> the axes it is named with (None: no axis in the name)
    "torso": AXIS_NAMES, "neck": AXIS_NAMES,
    "shoulder": AXIS_NAMES, "elbow": AXIS_NAMES, "wrist": AXIS_NAMES, "hand": None,
    "hip": AXIS_NAMES, "knee": None, "ankle": AXIS_NAMES, "toe": None,
}
SIDED = ("shoulder", "elbow", "wrist", "hand", "hip", "knee", "ankle", "toe")


def vocabulary() -> list[str]:
    """Every role name, torso and neck first, then each side's arm and leg."""
    def names(place: str) -> list[str]:
        axes = PLACES[place]
        return [place] if axes is None else [f"{place}_{a}" for a in axes]

    out = names("torso") + names("neck")
    for side in SIDES:
        out += [PREFIX[side] + n for place in SIDED for n in names(place)]
    return out


def infer_roles(spec: RobotSpec, torso: list[str], head: list[str], arms: dict[str, list[str]],
                legs: dict[str, list[str]]) -> tuple[dict[str, str], list[str]]:
    """(role -> joint name, notes) for the joints of the limb groups (joint names, base to tip)."""
    geometry = _Geometry(spec)
    roles: dict[str, str] = {}
    unassigned: list[str] = []
    places: list[tuple[str, list[str]]] = []  # (role stem, joints at that place)
    for side in SIDES:
        places += _leg_places(geometry, legs[side], PREFIX[side], unassigned)
        places += _arm_places(geometry, arms[side], PREFIX[side], unassigned)
    above = set().union(*(geometry.ancestors(j) for j in [*arms["left"][:1], *arms["right"][:1], *head[:1]]))
    places.append(("torso", [j for j in torso if j in above or not above]))
    unassigned += [f"{j} (a torso joint not above the arms or head)" for j in torso if above and j not in above]
    places.append(("neck", list(head)))
    for stem, joints in places:
        _name_by_axis(geometry, stem, joints, roles, unassigned)
    notes = ["joint roles (from the limb groups and the joint axes at the zero posture): "
             + (", ".join(f"{role} {joint}" for role, joint in roles.items()) or "none")]
    if unassigned:
        notes.append(f"joints without a role: {', '.join(unassigned)}")
    against = [f"{joint} ({role})" for role, joint in roles.items()
               if geometry.sign(joint, role) < 0]
    if against:
        notes.append("joints turning about the negative base axis of their role (a positive angle turns the other "
                     f"way): {', '.join(against)}")
    return roles, notes


class _Geometry:
    """Joint origins [m] and axes (unit) in the base frame at the zero posture."""

    def __init__(self, spec: RobotSpec):
        poses = link_poses(spec)
        self.origin: dict[str, np.ndarray] = {}
        self.axis: dict[str, np.ndarray] = {}
        self.link: dict[str, str] = {}
        self.parent_joint: dict[str, str | None] = {}
        joint_of = {link.name: link.joint.name for link in spec.links if link.joint is not None}
        parent = {link.name: link.parent for link in spec.links}
        for link in spec.links:
            if link.joint is None:
                continue
            p, r = poses[link.name]
            name = link.joint.name
            self.origin[name], self.axis[name], self.link[name] = p, r @ np.asarray(link.joint.axis, float), link.name
            up = parent[link.name]
            while up is not None and up not in joint_of:
                up = parent[up]
            self.parent_joint[name] = None if up is None else joint_of[up]
        self.poses = poses

    def ancestors(self, joint: str) -> set[str]:
        out, up = set(), self.parent_joint[joint]
        while up is not None:
            out.add(up)
            up = self.parent_joint[up]
        return out

    def axis_name(self, joint: str) -> str | None:
        a = self.axis[joint]
        i = int(np.argmax(np.abs(a)))
        return AXIS_NAMES[i] if abs(a[i]) >= np.cos(np.radians(ALIGNED_DEG)) else None

    def sign(self, joint: str, role: str) -> float:
        """+1 where the joint turns about the positive base axis its role names (or has no axis name)."""
        axis = next((i for i, a in enumerate(AXIS_NAMES) if role.endswith("_" + a)), None)
        return 1.0 if axis is None else float(np.sign(self.axis[joint][axis]))

    def distance(self, a: str, b: np.ndarray) -> float:
        return float(np.linalg.norm(self.origin[a] - b))


def _bend_joint(g: _Geometry, chain: list[str], end: np.ndarray) -> int | None:
    """Index of the pitch joint of a limb farthest from both its ends (its knee or elbow), if it
    lies far enough (`MIN_BEND_ARM`) from both."""
    start = g.origin[chain[0]]
    length = float(np.linalg.norm(end - start))
    best, score = None, MIN_BEND_ARM * length
    for i, joint in enumerate(chain):
        if g.axis_name(joint) == "pitch":
            s = min(g.distance(joint, start), g.distance(joint, end))
            if s > score:
                best, score = i, s
    return best


def _split_at_places(g: _Geometry, joints: list[str], first: np.ndarray, tol: float) -> list[list[str]]:
    """`joints` (in chain order) cut into runs: a run starts at the first joint farther than `tol`
    from the previous run's place; its place is that joint's origin. The first place is `first`."""
    runs: list[list[str]] = [[]]
    place = first
    for joint in joints:
        if g.distance(joint, place) > tol:
            runs.append([])
            place = g.origin[joint]
        runs[-1].append(joint)
    return runs


def _leg_places(g: _Geometry, chain: list[str], prefix: str, unassigned: list[str]) -> list[tuple[str, list[str]]]:
    if not chain:
        return []
    end = g.poses[g.link[chain[-1]]][0]
    knee = _bend_joint(g, chain, end)
    if knee is None:
        unassigned += [f"{j} (a leg without a knee)" for j in chain]
        return []
    tol = PLACE * float(np.linalg.norm(end - g.origin[chain[0]]))
    at_knee, *beyond = _split_at_places(g, chain[knee + 1:], g.origin[chain[knee]], tol)
    unassigned += [f"{j} (after the knee, at the knee)" for j in at_knee]
    places = [(prefix + "hip", chain[:knee]), (prefix + "knee", [chain[knee]])]
    if beyond:
        places.append((prefix + "ankle", beyond[0]))
        places.append((prefix + "toe", [j for run in beyond[1:] for j in run if g.axis_name(j) == "pitch"][:1]))
        unassigned += [f"{j} (beyond the ankle)" for run in beyond[1:] for j in run if j not in places[-1][1]]
    return places


def _arm_places(g: _Geometry, chain: list[str], prefix: str, unassigned: list[str]) -> list[tuple[str, list[str]]]:
    if not chain:
        return []
    end = g.origin[chain[-1]]
    tol = PLACE * float(np.linalg.norm(end - g.origin[chain[0]]))
    elbow = _bend_joint(g, chain, end)
    if elbow is None:
        shoulder, *rest = _split_at_places(g, chain, g.origin[chain[0]], tol)
        unassigned += [f"{j} (an arm without an elbow)" for run in rest for j in run]
        return [(prefix + "shoulder", shoulder)]
    at_elbow, *beyond = _split_at_places(g, chain[elbow + 1:], g.origin[chain[elbow]], tol)
    places = [(prefix + "shoulder", chain[:elbow]), (prefix + "elbow", [chain[elbow], *at_elbow])]
    if beyond:
        places.append((prefix + "wrist", beyond[0]))
    if len(beyond) > 1:
        places.append((prefix + "hand", beyond[1][:1]))
        unassigned += [f"{j} (beyond the hand joint)" for run in beyond[1:] for j in run if j != beyond[1][0]]
    return places


def _name_by_axis(g: _Geometry, stem: str, joints: list[str], roles: dict[str, str], unassigned: list[str]) -> None:
    """Roles of the joints at one place: the stem alone where the place names no axis (knee,
    hand, toe), else stem_axis; joints that would share a role, or whose axis is oblique, get none."""
    place = stem.removeprefix("l_").removeprefix("r_")
    if PLACES[place] is None:
        for joint in joints:
            roles[stem] = joint
        return
    names = {j: g.axis_name(j) for j in joints}
    for joint, axis in names.items():
        if axis is None:
            unassigned.append(f"{joint} (axis not within {ALIGNED_DEG:g} deg of x, y or z)")
        elif list(names.values()).count(axis) > 1:
            unassigned.append(f"{joint} (a second {axis} joint at the {place})")
        else:
            roles[f"{stem}_{axis}"] = joint
