"""Import of Choreonoid pose sequences (``.pseq``, YAML "PoseSeq") into a Choreography.

What a .pseq key ("ref") says and how it maps (DESIGN §4):

* ``refer.joints`` / ``refer.q``: Choreonoid joint ids and angles [rad], mapped to the
  robot's joints through the ``choreonoid_ids`` of its metadata. Leg joints are read
  but not kept: the legs follow the feet by inverse kinematics.
* ``refer.ikLinks``: world poses of links. The base is the link marked ``isBaseLink``
  somewhere in the sequence; the feet are the links marked ``isTouching`` somewhere
  (so sequences for robots with other link names import too), left being the one on
  the base's +y side. A foot's link pose becomes its sole-frame pose through the
  robot's own link-to-sole offset. A foot is in contact in a key that marks it
  touching.
* Keys may list a subset of the items: an item a key does not list is interpolated
  between the nearest keys before and after that list it (held after its last key).
  ``maxTransitionTime`` of a key means the items it lists hold their previous values
  until that many seconds before it, then move; it becomes the key frame's
  ``transition`` when shorter than the interval.

Contact clean-up, reported in the choreography's notes: a touching foot is put flat on
the ground (z = 0, level) when within 5 mm and 0.05 rad of it, and a touching foot
that moves less than 5 mm and 0.02 rad between two touching keys is kept where it
was (Choreonoid sequences jitter by fractions of a millimetre); a bigger move between
two touching keys becomes a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hmpc.choreography.files import FileReader, read_yaml
from hmpc.choreography.model import Choreography, upper_body_joints
from hmpc.errors import InputError
from hmpc.robot.meta import SIDES
from hmpc.rotations import matrix_to_quat, quat_to_matrix, slerp

GROUND_SNAP = (0.005, 0.05)  # m, rad: a touching foot this close to flat on the ground is put there
STANCE_JITTER = (0.005, 0.02)  # m, rad: a touching foot moving less than this stays where it was


@dataclass
class _Listing:
    """One key's value of an item (a joint angle or a link pose)."""

    key: int
    time: float
    transition: float | None
    value: np.ndarray  # joint: (1,); link: position (3) + quaternion (4)
    touching: bool = False


@dataclass
class _Item:
    listings: list[_Listing] = field(default_factory=list)

    def value_at(self, t: float) -> np.ndarray:
        """Interpolated value with Choreonoid's hold-then-move reading of maxTransitionTime."""
        ls = self.listings
        if t <= ls[0].time:
            return ls[0].value
        for a, b in zip(ls, ls[1:]):
            if t <= b.time:
                start = a.time if b.transition is None else max(a.time, b.time - b.transition)
                s = 0.0 if t <= start else (t - start) / (b.time - start)
                return _lerp(a.value, b.value, s)
        return ls[-1].value


def _lerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    if s == 0.0 or np.array_equal(a, b):
        return a
    if len(a) == 1:
        return a + s * (b - a)
    quat, _ = slerp(a[3:], b[3:], s)
    return np.concatenate([a[:3] + s * (b[:3] - a[:3]), quat])


def import_pseq(path: str | Path, robot) -> Choreography:
    """Read a .pseq file for `robot` (hmpc.robot.model.Robot) into a Choreography."""
    path = Path(path)
    return _PseqReader(path, robot).read()


class _PseqReader(FileReader):

    # ---- parsing and validation ---------------------------------------------------
    def read(self) -> Choreography:
        raw = read_yaml(self.path, "pose sequence")
        if not isinstance(raw, dict) or raw.get("type") != "PoseSeq":
            raise self.fail("not a Choreonoid pose sequence (expected a mapping with type: PoseSeq)")
        refs = raw.get("refs")
        if not isinstance(refs, list) or len(refs) < 2:
            raise self.fail("'refs' must list at least two keys")
        ids = self.robot.choreonoid_index()
        joints: dict[int, _Item] = {}
        links: dict[str, _Item] = {}
        base_votes: dict[str, int] = {}
        times: list[float] = []
        transitions: list[float | None] = []
        for k, ref in enumerate(refs):
            self.where = f"key {k}: "
            if not isinstance(ref, dict):
                raise self.fail("must be a mapping")
            t = self.number(ref.get("time"), "time")
            self.where = f"key {k} (t = {t:g} s): "
            if times and not t > times[-1]:
                raise self.fail(f"time {t:g} s does not increase (previous key at {times[-1]:g} s)")
            mtt = ref.get("maxTransitionTime")
            mtt = None if mtt is None else self.number(mtt, "maxTransitionTime")
            if mtt is not None and mtt <= 0.0:
                raise self.fail(f"maxTransitionTime {mtt:g} must be positive")
            times.append(t)
            transitions.append(mtt)
            refer = ref.get("refer")
            if not isinstance(refer, dict) or refer.get("type", "Pose") != "Pose":
                raise self.fail("'refer' must be a Pose")
            self.read_joints(refer, k, t, mtt, ids, joints)
            for link in refer.get("ikLinks") or []:
                name, listing, is_base = self.read_link(link, k, t, mtt)
                links.setdefault(name, _Item()).listings.append(listing)
                if is_base:
                    base_votes[name] = base_votes.get(name, 0) + 1
        self.where = ""
        if not base_votes:
            raise self.fail("no ikLink is marked isBaseLink: the base pose is unknown")
        base = max(base_votes, key=base_votes.get)
        feet = [n for n, item in links.items() if n != base and any(ls.touching for ls in item.listings)]
        if len(feet) != 2:
            raise self.fail(f"expected two feet (ikLinks marked isTouching), found {len(feet)}: {feet}")
        return self.build(np.array(times), transitions, joints, links[base], self.sides(feet, links, links[base]))

    def read_joints(self, refer: dict, k: int, t: float, mtt, ids: dict[int, int], joints: dict) -> None:
        jid, q = refer.get("joints") or [], refer.get("q") or []
        if not isinstance(jid, list) or not isinstance(q, list):
            raise self.fail("'joints' and 'q' must be lists")
        if len(q) != len(jid):
            raise self.fail(f"'q' has {len(q)} values for {len(jid)} joints")
        for j, value in zip(jid, q):
            if isinstance(j, bool) or not isinstance(j, int):
                raise self.fail(f"joint id {j!r} is not an integer")
            if j not in ids:
                raise self.fail(f"joint id {j} is not a joint of robot {self.robot.name}")
            joints.setdefault(j, _Item()).listings.append(
                _Listing(k, t, mtt, np.array([self.number(value, f"q of joint {j}")])))

    def read_link(self, link, k: int, t: float, mtt) -> tuple[str, _Listing, bool]:
        if not isinstance(link, dict) or not isinstance(link.get("name"), str):
            raise self.fail("an ikLink needs a name")
        name = link["name"]
        pos = self.vector(link.get("translation", [0, 0, 0]), 3, f"ikLink {name} translation")
        rot = self.rotation_matrix(link.get("rotation", [1, 0, 0, 0, 1, 0, 0, 0, 1]), f"ikLink {name} rotation")
        value = np.concatenate([pos, matrix_to_quat(rot)])
        return name, _Listing(k, t, mtt, value, bool(link.get("isTouching", False))), bool(link.get("isBaseLink"))

    def sides(self, feet: list[str], links: dict[str, _Item], base: _Item) -> dict[str, _Item]:
        """Left is the foot on the base's +y side, on average over the keys that list it."""
        def lateral(item: _Item) -> float:
            ys = []
            for ls in item.listings:
                b = base.value_at(ls.time)
                ys.append((quat_to_matrix(b[3:]).T @ (ls.value[:3] - b[:3]))[1])
            return float(np.mean(ys))
        left, right = sorted(feet, key=lambda n: -lateral(links[n]))
        return {"left": links[left], "right": links[right]}

    # ---- conversion -----------------------------------------------------------------
    def sole_offsets(self) -> dict[str, pin.SE3]:
        """Pose of each sole frame in its foot link frame, from the robot model."""
        pm = self.robot.pin_model
        out = {}
        for side in SIDES:
            foot = self.robot.meta.feet[side]
            sole, link = pm.frames[pm.getFrameId(foot.frame)], pm.frames[pm.getFrameId(foot.link)]
            if sole.parentJoint != link.parentJoint:
                raise InputError(self.robot.meta.path, f"{side} sole frame is not on the foot link {foot.link}")
            out[side] = link.placement.inverse() * sole.placement
        return out

    def build(self, times, transitions, joints, base: _Item, feet: dict[str, _Item]) -> Choreography:
        robot, notes = self.robot, []
        names = upper_body_joints(robot)
        nominal = robot.nominal_theta()
        by_id = {cid: robot.joint_names[i] for cid, i in robot.choreonoid_index().items()}
        keyed = {by_id[j]: item for j, item in joints.items()}
        transition = np.array([0.0] + [
            (times[k] - times[k - 1]) if mtt is None or mtt >= times[k] - times[k - 1] else mtt
            for k, mtt in enumerate(transitions) if k > 0])
        joint_values = np.array([[keyed[n].value_at(t)[0] if n in keyed else nominal[robot.index[n]]
                                  for n in names] for t in times])
        base_values = np.array([base.value_at(t) for t in times])
        offsets = self.sole_offsets()
        foot_values = np.empty((len(times), 2, 7))
        contact = np.zeros((len(times), 2), dtype=bool)
        for i, side in enumerate(SIDES):
            item = feet[side]
            self.to_soles(item, offsets[side], side, notes)
            listed = {ls.key: ls for ls in item.listings}
            for k, t in enumerate(times):
                value = item.value_at(t)
                foot_values[k, i] = value
                if k in listed:
                    contact[k, i] = listed[k].touching
                else:
                    before = [ls for ls in item.listings if ls.time < t]
                    anchor = before[-1] if before else item.listings[0]
                    contact[k, i] = anchor.touching and np.array_equal(value, anchor.value)
        unkeyed = [n for n in names if n not in keyed]
        if unkeyed:
            notes.append(f"joints never keyed keep the nominal posture: {', '.join(unkeyed)}")
        return Choreography(
            name=self.path.stem, times=times, transition=transition, base_pos=base_values[:, :3],
            base_quat=base_values[:, 3:], joint_names=names, joints=joint_values, foot_pos=foot_values[..., :3],
            foot_quat=foot_values[..., 3:], contact=contact, source=self.path, notes=notes,
        )

    def to_soles(self, item: _Item, offset: pin.SE3, side: str, notes: list[str]) -> None:
        """Foot link poses to sole poses; touching soles flat on the ground; stance jitter removed."""
        snapped = held = 0
        previous: _Listing | None = None
        for ls in item.listings:
            placement = pin.SE3(quat_to_matrix(ls.value[3:]), ls.value[:3]) * offset
            pos, rot = np.array(placement.translation), np.array(placement.rotation)
            if ls.touching:
                tilt = float(np.arccos(np.clip(rot[2, 2], -1.0, 1.0)))
                if abs(pos[2]) > GROUND_SNAP[0] or tilt > GROUND_SNAP[1]:
                    self.where = f"key {ls.key} (t = {ls.time:g} s): "
                    raise self.fail(f"{side} foot is touching but not on the ground (sole height {pos[2]:.4f} m, "
                                    f"tilt {tilt:.3f} rad)")
                yaw = math.atan2(rot[1, 0], rot[0, 0])
                flat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
                snapped += abs(pos[2]) > 0.0 or tilt > 0.0
                value = np.concatenate([pos[:2], [0.0], flat])
                if previous is not None and previous.touching and _close(previous.value, value, STANCE_JITTER):
                    value, held = previous.value, held + (not np.array_equal(previous.value, value))
            else:
                value = np.concatenate([pos, matrix_to_quat(rot)])
            ls.value = value
            previous = ls
        if snapped or held:
            notes.append(f"{side} foot: {snapped} touching keys put flat on the ground, {held} kept in place")


def _close(a: np.ndarray, b: np.ndarray, tol: tuple[float, float]) -> bool:
    angle = 2.0 * math.acos(min(1.0, abs(float(np.dot(a[3:], b[3:])))))
    return float(np.linalg.norm(a[:3] - b[:3])) < tol[0] and angle < tol[1]
