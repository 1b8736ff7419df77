"""hmpc's own choreography format (YAML), read and validated against a robot.

The format (``format: hmpc-choreography``, ``version: 2``; version 1 files read too)::

    name: my_dance
    keyframes:
      - time: 0.0                      # s, strictly increasing
        transition: 0.2                # optional, s: the motion into this key frame
                                       #   fills its last 0.2 s (default: the whole interval)
        base: {pos: [0, 0, 0.85], rpy: [0, 0, 0]}     # or quat: [w, x, y, z]
        joints: {torso_yaw: 0.1, l_shoulder_pitch: -0.5}
        left_foot:  {pos: [0, 0.08, 0], rpy: [0, 0, 0], contact: flat}
        right_foot: {pos: [0.3, -0.08, 0.04], rpy: [0.2, 0, 0], contact: flat,
                     surface: {point: [0.3, -0.08, 0.04], normal: [0, -0.199, 0.980], friction: 2.0}}

Rotations are given as ``rpy`` (roll, pitch, yaw [rad], R = Rz Ry Rx), ``quat``
(w, x, y, z, unit within 1e-6) or ``matrix`` (9 numbers row-major, a rotation within
1e-6; within 1e-3, projected onto the nearest rotation with a note). A joint a key
frame does not list keeps its value from the key frame before (the first key frame:
the robot's nominal posture).

A foot's ``contact`` is free, flat, toe or heel (a line contact on the sole's front or back
edge, x_max or x_min of the robot's sole rectangle); true and false read as flat and free.
Its surface is the floor by default (a contact within 1e-6 of lying on z = 0). A foot marked
``true`` must lie on the floor, as in version 1; a flat, toe or heel foot off the floor without
a ``surface`` defines one from its pose (`model.derived_surface`, with a note). A given surface
(``point`` [m], ``normal``, ``friction`` > 0, default 2) must carry the contact within 5 mm and
0.05 rad (`model.surface_misfit`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpc.choreography.files import ROTATION_TOL, FileReader, read_yaml, short_repr
from hmpc.choreography.model import (
    FLOOR,
    FOOT_KEYS,
    FORMAT,
    FRICTION,
    GROUND_TOL,
    KINDS,
    READ_VERSIONS,
    Choreography,
    ContactSurface,
    contact_centre,
    derived_surface,
    robot_soles,
    surface_misfit,
    upper_body_joints,
)
from hmpc.choreography.retarget import JointNaming, clip_to_limits, retarget_positions
from hmpc.errors import InputError
from hmpc.robot.meta import SIDES
from hmpc.rotations import matrix_to_quat, quat_to_matrix, rpy_to_matrix


def load_choreography(path: str | Path, robot) -> Choreography:
    """Read and validate an hmpc choreography YAML against a robot (hmpc.robot.model.Robot)."""
    path = Path(path)
    raw = read_yaml(path, "choreography")
    return YamlReader(path, robot).choreography(raw)



class YamlReader(FileReader):
    """Turns the YAML mapping into a validated Choreography, naming the key frame of each problem."""

    def choreography(self, raw) -> Choreography:
        if not isinstance(raw, dict):
            raise self.fail("top level must be a mapping with 'keyframes'")
        if raw.get("format", FORMAT) != FORMAT:
            raise self.fail(f"format is {raw.get('format')!r}, expected {FORMAT!r}")
        version = raw.get("version", READ_VERSIONS[-1])
        if isinstance(version, bool) or version not in READ_VERSIONS:
            raise self.fail(f"version {short_repr(version)} is not supported (expected 1 or 2)")
        frames = raw.get("keyframes")
        if not isinstance(frames, list) or len(frames) < 2:
            raise self.fail("'keyframes' must be a list of at least two key frames")
        names = upper_body_joints(self.robot)
        index = {n: i for i, n in enumerate(names)}
        legs = set(self.robot.joint_names) - set(names)
        source = self.source_robot(raw.get("robot"))
        naming = JointNaming(self.robot, source)
        keyed: set[str] = set()
        current = self.robot.nominal_theta()[[self.robot.index[n] for n in names]]
        out = {k: [] for k in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat",
                               "kind", "surface_point", "surface_normal", "friction")}
        self.soles = robot_soles(self.robot)
        for k, frame in enumerate(frames):
            self.where = f"key frame {k}: "
            if not isinstance(frame, dict):
                raise self.fail("must be a mapping")
            t = self.number(frame.get("time"), "time")
            self.where = f"key frame {k} (t = {t:g} s): "
            if out["times"] and not t > out["times"][-1]:
                raise self.fail(f"time {t:g} s does not increase (previous key frame at {out['times'][-1]:g} s)")
            interval = t - out["times"][-1] if out["times"] else 0.0
            transition = interval
            if "transition" in frame and k > 0:
                transition = self.number(frame["transition"], "transition")
                if not 0.0 < transition <= interval + 1e-12:
                    raise self.fail(f"transition {transition:g} s must be in (0, {interval:g}] s")
            pos, quat = self.pose(frame.get("base"), "base")
            joints = frame.get("joints") or {}
            if not isinstance(joints, dict):
                raise self.fail("'joints' must map joint names to angles")
            current = current.copy()
            for name, value in joints.items():
                angle = self.number(value, f"joint {name}")
                try:
                    mapped = naming.resolve(str(name))
                except KeyError:
                    raise self.fail(f"unknown joint {name!r} (robot {self.robot.name} has no such joint, and it is "
                                    "no joint role)") from None
                if mapped is None:
                    continue
                joint, factor = mapped
                if joint in legs:
                    raise self.fail(f"joint {name!r} is a leg joint: legs follow the feet by inverse kinematics")
                current[index[joint]] = factor * angle
                keyed.add(joint)
            feet = [self.foot(frame.get(FOOT_KEYS[side]), i) for i, side in enumerate(SIDES)]
            for key, value in (("times", t), ("transition", transition), ("base_pos", pos), ("base_quat", quat),
                               ("joints", current), ("foot_pos", [f[0] for f in feet]),
                               ("foot_quat", [f[1] for f in feet]), ("kind", [f[2] for f in feet]),
                               ("surface_point", [f[3].point for f in feet]),
                               ("surface_normal", [f[3].normal for f in feet]),
                               ("friction", [f[3].friction for f in feet])):
                out[key].append(value)
        arrays = {k: np.array(v, dtype="<U4" if k == "kind" else float) for k, v in out.items()}
        notes = naming.notes(names, keyed)
        if source is not None:
            arrays, scaled = retarget_positions(arrays, source, self.robot)
            notes.append(scaled)
        if naming.by_role or source is not None:
            arrays["joints"], clipped = clip_to_limits(arrays["joints"], names, self.robot)
            notes += clipped
        return Choreography(name=str(raw.get("name") or self.path.stem), joint_names=names, source=self.path,
                            notes=self.notes + self.projection_note() + notes, contact=arrays["kind"] != "free",
                            soles=self.soles, **arrays)

    def source_robot(self, name):
        """The robot a choreography names (``robot:``) where it is another robot hmpc can load by name, else None
        (a name hmpc cannot load: noted, the joints taken by name or role and the lengths as written)."""
        if name is None or name == self.robot.name:
            return None
        if not isinstance(name, str):
            raise self.fail(f"robot must be a robot name, got {short_repr(name)}")
        from hmpc.robot.model import Robot

        try:
            return Robot.load(name)
        except (InputError, FileNotFoundError, KeyError, ValueError):
            self.notes.append(f"written for robot {name}, which hmpc cannot load: joints taken by name or role, "
                              "lengths as written")
            return None

    def pose(self, raw, what: str) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(raw, dict) or "pos" not in raw:
            raise self.fail(f"'{what}' must be a mapping with pos and a rotation (rpy, quat or matrix)")
        pos = self.vector(raw["pos"], 3, f"{what} pos")
        given = [key for key in ("rpy", "quat", "matrix") if key in raw]
        if len(given) != 1:
            raise self.fail(f"'{what}' needs exactly one of rpy, quat or matrix")
        if given[0] == "rpy":
            rot = rpy_to_matrix(self.vector(raw["rpy"], 3, f"{what} rpy"))
            return pos, matrix_to_quat(rot)
        if given[0] == "quat":
            quat = self.vector(raw["quat"], 4, f"{what} quat")
            if abs(np.linalg.norm(quat) - 1.0) > ROTATION_TOL:
                raise self.fail(f"{what} quat is not a rotation: norm {np.linalg.norm(quat):.9g} (tolerance 1e-6)")
            return pos, quat / np.linalg.norm(quat)
        return pos, matrix_to_quat(self.rotation_matrix(raw["matrix"], f"{what} matrix"))

    def foot(self, raw, i: int) -> tuple[np.ndarray, np.ndarray, str, ContactSurface]:
        """A foot of a key frame: sole position [m], quaternion, contact kind and surface (a free foot's:
        the floor under it)."""
        key = FOOT_KEYS[SIDES[i]]
        pos, quat = self.pose(raw, key)
        contact = raw.get("contact")
        if isinstance(contact, bool):
            kind = "flat" if contact else "free"
        elif isinstance(contact, str) and contact in KINDS:
            kind = contact
        else:
            raise self.fail(f"{key} contact must be one of {', '.join(KINDS)} (or true / false), got "
                            f"{short_repr(contact)}")
        if kind == "free":
            if "surface" in raw:
                raise self.fail(f"{key} is free (contact {contact!r}) but gives a surface")
            return pos, quat, kind, ContactSurface(pos * [1.0, 1.0, 0.0], FLOOR.normal)
        centre = contact_centre(pos, quat, kind, self.soles[i])
        if "surface" in raw:
            surface = self.surface(raw["surface"], key)
            misfit = surface_misfit(pos, quat, kind, self.soles[i], surface)
            if misfit is not None:
                raise self.fail(f"{key}'s {kind} contact is not on its surface: {misfit} (tolerance 5 mm, 0.05 rad)")
        elif surface_misfit(pos, quat, kind, self.soles[i], FLOOR, (GROUND_TOL, GROUND_TOL)) is None:
            surface = FLOOR
        elif contact is True:
            tilt = float(np.arccos(np.clip(quat_to_matrix(quat)[2, 2], -1.0, 1.0)))
            raise self.fail(f"{key} is in contact but not on the ground (sole height {pos[2]:.6g} m, "
                            f"tilt {tilt:.3g} rad; tolerance 1e-6; for a foothold off the floor write "
                            "contact: flat)")
        else:
            surface = derived_surface(pos, quat, kind, self.soles[i])
            self.notes.append(f"{self.where}{key}'s {kind} contact is off the floor: on the surface through "
                              f"{_rounded(surface.point)} with normal {_rounded(surface.normal)}, from its pose")
        if surface.is_floor():
            surface = ContactSurface(centre * [1.0, 1.0, 0.0], FLOOR.normal, surface.friction)
        return pos, quat, kind, surface

    def surface(self, raw, key: str) -> ContactSurface:
        """A `surface` mapping: point [m], normal (any length, made unit), friction (> 0, default 2)."""
        if not isinstance(raw, dict) or "point" not in raw or "normal" not in raw:
            raise self.fail(f"{key} surface must be a mapping with point and normal (and friction)")
        unknown = [k for k in raw if k not in ("point", "normal", "friction")]
        if unknown:
            raise self.fail(f"{key} surface: unknown key {short_repr(unknown[0])} (expected point, normal, friction)")
        point = self.vector(raw["point"], 3, f"{key} surface point")
        normal = self.vector(raw["normal"], 3, f"{key} surface normal")
        with np.errstate(all="ignore"):
            length = float(np.linalg.norm(normal))
        if not np.isfinite(length) or not length > 1e-9:
            raise self.fail(f"{key} surface normal {_rounded(normal)} has no direction (length {length:.3g})")
        friction = self.number(raw.get("friction", FRICTION), f"{key} surface friction")
        if not friction > 0.0:
            raise self.fail(f"{key} surface friction must be positive, got {friction:g}")
        return ContactSurface(point, normal if abs(length - 1.0) <= 4e-16 else normal / length, friction)


def _rounded(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
