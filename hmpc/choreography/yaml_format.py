"""hmpc's own choreography format (YAML), read and validated against a robot.

The format (``format: hmpc-choreography``, ``version: 1``)::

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
1e-6; within 1e-3, projected onto the nearest rotation with a note). A joint a key
frame does not list keeps its value from the key frame before (the first key frame:
the robot's nominal posture). A foot in contact lies flat on
the ground: its sole at z = 0 and level, within 1e-6.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpc.choreography.files import ROTATION_TOL, FileReader, read_yaml
from hmpc.choreography.model import FOOT_KEYS, FORMAT, GROUND_TOL, VERSION, Choreography, upper_body_joints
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
                            notes=self.projection_note(), **arrays)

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


