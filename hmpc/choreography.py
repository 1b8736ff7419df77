"""Key-pose choreographies: the data model and hmpc's YAML format.

A choreography is a list of key frames (paper §II). Each key frame holds its time
[s], the base link pose in the world, the angles [rad] of the joints that are not
leg joints (upper body, head and arms), the pose of each sole frame in the world and
each foot's contact state (flat contact or float). Leg joint angles are not stored:
they follow from the base and sole poses by leg inverse kinematics.

The YAML format (``format: hmpc-choreography``, ``version: 1``)::

    name: my_dance
    keyframes:
      - time: 0.0                      # s, strictly increasing
        transition: 0.2                # optional, s: the motion into this key frame
                                       #   fills its last 0.2 s (default: the whole interval)
        base: {pos: [0, 0, 0.85], rpy: [0, 0, 0]}     # or quat: [w, x, y, z]
        joints: {torso_yaw: 0.1, l_shoulder_pitch: -0.5}
        left_foot:  {pos: [0, 0.08, 0], rpy: [0, 0, 0], contact: true}
        right_foot: {pos: [0, -0.08, 0], rpy: [0, 0, 0], contact: true}

Rotations are given as ``rpy`` (roll, pitch, yaw [rad], R = Rz Ry Rx), ``quat``
(w, x, y, z, unit within 1e-6) or ``matrix`` (9 numbers row-major, a rotation within
1e-6). A joint a key frame does not list keeps its value from the key frame before
(the first key frame: the robot's nominal posture). A foot in contact lies flat on
the ground: its sole at z = 0 and level, within 1e-6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from hmpc.errors import InputError
from hmpc.robot_meta import SIDES
from hmpc.rotations import matrix_to_quat, quat_multiply, quat_to_matrix, rotation_error, rpy_to_matrix

FORMAT = "hmpc-choreography"
VERSION = 1
ROTATION_TOL = 1e-6
GROUND_TOL = 1e-6
FOOT_KEYS = {"left": "left_foot", "right": "right_foot"}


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
    contact: np.ndarray  # (K, 2) bool
    source: Path | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def n_keyframes(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def stance(self) -> np.ndarray:
        """(K-1, 2) bool: foot in stance over each interval (in contact at both ends, not moving)."""
        moved = (np.abs(np.diff(self.foot_pos, axis=0)).max(-1) > 1e-9) | (
            np.abs(np.abs(np.sum(self.foot_quat[1:] * self.foot_quat[:-1], -1)) - 1.0) > 1e-12)
        return self.contact[1:] & self.contact[:-1] & ~moved

    def lift_offs(self) -> list[tuple[str, float]]:
        """(side, time [s]) of every lift-off: a foot on the ground at a key frame that moves in
        the interval after it (a foot that only touches down for an instant between two swing
        intervals leaves the ground too). The time is when the motion starts."""
        leave = self.contact[:-1] & ~self.stance()
        start = self.times[1:] - self.transition[1:]
        return sorted(((SIDES[i], float(start[k])) for k, i in zip(*np.nonzero(leave))), key=lambda e: e[1])

    def contact_phases(self) -> dict[str, list[dict]]:
        """Per foot, the maximal runs of stance or swing intervals: {start, end, stance}."""
        stance = self.stance()
        phases: dict[str, list[dict]] = {}
        for i, side in enumerate(SIDES):
            runs: list[dict] = []
            for k in range(len(stance)):
                s = bool(stance[k, i])
                if runs and runs[-1]["stance"] == s:
                    runs[-1]["end"] = float(self.times[k + 1])
                else:
                    runs.append({"start": float(self.times[k]), "end": float(self.times[k + 1]), "stance": s})
            phases[side] = runs
        return phases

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
                frame[FOOT_KEYS[side]] = {"pos": _floats(self.foot_pos[k, i]), "quat": _floats(self.foot_quat[k, i]),
                                          "contact": bool(self.contact[k, i])}
            frames.append(frame)
        doc = {"format": FORMAT, "version": VERSION, "name": self.name, "keyframes": frames}
        header = "# hmpc choreography (see hmpc/choreography.py): SI units, angles rad, quaternions (w, x, y, z)\n"
        return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_yaml())


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v).ravel()]


def upper_body_joints(robot) -> list[str]:
    """The joints a key frame sets by name: every joint that is not a leg joint, in robot order."""
    legs = set(robot.meta.legs["left"]) | set(robot.meta.legs["right"])
    return [n for n in robot.joint_names if n not in legs]


def load_choreography(path: str | Path, robot) -> Choreography:
    """Read and validate an hmpc choreography YAML against a robot (hmpc.robot.Robot)."""
    path = Path(path)
    raw = read_yaml(path, "choreography")
    return _Reader(path, robot).choreography(raw)


def read_yaml(path: Path, what: str):
    """YAML of a user file, with every failure as one-line InputError."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, f"no such {what} file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from None
    if not data.strip():
        raise InputError(path, "the file is empty")
    if b"\0" in data:
        raise InputError(path, "not a text file (binary data)")
    try:
        return yaml.safe_load(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (not UTF-8)") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or "syntax error"
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise InputError(path, f"YAML syntax error: {problem}{where}") from None


class FileReader:
    """Validation of a user file for a robot: every problem is an InputError naming the file
    and where in it (`where`, e.g. "key frame 3 (t = 1.2 s): ")."""

    def __init__(self, path: Path, robot):
        self.path, self.robot = path, robot
        self.where = ""

    def fail(self, problem: str) -> InputError:
        return InputError(self.path, f"{self.where}{problem}")

    def number(self, value, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{what} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(f"{what} is {value} (NaN or inf)")
        return float(value)

    def vector(self, value, n: int, what: str) -> np.ndarray:
        if not isinstance(value, (list, tuple)):
            raise self.fail(f"{what} must be a list of {n} numbers")
        if len(value) != n:
            raise self.fail(f"{what} has {len(value)} numbers, expected {n}")
        return np.array([self.number(v, what) for v in value])

    def rotation_matrix(self, value, what: str) -> np.ndarray:
        """A 3x3 rotation from 9 numbers, row-major, within ROTATION_TOL."""
        rot = self.vector(value, 9, what).reshape(3, 3)
        err = float(rotation_error(rot))
        if err > ROTATION_TOL:
            raise self.fail(f"{what} is not a rotation matrix (error {err:.3g}, tolerance 1e-6)")
        return rot


class _Reader(FileReader):
    """Turns the YAML mapping into a validated Choreography, naming the key frame of each problem."""

    def choreography(self, raw) -> Choreography:
        if not isinstance(raw, dict):
            raise self.fail("top level must be a mapping with 'keyframes'")
        if raw.get("format", FORMAT) != FORMAT:
            raise self.fail(f"format is {raw.get('format')!r}, expected {FORMAT!r}")
        if raw.get("version", VERSION) != VERSION:
            raise self.fail(f"version {raw.get('version')!r} is not supported (expected {VERSION})")
        frames = raw.get("keyframes")
        if not isinstance(frames, list) or len(frames) < 2:
            raise self.fail("'keyframes' must be a list of at least two key frames")
        names = upper_body_joints(self.robot)
        index = {n: i for i, n in enumerate(names)}
        legs = set(self.robot.joint_names) - set(names)
        current = self.robot.nominal_theta()[[self.robot.index[n] for n in names]]
        out = {k: [] for k in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat",
                               "contact")}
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
                if name in legs:
                    raise self.fail(f"joint {name!r} is a leg joint: legs follow the feet by inverse kinematics")
                if name not in index:
                    raise self.fail(f"unknown joint {name!r} (robot {self.robot.name} has no such joint)")
                current[index[name]] = self.number(value, f"joint {name}")
            feet = [self.foot(frame.get(FOOT_KEYS[side]), side) for side in SIDES]
            for key, value in (("times", t), ("transition", transition), ("base_pos", pos), ("base_quat", quat),
                               ("joints", current), ("foot_pos", [f[0] for f in feet]),
                               ("foot_quat", [f[1] for f in feet]), ("contact", [f[2] for f in feet])):
                out[key].append(value)
        arrays = {k: np.array(v, dtype=bool if k == "contact" else float) for k, v in out.items()}
        return Choreography(name=str(raw.get("name") or self.path.stem), joint_names=names, source=self.path,
                            **arrays)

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

    def foot(self, raw, side: str) -> tuple[np.ndarray, np.ndarray, bool]:
        key = FOOT_KEYS[side]
        pos, quat = self.pose(raw, key)
        contact = raw.get("contact")
        if not isinstance(contact, bool):
            raise self.fail(f"{key} contact must be true or false")
        if contact:
            tilt = float(np.arccos(np.clip(quat_to_matrix(quat)[2, 2], -1.0, 1.0)))
            if abs(pos[2]) > GROUND_TOL or tilt > GROUND_TOL:
                raise self.fail(f"{key} is in contact but not on the ground (sole height {pos[2]:.6g} m, "
                                f"tilt {tilt:.3g} rad; tolerance 1e-6)")
        return pos, quat, contact


BUILTIN_DANCE = "dance"


def choreography_dir() -> Path:
    """The folder of the built-in choreographies (the `choreography` package data)."""
    from importlib import resources

    return Path(str(resources.files("choreography")))


def builtin_choreographies() -> list[str]:
    return sorted(p.stem for p in choreography_dir().glob("*.yaml"))


def resolve_choreography(spec: str | Path | None) -> Path:
    """The file of a CHOREO argument: a built-in name, a project YAML or a Choreonoid .pseq."""
    text = BUILTIN_DANCE if spec is None else str(spec)
    path = Path(text)
    if spec is not None and (path.suffix in (".yaml", ".yml", ".pseq") or path.is_file()):
        if not path.is_file():
            raise InputError(path, "no such choreography file")
        return path
    builtin = choreography_dir() / f"{text}.yaml"
    if builtin.is_file():  # a built-in name, also where a folder of that name is in the working directory
        return builtin
    if path.is_dir():
        raise InputError(path, "a folder, not a choreography file")
    raise InputError(None, f"unknown choreography {text!r} (built-in: {', '.join(builtin_choreographies())}; "
                           "or give a .yaml or .pseq file)")


def load(spec: str | Path | None, robot) -> Choreography:
    """Load a CHOREO argument for `robot`: our YAML (key frames, or parts played in turn) or a .pseq."""
    path = resolve_choreography(spec)
    if path.suffix == ".pseq":
        from hmpc.pseq import import_pseq

        return import_pseq(path, robot)
    raw = read_yaml(path, "choreography")
    if isinstance(raw, dict) and "parts" in raw:
        return _load_parts(path, raw, robot)
    return _Reader(path, robot).choreography(raw)


def _load_parts(path: Path, raw: dict, robot) -> Choreography:
    """A sequence of parts (files relative to this one), each starting `gap` seconds after
    the previous part's last key frame (the time between them is one interpolated interval)."""
    parts = raw["parts"]
    if not isinstance(parts, list) or not parts or not all(isinstance(p, str) for p in parts):
        raise InputError(path, "'parts' must list choreography files")
    gap = raw.get("gap", 1.0)
    if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not gap > 0:
        raise InputError(path, f"'gap' must be a positive number of seconds, got {gap!r}")
    loaded = []
    for name in parts:
        part_path = path.parent / name
        if part_path.resolve() == path.resolve():
            raise InputError(path, "a part cannot be the file itself")
        loaded.append(load(part_path, robot))
    return concatenate(loaded, float(gap), name=str(raw.get("name") or path.stem), source=path)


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
                   foot_pos=place(part.foot_pos), foot_quat=rotate(part.foot_quat))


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
        notes=sum((p.notes for p in parts), []),
    )


def max_joint_speed(choreo: Choreography) -> tuple[float, str]:
    """Peak speed [rad/s] of the linearly interpolated key-framed joints, and which joint."""
    speed = np.abs(np.diff(choreo.joints, axis=0)) / choreo.transition[1:, None]
    k, j = np.unravel_index(int(np.argmax(speed)), speed.shape)
    return float(speed[k, j]), choreo.joint_names[j]
