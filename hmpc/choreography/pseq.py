"""Import of Choreonoid pose sequences (``.pseq``, YAML "PoseSeq") into a Choreography.

What a .pseq key ("ref") says and how it maps (DESIGN §4; docs/choreography.md lists every field):

* ``refer.joints`` / ``refer.q``: Choreonoid joint ids and angles, mapped to the robot's joints
  through the ``choreonoid_ids`` of its metadata. Angles are radians, or degrees under an
  ``angleUnit: degree`` header (the key Choreonoid's own YAML files use; ``angle_unit`` too).
  Leg joints are read but not kept: the legs follow the feet by inverse kinematics.
* ``refer.ikLinks``: world poses of links (translation [m], rotation: 3x3 row-major). The base
  is the link marked ``isBaseLink`` in most keys; the feet are the links marked ``isTouching``
  somewhere (so sequences for robots with other link names import too), left being the one on
  the base's +y side. A foot's link pose becomes its sole-frame pose through the robot's own
  link-to-sole offset. A foot is in contact in a key that marks it touching. Rotations off
  orthonormal by up to 1e-3 are projected onto the nearest rotation (hmpc.choreography.files).
* Every joint and every ikLink has its own timeline, as in Choreonoid: an item a key does not
  list is interpolated between the nearest keys before and after that list it (held before its
  first and after its last key). ``maxTransitionTime`` of a key (0 or absent: none) means the
  items it lists hold their previous values until that many seconds before it, then move; it
  becomes the key frame's ``transition`` when shorter than the interval.
* Keys at the same time (within SAME_TIME) merge into one key frame: it keys the union of what
  they key, each item keeping its own key's maxTransitionTime; where two of them key the same
  item the later one in the file wins (a note says so). Where their transitions differ, key
  frames are added at the times the later-starting items start moving, so that every item holds
  and moves as its own key says.
* ``refer`` may name an earlier key's pose (the ``name`` of its refer) instead of giving one, as
  older Choreonoid files do. Keys of type PronunSymbol (lip sync) are ignored with a note.

Contact kinds (DESIGN §11, the reference controller's reading): a touching ikLink whose rotation,
read as roll-pitch-yaw (R = Rz Ry Rx), pitches by more than TOE_PITCH (0.01 rad) is on its toe
(pitch > 0) or heel (pitch < 0), the line across the sole at its x_max or x_min edge; otherwise it
is flat. Its contact normal is the ikLink's rotation applied to the key's ``partingDirection``
(default (0, 0, 1)).

Contact clean-up, reported in the choreography's notes: a flat touching foot within GROUND_SNAP
(5 mm and 0.05 rad) of flat on the floor is put there (z = 0, level); one further off stands on a
surface of its own (point: the sole centre, normal as above), which must carry its sole. A toe or
heel foot whose line is within 5 mm of the floor and rolled less than 0.05 rad is put on the floor
(roll removed, line at z = 0) keeping its pitch; otherwise its line must lie on a surface a flat
foot defines, or it is refused. A touching foot that moves less than STANCE_JITTER (5 mm and
0.02 rad) between two flat touching keys is kept where it was (Choreonoid sequences jitter by
fractions of a millimetre), and a toe or heel line that moves that little from the touching key
before (flat, or on the same line) is put back where it was, so that the foot rolls about it; a
bigger move becomes a step. A foot's contact shorter than MIN_CONTACT (0.05 s, the reference
controller's minimum contact duration) is read as free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hmpc.choreography.files import FileReader, read_yaml, short_repr
from hmpc.choreography.model import (
    FLOOR,
    FRICTION,
    Choreography,
    ContactSurface,
    contact_centre,
    contact_lines,
    robot_soles,
    surface_misfit,
    upper_body_joints,
)
from hmpc.errors import InputError
from hmpc.robot.frames import frame_id
from hmpc.robot.meta import SIDES
from hmpc.rotations import matrix_to_quat, matrix_to_rpy, quat_to_matrix, rpy_to_matrix, slerp

SAME_TIME = 1e-6  # s: keys closer in time than this are at the same time (Choreonoid's zero-length segments)
FORMAT_VERSIONS = (1.0, 2.0)
ANGLE_UNITS = {"radian": 1.0, "degree": math.pi / 180.0}  # rad per unit of the joint values q
GROUND_SNAP = (0.005, 0.05)  # m, rad: a touching foot this close to flat on the ground is put there
STANCE_JITTER = (0.005, 0.02)  # m, rad: a touching foot moving less than this stays where it was
TOE_PITCH = 0.01  # rad: a touching ikLink pitched beyond this (roll-pitch-yaw) is on its toe (+) or heel (-)
MIN_CONTACT = 0.05  # s: a shorter contact is read as free


@dataclass
class _Listing:
    """One key's value of an item (a joint angle or a link pose) in key frame `frame`."""

    frame: int
    time: float  # s
    transition: float | None  # s, the key's maxTransitionTime (None: none)
    value: np.ndarray  # joint: (1,) rad; link: position (3) m + quaternion (4), world
    touching: bool = False
    ref: int = 0  # the key's place in the file's refs (for messages)
    parting: np.ndarray | None = None  # the key's partingDirection (link frame), None: absent
    kind: str = "free"  # the contact it reads as (free where not touching)
    normal: np.ndarray | None = None  # the contact normal: the link rotation times partingDirection (world)
    rot: np.ndarray | None = None  # the sole's rotation matrix as read (before any snapping)
    surface: ContactSurface | None = None  # the surface of a touching foot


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


@dataclass
class _Key:
    """One key of the file (an entry of `refs`) as read: its place in the file, time [s],
    maxTransitionTime [s] (None: none) and what it keys: joint values [rad] by Choreonoid
    joint id, ikLink values (position + quaternion) with their touching and base flags by name."""

    ref: int
    time: float
    transition: float | None
    joints: dict[int, np.ndarray] = field(default_factory=dict)
    links: dict[str, tuple[np.ndarray, bool, bool, np.ndarray | None]] = field(default_factory=dict)


@dataclass
class _Frame:
    """A key frame of the choreography: the keys of the file at its time (several where keys share
    a time), or none (a frame added where a merged key's parts start moving at different times)."""

    time: float
    transition: float  # s, the motion into this frame fills its last `transition` seconds
    keys: list[_Key] = field(default_factory=list)


class _PseqReader(FileReader):

    # ---- parsing and validation ---------------------------------------------------
    def read(self) -> Choreography:
        raw = read_yaml(self.path, "pose sequence")
        if not isinstance(raw, dict) or raw.get("type") != "PoseSeq":
            raise self.fail("not a Choreonoid pose sequence (expected a mapping with type: PoseSeq)")
        angle = self.header(raw)
        refs = raw.get("refs")
        if not isinstance(refs, list) or len(refs) < 2:
            raise self.fail("'refs' must list at least two keys")
        keys = self.read_keys(refs, angle)
        frames = self.frames(keys)
        self.where = ""
        joints: dict[int, _Item] = {}
        links: dict[str, _Item] = {}
        base_votes: dict[str, int] = {}
        for k, frame in enumerate(frames):
            for key in frame.keys:
                for j, value in key.joints.items():
                    joints.setdefault(j, _Item()).listings.append(_Listing(k, frame.time, key.transition, value))
                for name, (value, touching, is_base, parting) in key.links.items():
                    listing = _Listing(k, frame.time, key.transition, value, touching, key.ref, parting)
                    links.setdefault(name, _Item()).listings.append(listing)
                    if is_base:
                        base_votes[name] = base_votes.get(name, 0) + 1
        if not base_votes:
            raise self.fail("no ikLink is marked isBaseLink: the base pose is unknown")
        base = max(base_votes, key=base_votes.get)
        feet = [n for n, item in links.items() if n != base and any(ls.touching for ls in item.listings)]
        if len(feet) != 2:
            raise self.fail(f"expected two feet (ikLinks marked isTouching), found {len(feet)}: {feet}")
        return self.build(frames, joints, links[base], self.sides(feet, links, links[base]))

    def header(self, raw: dict) -> float:
        """Check the format version (1.0 and 2.0 read alike) and return the factor [rad] of the
        angle unit of the joint values (`angleUnit`, or `angle_unit`: radian, the default, or degree)."""
        for key in ("formatVersion", "format_version"):
            version = raw.get(key)
            if key in raw and (isinstance(version, bool) or version not in FORMAT_VERSIONS):
                raise self.fail(f"{key} {version!r} is not supported (expected 1.0 or 2.0)")
        units = [raw[key] for key in ("angleUnit", "angle_unit") if key in raw]
        if len(units) > 1 or not all(isinstance(u, str) and u in ANGLE_UNITS for u in units):
            raise self.fail(f"angleUnit must be radian or degree, got {', '.join(short_repr(u) for u in units)}")
        return ANGLE_UNITS[units[0]] if units else 1.0

    def read_keys(self, refs: list, angle: float) -> list[_Key]:
        """The keys of `refs` in file order; named poses (an earlier `refer` with a name, referred
        to by that name) resolved, PronunSymbol keys (lip sync) left out with a note."""
        ids = self.robot.choreonoid_index()
        named: dict[str, dict] = {}
        keys: list[_Key] = []
        skipped = 0
        for k, ref in enumerate(refs):
            self.where = f"key {k}: "
            if not isinstance(ref, dict):
                raise self.fail("must be a mapping")
            t = self.number(ref.get("time"), "time")
            self.where = f"key {k} (t = {t:g} s): "
            if keys and t < keys[-1].time - SAME_TIME:
                raise self.fail(f"time {t:g} s does not increase (previous key at {keys[-1].time:g} s)")
            mtt = ref.get("maxTransitionTime")
            mtt = None if mtt is None else self.number(mtt, "maxTransitionTime")
            if mtt is not None and (mtt < 0.0 or 0.0 < mtt < SAME_TIME):
                raise self.fail(f"maxTransitionTime {mtt:g} must be 0 (none) or at least {SAME_TIME:g} s")
            refer = self.referred(ref.get("refer"), named)
            if refer.get("type", "Pose") == "PronunSymbol":
                skipped += 1
                continue
            if refer.get("type", "Pose") != "Pose":
                raise self.fail(f"'refer' must be a Pose, got type {refer.get('type')!r}")
            key = _Key(k, t, mtt or None)
            self.read_joints(refer, ids, angle, key)
            self.read_links(refer, key)
            keys.append(key)
        if skipped:
            self.notes.append(f"{skipped} PronunSymbol keys (lip sync) ignored")
        return keys

    def referred(self, refer, named: dict[str, dict]) -> dict:
        """The pose a key refers to: its mapping, or the earlier named pose it names."""
        if isinstance(refer, str):
            if refer not in named:
                raise self.fail(f"'refer' names pose {refer!r}, which no earlier key defines")
            return named[refer]
        if not isinstance(refer, dict):
            raise self.fail("'refer' must be a Pose")
        name = refer.get("name")
        if isinstance(name, str) and name:
            named[name] = refer
        return refer

    def read_joints(self, refer: dict, ids: dict[int, int], angle: float, key: _Key) -> None:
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
            if j in key.joints:
                self.notes.append(f"key {key.ref} (t = {key.time:g} s) lists joint {j} twice: the later value is used")
            q_j = self.number(value, f"q of joint {j}")
            key.joints[j] = np.array([q_j if angle == 1.0 else q_j * angle])

    def read_links(self, refer: dict, key: _Key) -> None:
        links = refer.get("ikLinks") or []
        if not isinstance(links, list):
            raise self.fail("'ikLinks' must be a list")
        for link in links:
            if not isinstance(link, dict):
                raise self.fail("an ikLink must be a mapping")
            name = link.get("name")
            if not isinstance(name, str) or not name:
                raise self.fail("an ikLink needs a name")
            if "translation" not in link or "rotation" not in link:
                self.notes.append(f"key {key.ref} (t = {key.time:g} s): ikLink {name} without translation and "
                                  "rotation ignored (as Choreonoid does)")
                continue
            pos = self.vector(link["translation"], 3, f"ikLink {name} translation")
            rot = self.rotation_matrix(link["rotation"], f"ikLink {name} rotation")
            flags = [link.get(flag, False) for flag in ("isTouching", "isBaseLink")]
            if not all(isinstance(f, bool) for f in flags):
                raise self.fail(f"ikLink {name}: isTouching and isBaseLink must be true or false")
            parting = None
            if link.get("partingDirection") is not None:
                parting = self.vector(link["partingDirection"], 3, f"ikLink {name} partingDirection")
                with np.errstate(all="ignore"):
                    length = float(np.linalg.norm(parting))
                if not (np.isfinite(length) and length > 1e-9):
                    raise self.fail(f"ikLink {name} partingDirection has no direction (length {length:.3g})")
                parting = parting / length
            if name in key.links:
                self.notes.append(f"key {key.ref} (t = {key.time:g} s) lists ikLink {name} twice: the later is used")
            key.links[name] = (np.concatenate([pos, matrix_to_quat(rot)]), flags[0], flags[1], parting)

    # ---- keys at the same time ----------------------------------------------------------
    def frames(self, keys: list[_Key]) -> list[_Frame]:
        """Key frames from the keys: keys at the same time (within SAME_TIME) merge into one frame
        keying the union of what they key, each item keeping its own key's maxTransitionTime (the
        later key wins an item both key, with a note). Where the merged keys' transitions differ,
        frames are added at the times their items start moving, so each moves as its key says."""
        groups: list[list[_Key]] = []
        for key in keys:
            if groups and key.time - groups[-1][0].time <= SAME_TIME:
                groups[-1].append(key)
            else:
                groups.append([key])
        if len(groups) < 2:
            raise self.fail("the keys must span two times at least")
        frames = [_Frame(groups[0][0].time, 0.0, self.merged(groups[0]))]
        for group in groups[1:]:
            t, previous = group[0].time, frames[-1].time
            interval = t - previous
            durations = sorted({interval if key.transition is None or key.transition >= interval else key.transition
                                for key in group}, reverse=True)
            for longer, shorter in zip(durations, durations[1:]):  # parts starting later: a frame where each starts
                frames.append(_Frame(t - shorter, longer - shorter))
            frames.append(_Frame(t, durations[-1], self.merged(group)))
            if len(durations) > 1:
                self.notes.append(f"keys at t = {t:g} s move their items over {', '.join(f'{d:g}' for d in durations)}"
                                  f" s: {len(durations) - 1} key frames added where the later ones start")
        return frames

    def merged(self, group: list[_Key]) -> list[_Key]:
        """The keys of one time, each keeping only the items no later key of that time keys."""
        if len(group) == 1:
            return group
        names = {cid: self.robot.joint_names[i] for cid, i in self.robot.choreonoid_index().items()}
        out: list[_Key] = []
        for key in reversed(group):
            later = out
            twice = [f"joint {names[j]} (id {j})" for j in key.joints if any(j in k.joints for k in later)]
            twice += [f"ikLink {n}" for n in key.links if any(n in k.links for k in later)]
            if twice:
                self.notes.append(f"key {key.ref} (t = {key.time:g} s): {', '.join(twice)} also keyed by a later key "
                                  "at that time, which is used")
            out.append(_Key(key.ref, key.time, key.transition,
                            {j: v for j, v in key.joints.items() if not any(j in k.joints for k in later)},
                            {n: v for n, v in key.links.items() if not any(n in k.links for k in later)}))
        self.notes.append(f"keys {', '.join(str(k.ref) for k in group)} at t = {group[0].time:g} s merged into "
                          "one key frame")
        return out[::-1]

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
            sole, link = pm.frames[frame_id(pm, foot.frame, None)], pm.frames[frame_id(pm, foot.link)]
            if sole.parentJoint != link.parentJoint:
                raise InputError(self.robot.meta.path, f"{side} sole frame is not on the foot link {foot.link}")
            out[side] = link.placement.inverse() * sole.placement
        return out

    def build(self, frames: list[_Frame], joints: dict[int, _Item], base: _Item,
              feet: dict[str, _Item]) -> Choreography:
        robot, notes = self.robot, self.notes + self.projection_note()
        names = upper_body_joints(robot)
        nominal = robot.nominal_theta()
        by_id = {cid: robot.joint_names[i] for cid, i in robot.choreonoid_index().items()}
        keyed = {by_id[j]: item for j, item in joints.items()}
        times = np.array([f.time for f in frames])
        transition = np.array([f.transition for f in frames])
        joint_values = np.array([[keyed[n].value_at(t)[0] if n in keyed else nominal[robot.index[n]]
                                  for n in names] for t in times])
        base_values = np.array([base.value_at(t) for t in times])
        self.read_contacts(feet, notes)
        foot_values = np.empty((len(times), 2, 7))
        kind = np.full((len(times), 2), "free", dtype="<U4")
        surfaces = np.empty((len(times), 2), dtype=object)
        for i, side in enumerate(SIDES):
            item = feet[side]
            listed = {ls.frame: ls for ls in item.listings}
            for k, t in enumerate(times):
                value = item.value_at(t)
                foot_values[k, i] = value
                if k in listed:
                    anchor = listed[k]
                else:
                    before = [ls for ls in item.listings if ls.time < t]
                    anchor = before[-1] if before else item.listings[0]
                if anchor.touching and (k in listed or np.array_equal(value, anchor.value)):
                    kind[k, i], surfaces[k, i] = anchor.kind, anchor.surface
                else:
                    surfaces[k, i] = ContactSurface(value[:3] * [1.0, 1.0, 0.0], FLOOR.normal)
        unkeyed = [n for n in names if n not in keyed]
        if unkeyed:
            notes.append(f"joints never keyed keep the nominal posture: {', '.join(unkeyed)}")
        choreo = Choreography(
            name=self.path.stem, times=times, transition=transition, base_pos=base_values[:, :3],
            base_quat=base_values[:, 3:], joint_names=names, joints=joint_values, foot_pos=foot_values[..., :3],
            foot_quat=foot_values[..., 3:], contact=kind != "free", source=self.path, notes=notes, kind=kind,
            surface_point=np.array([[s.point for s in row] for row in surfaces]),
            surface_normal=np.array([[s.normal for s in row] for row in surfaces]),
            friction=np.array([[s.friction for s in row] for row in surfaces]), soles=robot_soles(robot),
        )
        self.drop_short_contacts(choreo)
        return choreo

    def drop_short_contacts(self, c: Choreography) -> None:
        """Contacts shorter than MIN_CONTACT made free, in place, with a note. A contact is a run of touching
        key frames k..m of a foot joined by flat, toe or heel intervals; it lasts from times[k] until the
        foot's motion after m starts (times[m+1] - transition[m+1]). The first and last runs are kept."""
        kinds, n = c.interval_kinds(), c.n_keyframes
        for i, side in enumerate(SIDES):
            dropped, k = [], 0
            while k < n:
                if not c.contact[k, i]:
                    k += 1
                    continue
                m = k
                while m + 1 < n and kinds[m, i] != "free":
                    m += 1
                if k > 0 and m + 1 < n and c.times[m + 1] - c.transition[m + 1] - c.times[k] < MIN_CONTACT:
                    c.kind[k:m + 1, i], c.contact[k:m + 1, i] = "free", False
                    c.surface_point[k:m + 1, i] = c.foot_pos[k:m + 1, i] * [1.0, 1.0, 0.0]
                    c.surface_normal[k:m + 1, i], c.friction[k:m + 1, i] = FLOOR.normal, FRICTION
                    dropped.append(f"{c.times[k]:g}")
                k = m + 1
            if dropped:
                c.notes.append(f"{side} foot: {len(dropped)} contacts shorter than {MIN_CONTACT:g} s read as free "
                               f"(at t = {', '.join(dropped)} s)")

    def read_contacts(self, feet: dict[str, _Item], notes: list[str]) -> None:
        """Every listing's sole pose, and each touching one's contact kind and surface (module docstring):
        flat contacts first (they define the surfaces off the floor), then toe and heel contacts, then the
        jitter of touching feet removed; the notes count what was done."""
        offsets, soles = self.sole_offsets(), robot_soles(self.robot)
        counts = {side: dict.fromkeys(("flat", "toe", "heel", "snapped", "surfaces", "held", "aligned"), 0)
                  for side in SIDES}
        surfaces: list[ContactSurface] = []
        pitched: list[tuple[int, _Listing, float]] = []
        for i, side in enumerate(SIDES):
            for ls in feet[side].listings:
                pitch = self.to_sole(ls, offsets[side])
                if not ls.touching:
                    continue
                if abs(pitch) <= TOE_PITCH:
                    self.flat_contact(ls, side, surfaces, counts[side])
                else:
                    pitched.append((i, ls, pitch))
        for i, ls, pitch in pitched:
            self.line_contact(ls, SIDES[i], "toe" if pitch > 0 else "heel", soles[i], surfaces, counts[SIDES[i]])
        for i, side in enumerate(SIDES):
            self.hold_touching(feet[side], soles[i], counts[side])
            c = counts[side]
            if c["toe"] or c["heel"] or c["surfaces"]:
                notes.append(f"{side} foot: touching keys read as {c['flat']} flat, {c['toe']} toe, {c['heel']} heel; "
                             f"{c['surfaces']} flat off the floor (on surfaces of their own), {c['aligned']} toe or "
                             "heel lines put back where the key before had them")
            if c["snapped"] or c["held"]:
                notes.append(f"{side} foot: {c['snapped']} touching keys put flat on the ground, {c['held']} kept in "
                             "place")

    def to_sole(self, ls: _Listing, offset: pin.SE3) -> float:
        """The listing's link pose made its sole pose; returns the link's pitch [rad] (roll-pitch-yaw)."""
        rot_link = quat_to_matrix(ls.value[3:])
        placement = pin.SE3(rot_link, ls.value[:3]) * offset
        ls.rot = np.array(placement.rotation)
        ls.value = np.concatenate([np.array(placement.translation), matrix_to_quat(ls.rot)])
        ls.normal = rot_link @ (np.array([0.0, 0.0, 1.0]) if ls.parting is None else ls.parting)
        return float(matrix_to_rpy(rot_link)[1])

    def flat_contact(self, ls: _Listing, side: str, surfaces: list[ContactSurface], count: dict) -> None:
        """A flat touching foot: on the floor (snapped there) within GROUND_SNAP, else on a surface of its
        own (point: the sole centre, normal: from partingDirection), which must carry the sole."""
        pos, rot = ls.value[:3], ls.rot
        tilt = float(np.arccos(np.clip(rot[2, 2], -1.0, 1.0)))
        ls.kind = "flat"
        count["flat"] += 1
        if abs(pos[2]) <= GROUND_SNAP[0] and tilt <= GROUND_SNAP[1]:
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            count["snapped"] += abs(pos[2]) > 0.0 or tilt > 0.0
            ls.value = np.concatenate([pos[:2], [0.0], [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]])
            ls.surface = ContactSurface(ls.value[:3].copy(), FLOOR.normal)
            return
        ls.surface = ContactSurface(pos.copy(), ls.normal)
        misfit = surface_misfit(pos, ls.value[3:], "flat", None, ls.surface)
        if misfit is not None:
            self.where = f"key {ls.ref} (t = {ls.time:g} s): "
            raise self.fail(f"{side} foot is touching flat off the floor (sole height {pos[2]:.4g} m, tilt {tilt:.3f} "
                            f"rad) but its partingDirection is not its sole's normal: {misfit}")
        count["surfaces"] += 1
        if not any(s.agrees(ls.surface) for s in surfaces):
            surfaces.append(ls.surface)

    def line_contact(self, ls: _Listing, side: str, kind: str, sole, surfaces: list[ContactSurface],
                     count: dict) -> None:
        """A toe or heel touching foot: on the floor (roll removed, line at z = 0) when its line is within
        GROUND_SNAP of it, else on the surface of a flat contact its line lies on; refused otherwise."""
        pos, quat = ls.value[:3], ls.value[3:]
        roll, pitch, yaw = matrix_to_rpy(quat_to_matrix(quat))
        height = contact_lines(pos, quat, sole)[kind][:, 2]
        ls.kind = kind
        count[kind] += 1
        if np.abs(height).max() <= GROUND_SNAP[0] and abs(roll) <= GROUND_SNAP[1]:
            level = matrix_to_quat(rpy_to_matrix([0.0, pitch, yaw]))
            centre = contact_centre(pos, level, kind, sole)
            ls.value = np.concatenate([pos - [0.0, 0.0, centre[2]], level])
            ls.surface = ContactSurface(centre * [1.0, 1.0, 0.0], FLOOR.normal)
            return
        for surface in surfaces:
            if surface_misfit(pos, quat, kind, sole, surface) is None:
                ls.surface = ContactSurface(contact_centre(pos, quat, kind, sole), surface.normal, surface.friction)
                return
        self.where = f"key {ls.ref} (t = {ls.time:g} s): "
        raise self.fail(f"{side} foot is touching on its {kind} (pitch {pitch:.3f} rad) but its {kind} line is on no "
                        f"surface (line height {height.min():.4g} to {height.max():.4g} m, roll {roll:.3f} rad)")

    def hold_touching(self, item: _Item, sole, count: dict) -> None:
        """Jitter removed between touching keys of one foot: a flat foot that moves less than STANCE_JITTER
        from a flat key before keeps that pose; a toe or heel line that moves less than that from the
        touching key before (flat, or with the same line) is put back where it was."""
        previous: _Listing | None = None
        for ls in item.listings:
            if ls.touching and previous is not None and previous.touching:
                pair = {ls.kind, previous.kind}
                if pair == {"flat"} or len(pair) == 1:
                    if _close(previous.value, ls.value, STANCE_JITTER) and ls.surface.agrees(previous.surface):
                        count["held"] += not np.array_equal(previous.value, ls.value)
                        ls.value, ls.surface = previous.value, previous.surface
                elif len(pair - {"flat"}) == 1:
                    line = (pair - {"flat"}).pop()
                    aligned = _aligned(ls.value, previous.value, line, sole)
                    if aligned is not None and ls.surface.agrees(previous.surface):
                        count["aligned"] += not np.array_equal(aligned, ls.value)
                        ls.value = aligned
            previous = ls


def _aligned(value: np.ndarray, target: np.ndarray, line: str, sole) -> np.ndarray | None:
    """The sole pose `value` (position + quaternion) turned and shifted so that its `line` (toe or heel)
    lies where it lies in pose `target`, if it is within STANCE_JITTER of it; else None."""
    ends, goal = contact_lines(value[:3], value[3:], sole)[line], contact_lines(target[:3], target[3:], sole)[line]
    if np.linalg.norm(ends - goal, axis=-1).max() >= STANCE_JITTER[0]:
        return None
    a, b = ends[1] - ends[0], goal[1] - goal[0]
    axis = np.cross(a, b)
    angle = math.atan2(float(np.linalg.norm(axis)), float(a @ b))
    if angle >= STANCE_JITTER[1]:
        return None
    turn = pin.exp3(axis / np.linalg.norm(axis) * angle) if angle > 0.0 else np.eye(3)
    rot = turn @ quat_to_matrix(value[3:])
    centre, target_centre = ends.mean(0), goal.mean(0)
    pos = target_centre + turn @ (value[:3] - centre)
    return np.concatenate([pos, matrix_to_quat(rot)])


def _close(a: np.ndarray, b: np.ndarray, tol: tuple[float, float]) -> bool:
    angle = 2.0 * math.acos(min(1.0, abs(float(np.dot(a[3:], b[3:])))))
    return float(np.linalg.norm(a[:3] - b[:3])) < tol[0] and angle < tol[1]
