"""The choreography data model: key frames as arrays, and how choreographies combine.

A choreography is a list of key frames (paper §II). Each key frame holds its time
[s], the base link pose in the world, the angles [rad] of the joints that are not
leg joints (upper body, head and arms), the pose of each sole frame in the world and
each foot's contact state (flat contact or float). Leg joint angles are not stored:
they follow from the base and sole poses by leg inverse kinematics.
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
VERSION = 1
GROUND_TOL = 1e-6
MAX_SAMPLES = 10 ** 6  # of max_joint_speed's regular grid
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
    tempo: float = 1.0  # the playing speed applied by `at_tempo` (1: the file's own times)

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
        header = "# hmpc choreography (see docs/choreography.md): SI units, angles rad, quaternions (w, x, y, z)\n"
        return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_yaml())


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v).ravel()]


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
