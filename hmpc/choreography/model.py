"""The choreography data model: key frames as arrays, and how choreographies combine.

A choreography is a list of key frames (paper §II). Each key frame holds its time
[s], the base link pose in the world, the angles [rad] of the joints that are not
leg joints (upper body, head and arms), the pose of each sole frame in the world and
each foot's contact: its kind (free, flat, toe or heel: a line contact across the sole's toe or heel
edge) and the surface it touches (a point and a normal, the floor by default). Leg joint angles are not
stored: they follow from the base and sole poses by leg inverse kinematics.

The toe and heel lines are the sole rectangle's front and back edges, x = x_max and x = x_min of the
robot's sole (x_min, x_max, y_min, y_max) [m] in the sole frame (x forward, z out of the sole);
a choreography made without a robot uses DEFAULT_SOLE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from hmpc.robot.meta import SIDES
from hmpc.rotations import quat_multiply, quat_to_matrix

FORMAT = "hmpc-choreography"  # our YAML format (hmpc.choreography.yaml_format reads it)
VERSION = 2  # written; versions READ_VERSIONS are read
READ_VERSIONS = (1, 2)
GROUND_TOL = 1e-6
MAX_SAMPLES = 10 ** 6  # of max_joint_speed's regular grid
FOOT_KEYS = {"left": "left_foot", "right": "right_foot"}
KINDS = ("free", "flat", "toe", "heel")  # a foot's contact: none, the whole sole, its toe or heel line
DEFAULT_SOLE = (-0.10, 0.15, -0.05, 0.05)  # m, (x_min, x_max, y_min, y_max) in the sole frame (humanoid32's)
FRICTION = 2.0  # the default friction coefficient of a contact surface
SURFACE_TOL = (0.005, 0.05)  # m, rad: a contact on its surface plane, two surfaces the same plane
LINE_TOL = 1e-6  # m: a contact line (or a flat sole) that moves less than this between two keys does not slide
EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class ContactSurface:
    """A plane a foot touches: a point of it [m] and its unit normal (world), with a friction
    coefficient. The point is the contact's centre (sole centre, or toe / heel line centre) in the
    key frame that defines the surface; the floor's is the origin."""

    point: np.ndarray  # (3,) m, world
    normal: np.ndarray  # (3,) unit, world
    friction: float = FRICTION

    def is_floor(self, tol: float = GROUND_TOL) -> bool:
        """The floor: normal +z and the point on z = 0, within `tol` [m, rad]."""
        return bool(abs(self.point[2]) <= tol and _angle(self.normal, EZ) <= tol)

    def height(self, p: np.ndarray) -> np.ndarray:
        """Signed distance [m] of points p (..., 3) above the plane (along the normal)."""
        return (np.asarray(p) - self.point) @ self.normal

    def disagreement(self, other: ContactSurface) -> tuple[float, float]:
        """How far two surfaces are from one plane: the angle between their normals [rad] and the larger
        distance [m] of each one's point from the other's plane."""
        return _angle(self.normal, other.normal), float(max(abs(self.height(other.point)),
                                                             abs(other.height(self.point))))

    def agrees(self, other: ContactSurface, tol: tuple[float, float] = SURFACE_TOL) -> bool:
        """One plane within `tol` (m, rad) and the same friction."""
        angle, distance = self.disagreement(other)
        return angle <= tol[1] and distance <= tol[0] and self.friction == other.friction

    def as_dict(self) -> dict:
        return {"point": _floats(self.point), "normal": _floats(self.normal), "friction": float(self.friction)}


FLOOR = ContactSurface(np.zeros(3), EZ.copy())


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle [rad] between two unit vectors (accurate for small angles)."""
    return float(2.0 * math.atan2(np.linalg.norm(a - b), np.linalg.norm(a + b)))


def contact_lines(pos: np.ndarray, quat: np.ndarray, sole) -> dict[str, np.ndarray]:
    """World end points [m] of each foot's contact lines: {"toe", "heel"}: (..., 2, 3), the ends at
    y_min and y_max of the sole's x = x_max (toe) and x = x_min (heel) edges, of sole poses (..., 3),
    (..., 4). `sole`: (x_min, x_max, y_min, y_max) [m], or one such per foot (2, 4) for (..., 2, 3) poses."""
    sole = np.asarray(sole, dtype=float)
    rot = quat_to_matrix(quat)
    out = {}
    for kind, column in (("heel", 0), ("toe", 1)):
        local = np.stack([np.stack([sole[..., column], sole[..., y], np.zeros_like(sole[..., 0])], -1)
                          for y in (2, 3)], -2)  # (..., 2, 3) in the sole frame
        out[kind] = np.asarray(pos)[..., None, :] + np.einsum("...ij,...kj->...ki", rot, local)
    return out


def contact_centre(pos: np.ndarray, quat: np.ndarray, kind: str, sole) -> np.ndarray:
    """World point [m] at the centre of a contact: the sole frame's origin (flat, free), the toe or heel
    line's centre."""
    if kind in ("toe", "heel"):
        return contact_lines(pos, quat, sole)[kind].mean(-2)
    return np.asarray(pos, dtype=float)


@dataclass
class Choreography:
    """K key frames as arrays. Sides are ordered (left, right); quaternions (w, x, y, z)."""

    name: str
    times: np.ndarray  # (K,) s
    transition: np.ndarray  # (K,) s, duration of the motion into each key frame (transition[0] = 0)
    base_pos: np.ndarray  # (K, 3) m
    base_quat: np.ndarray  # (K, 4)
    joint_names: list[str]  # the J non-leg joints
    joints: np.ndarray  # (K, J) rad
    foot_pos: np.ndarray  # (K, 2, 3) m, sole frames
    foot_quat: np.ndarray  # (K, 2, 4)
    contact: np.ndarray  # (K, 2) bool (kind != "free")
    source: Path | None = None
    notes: list[str] = field(default_factory=list)
    tempo: float = 1.0  # the playing speed applied by `at_tempo` (1: the file's own times)
    kind: np.ndarray | None = None  # (K, 2) str of KINDS; None: "flat" where contact, else "free"
    surface_point: np.ndarray | None = None  # (K, 2, 3) m, world; None: the floor under the sole
    surface_normal: np.ndarray | None = None  # (K, 2, 3) unit, world; None: +z
    friction: np.ndarray | None = None  # (K, 2); None: FRICTION
    soles: np.ndarray | None = None  # (2, 4) m, each foot's (x_min, x_max, y_min, y_max); None: DEFAULT_SOLE

    def __post_init__(self):
        """Fill the contact fields a caller left out (a choreography of flat floor contacts)."""
        n = len(self.times)
        if self.kind is None:
            self.kind = np.where(self.contact, "flat", "free").astype("<U4")
        if self.surface_point is None:
            self.surface_point = np.asarray(self.foot_pos, dtype=float) * [1.0, 1.0, 0.0]
        if self.surface_normal is None:
            self.surface_normal = np.broadcast_to(EZ, (n, 2, 3)).copy()
        if self.friction is None:
            self.friction = np.full((n, 2), FRICTION)
        if self.soles is None:
            self.soles = np.array([DEFAULT_SOLE, DEFAULT_SOLE])

    @property
    def n_keyframes(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def at_tempo(self, tempo: float) -> Choreography:
        """This choreography played `tempo` times as fast (tempo 0.5 = half speed, every interval twice as
        long): key times t0 + (t - t0) / tempo and transitions / tempo [s], the first key frame in place;
        poses unchanged. Tempo 1 returns `self`."""
        if not (math.isfinite(tempo) and tempo > 0.0):
            raise ValueError(f"tempo must be a positive number, not {tempo!r}")
        if tempo == 1.0:
            return self
        t0 = self.times[0]
        return replace(self, times=t0 + (self.times - t0) / tempo, transition=self.transition / tempo,
                       tempo=self.tempo * tempo)

    def stance(self) -> np.ndarray:
        """(K-1, 2) bool: foot in stance over each interval (in contact at both ends, not moving)."""
        moved = (np.abs(np.diff(self.foot_pos, axis=0)).max(-1) > 1e-9) | (
            np.abs(np.abs(np.sum(self.foot_quat[1:] * self.foot_quat[:-1], -1)) - 1.0) > 1e-12)
        return self.contact[1:] & self.contact[:-1] & ~moved

    def lift_offs(self) -> list[tuple[str, float]]:
        """(side, time [s]) of every lift-off: a foot on the ground at a key frame that moves in
        the interval after it (a foot that only touches down for an instant between two swing
        intervals leaves the ground too; a foot rolling onto its toe or heel does not). The time is
        when the motion starts."""
        leave = self.contact[:-1] & (self.interval_kinds() == "free")
        start = self.times[1:] - self.transition[1:]
        return sorted(((SIDES[i], float(start[k])) for k, i in zip(*np.nonzero(leave))), key=lambda e: e[1])

    def contact_phases(self) -> dict[str, list[dict]]:
        """Per foot, the maximal runs of stance or swing intervals: {start, end, stance}."""
        return self._runs(self.stance().astype(bool), "stance", bool)

    def _runs(self, values: np.ndarray, name: str, cast) -> dict[str, list[dict]]:
        """Per foot, the maximal runs of intervals of one value of `values` (K-1, 2): [{start, end [s],
        name: cast(value)}]."""
        out: dict[str, list[dict]] = {}
        for i, side in enumerate(SIDES):
            runs: list[dict] = []
            for k in range(len(values)):
                v = cast(values[k, i])
                if runs and runs[-1][name] == v:
                    runs[-1]["end"] = float(self.times[k + 1])
                else:
                    runs.append({"start": float(self.times[k]), "end": float(self.times[k + 1]), name: v})
            out[side] = runs
        return out

    # ---- contact kinds and surfaces ----------------------------------------------------
    def surface(self, k: int, i: int) -> ContactSurface:
        """The contact surface of foot i (0 left, 1 right) at key frame k (the floor under a free foot)."""
        return ContactSurface(self.surface_point[k, i], self.surface_normal[k, i], float(self.friction[k, i]))

    def interval_kinds(self) -> np.ndarray:
        """(K-1, 2) str: each foot's contact over each interval. Free unless the foot touches at both
        ends and its contact does not slide (LINE_TOL): flat at both ends and not moving: flat; a flat
        key next to a toe (heel) key, or two toe (heel) keys, with the toe (heel) line in place: toe
        (heel), the foot rolling about that line."""
        out = np.full((self.n_keyframes - 1, 2), "free", dtype="<U4")
        still = self.stance()
        lines = contact_lines(self.foot_pos, self.foot_quat, self.soles)
        for k, i in zip(*np.nonzero(self.contact[1:] & self.contact[:-1])):
            pair = {str(self.kind[k, i]), str(self.kind[k + 1, i])}
            if pair == {"flat"}:
                out[k, i] = "flat" if still[k, i] else "free"
            elif len(pair - {"flat"}) == 1:
                line = (pair - {"flat"}).pop()
                if np.abs(lines[line][k + 1, i] - lines[line][k, i]).max() <= LINE_TOL:
                    out[k, i] = line
        return out

    def rolls(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where a foot rolls about its toe or heel line: (K-1, 2) bool (a toe or heel interval whose
        sole turns), the line's centre at the interval's start (K-1, 2, 3) [m, world] and what the turn
        about it leaves of the position step (K-1, 2, 3) [m] (0 up to rounding where the line is fixed:
        `rolled_position` takes it up linearly, so the interval ends at its key's pose)."""
        kinds = self.interval_kinds()
        turned = np.abs(np.abs(np.sum(self.foot_quat[1:] * self.foot_quat[:-1], -1)) - 1.0) > 1e-12
        rolling = np.isin(kinds, ("toe", "heel")) & turned
        centre = np.zeros(kinds.shape + (3,))
        residual = np.zeros(kinds.shape + (3,))
        for k, i in zip(*np.nonzero(rolling)):
            centre[k, i] = contact_centre(self.foot_pos[k, i], self.foot_quat[k, i], str(kinds[k, i]), self.soles[i])
            end = rolled_position(self.foot_pos[k, i], self.foot_quat[k, i], self.foot_quat[k + 1, i], centre[k, i])
            residual[k, i] = self.foot_pos[k + 1, i] - end
        return rolling, centre, residual

    def contact_intervals(self) -> dict[str, list[dict]]:
        """Per foot ("left", "right"), the maximal runs of intervals of one kind: [{start, end [s], kind}]."""
        return self._runs(self.interval_kinds(), "kind", str)

    def surface_index(self) -> tuple[list[ContactSurface], np.ndarray]:
        """The distinct contact surfaces (the floor first if any foot touches it) and (K, 2) int: the
        surface each foot touches at each key frame (-1: free). Surfaces merge where they agree
        (`ContactSurface.agrees`) and lie within a sole length of each other (every floor contact
        is on the one floor)."""
        surfaces: list[ContactSurface] = []
        index = np.full((self.n_keyframes, 2), -1)
        reach = float(np.max(self.soles[:, 1] - self.soles[:, 0]))
        touching = list(zip(*np.nonzero(self.contact)))
        floors = [(k, i) for k, i in touching if self.surface(k, i).is_floor()]
        if floors:
            surfaces.append(ContactSurface(np.zeros(3), EZ.copy(), float(self.friction[floors[0]])))
        for k, i in sorted(touching, key=lambda ki: (ki not in floors, ki[0], ki[1])):
            s = self.surface(k, i)
            for j, other in enumerate(surfaces):
                if other.agrees(s) and (other.is_floor() or np.linalg.norm(other.point - s.point) <= reach):
                    index[k, i] = j
                    break
            else:
                index[k, i] = len(surfaces)
                surfaces.append(s)
        return surfaces, index

    def surface_conflict(self) -> str | None:
        """Where touching keys of one surface disagree, as "key frame k (t = ... s): ...", or None: a
        foot in contact over an interval (a flat, toe or heel interval) whose two keys' surfaces are
        not one plane (`ContactSurface.agrees`), or two contacts on different surfaces (of either foot,
        at any time) whose centres lie within half a sole length of each other."""
        kinds = self.interval_kinds()
        for k, i in sorted(zip(*np.nonzero(kinds != "free"))):
            a, b = self.surface(k, i), self.surface(k + 1, i)
            if not a.agrees(b):
                angle, distance = a.disagreement(b)
                return (f"{self._key(k + 1)}{SIDES[i]} foot stays in {kinds[k, i]} contact from key frame {k} but "
                        f"on another surface (normals {angle:.3g} rad apart, planes {distance:.3g} m; tolerance "
                        f"{SURFACE_TOL[0]:g} m, {SURFACE_TOL[1]:g} rad)")
        surfaces, index = self.surface_index()
        near = 0.5 * float(np.min(self.soles[:, 1] - self.soles[:, 0]))
        keys = sorted(zip(*np.nonzero(index >= 0)))
        centres = {ki: contact_centre(self.foot_pos[ki], self.foot_quat[ki], str(self.kind[ki]),
                                      self.soles[ki[1]]) for ki in keys}
        for n, (k, i) in enumerate(keys):
            for kj, j in keys[:n]:
                distance = float(np.linalg.norm(centres[k, i] - centres[kj, j]))
                if index[k, i] != index[kj, j] and distance < near and not self.surface(k, i).agrees(
                        self.surface(kj, j)):
                    return (f"{self._key(k)}{SIDES[i]} foot's contact surface overlaps the one of the {SIDES[j]} "
                            f"foot at key frame {kj} ({distance:.3g} m apart, under {near:.3g} m) but differs")
        return None

    def _key(self, k: int) -> str:
        return f"key frame {k} (t = {self.times[k]:g} s): "

    def surfaces(self) -> list[ContactSurface]:
        """The distinct contact surfaces of the touching feet (`surface_index`), the floor first if used."""
        return self.surface_index()[0]

    # ---- YAML ------------------------------------------------------------------------
    def to_yaml(self) -> str:
        frames = []
        for k in range(self.n_keyframes):
            frame = {"time": float(self.times[k])}
            if k > 0 and self.transition[k] < self.times[k] - self.times[k - 1]:
                frame["transition"] = float(self.transition[k])
            frame["base"] = {"pos": _floats(self.base_pos[k]), "quat": _floats(self.base_quat[k])}
            frame["joints"] = {n: float(v) for n, v in zip(self.joint_names, self.joints[k])}
            for i, side in enumerate(SIDES):
                foot = {"pos": _floats(self.foot_pos[k, i]), "quat": _floats(self.foot_quat[k, i]),
                        "contact": str(self.kind[k, i])}
                surface = self.surface(k, i)
                if self.contact[k, i] and not (surface.is_floor() and surface.friction == FRICTION):
                    foot["surface"] = surface.as_dict()
                frame[FOOT_KEYS[side]] = foot
            frames.append(frame)
        doc = {"format": FORMAT, "version": VERSION, "name": self.name, "keyframes": frames}
        header = "# hmpc choreography (see docs/choreography.md): SI units, angles rad, quaternions (w, x, y, z)\n"
        return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_yaml())


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v).ravel()]


def robot_soles(robot) -> np.ndarray:
    """(2, 4) m: each foot's sole rectangle (x_min, x_max, y_min, y_max) from the robot's metadata."""
    return np.array([robot.meta.feet[side].sole for side in SIDES], dtype=float)


def surface_misfit(pos: np.ndarray, quat: np.ndarray, kind: str, sole, surface: ContactSurface,
                   tol: tuple[float, float] = SURFACE_TOL) -> str | None:
    """Why a contact of `kind` of a sole pose (pos [m], quat) does not lie on `surface` within `tol`
    (m, rad), or None: a flat sole must have its origin on the plane and its z axis along the normal;
    a toe (heel) line both its ends on the plane, and the rest of the sole not below it."""
    if kind == "flat":
        height = float(surface.height(pos))
        tilt = _angle(quat_to_matrix(quat)[:, 2], surface.normal)
        if abs(height) > tol[0] or tilt > tol[1]:
            return f"sole {height:.4g} m from its surface, tilted {tilt:.3g} rad to it"
        return None
    lines = contact_lines(pos, quat, sole)
    ends = surface.height(lines[kind])
    if np.abs(ends).max() > tol[0]:
        return f"{kind} line {ends[0]:.4g} m and {ends[1]:.4g} m from its surface"
    other = surface.height(lines["heel" if kind == "toe" else "toe"])
    if other.min() < -tol[0]:
        return f"{'heel' if kind == 'toe' else 'toe'} {-other.min():.4g} m below the surface of its {kind} contact"
    return None


def derived_surface(pos: np.ndarray, quat: np.ndarray, kind: str, sole, friction: float = FRICTION) -> ContactSurface:
    """The surface a touching sole defines where none is given: for flat, the plane of the sole (point
    the sole origin, normal its z axis); for toe or heel, the plane through the line that is as level as
    can be (point the line's centre, normal +z made perpendicular to the line)."""
    rot = quat_to_matrix(quat)
    if kind == "flat":
        return ContactSurface(np.asarray(pos, dtype=float).copy(), rot[:, 2].copy(), friction)
    along = rot[:, 1]
    normal = EZ - (EZ @ along) * along
    return ContactSurface(contact_centre(pos, quat, kind, sole), normal / np.linalg.norm(normal), friction)


def rolled_position(start: np.ndarray, start_quat: np.ndarray, quat: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Sole position(s) [m] (..., 3) after the sole turns from orientation `start_quat` to `quat` (..., 4)
    about a pivot `centre` [m] (world) that stays in place: centre + R R_start^T (start - centre)."""
    arm = np.einsum("...ji,...j->...i", quat_to_matrix(start_quat), np.asarray(start) - centre)
    return centre + np.einsum("...ij,...j->...i", quat_to_matrix(quat), arm)


def upper_body_joints(robot) -> list[str]:
    """The joints a key frame sets by name: every joint that is not a leg joint, in robot order."""
    legs = set(robot.meta.legs["left"]) | set(robot.meta.legs["right"])
    return [n for n in robot.joint_names if n not in legs]



def placed_after(prev: Choreography, part: Choreography) -> Choreography:
    """`part` moved rigidly in the ground plane (a turn about the vertical and a horizontal shift) so
    that its first key frame's base stands where `prev`'s last one does: a part continues from where
    the dancer is, as a dancer would, instead of sliding the feet back to its own origin."""
    yaw = float(_yaw(prev.base_quat[-1]) - _yaw(part.base_quat[0]))
    c, s = math.cos(yaw), math.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    turn_q = np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])
    origin, target = part.base_pos[0] * [1, 1, 0], prev.base_pos[-1] * [1, 1, 0]

    def place(p: np.ndarray) -> np.ndarray:
        return (p - origin) @ turn.T + target

    def rotate(q: np.ndarray) -> np.ndarray:
        return quat_multiply(turn_q, q)

    return replace(part, base_pos=place(part.base_pos), base_quat=rotate(part.base_quat),
                   foot_pos=place(part.foot_pos), foot_quat=rotate(part.foot_quat),
                   surface_point=place(part.surface_point), surface_normal=part.surface_normal @ turn.T)


def _yaw(quat: np.ndarray) -> float:
    """Heading [rad] of a rotation: the angle of its x axis in the ground plane."""
    r = quat_to_matrix(quat)
    return math.atan2(r[1, 0], r[0, 0])


def concatenate(parts: list[Choreography], gap: float, name: str, source: Path | None = None) -> Choreography:
    """Play choreographies one after the other, `gap` seconds between them, each part placed where
    the previous one ends (`placed_after`)."""
    if len({tuple(p.joint_names) for p in parts}) != 1:
        raise ValueError("parts set different joints")
    placed = parts[:1]
    for p in parts[1:]:
        placed.append(placed_after(placed[-1], p))
    parts = placed
    shifted, t_end = [], None
    for p in parts:
        offset = 0.0 if t_end is None else t_end + gap - p.times[0]
        shifted.append(p.times + offset)
        t_end = shifted[-1][-1]
    transition = np.concatenate([p.transition if i == 0 else np.concatenate([[gap], p.transition[1:]])
                                 for i, p in enumerate(parts)])

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(p, attr) for p in parts])

    return Choreography(
        name=name, times=np.concatenate(shifted), transition=transition, base_pos=cat("base_pos"),
        base_quat=cat("base_quat"), joint_names=list(parts[0].joint_names), joints=cat("joints"),
        foot_pos=cat("foot_pos"), foot_quat=cat("foot_quat"), contact=cat("contact"), source=source,
        notes=sum((p.notes for p in parts), []), kind=cat("kind"), surface_point=cat("surface_point"),
        surface_normal=cat("surface_normal"), friction=cat("friction"), soles=parts[0].soles,
    )


def max_joint_speed(choreo: Choreography, reference=None, rate: float = 1000.0) -> tuple[float, str]:
    """Peak joint speed [rad/s] and which joint.

    Without `reference`: of the key-framed (non-leg) joints, linearly interpolated (exact). With
    `reference`, a hmpc.choreography.reference.ReferenceMotion of `choreo`: of every joint of its
    whole-body reference, the leg joints' rates by inverse kinematics included, sampled at `rate`
    [Hz] (at most MAX_SAMPLES samples) and, in every interval's motion, just after it starts, in its
    middle and just before it ends (a leg's rate is often largest where its motion starts or ends)."""
    if reference is None:
        speed = np.abs(np.diff(choreo.joints, axis=0)) / choreo.transition[1:, None]
        names = choreo.joint_names
    else:
        end, length = choreo.times[1:], choreo.transition[1:]
        inside = end[:, None] - length[:, None] * np.array([1.0 - 1e-6, 0.5, 1e-6])
        t = np.union1d(reference.grid(max(1.0 / rate, choreo.duration / MAX_SAMPLES), 0.0), inside.ravel())
        speed = np.abs(reference.whole_body(t).dtheta)
        names = reference.robot.joint_names
    k, j = np.unravel_index(int(np.argmax(speed)), speed.shape)
    return float(speed[k, j]), names[j]
