"""Writes the contact test sequences of this folder for humanoid32 (our own moves, in our YAML):
toe_step.yaml, heel_touch.yaml, moonwalk.yaml and inclined_step.yaml; and spin.yaml, stepping turns in place
(two full turns in all, both ways: the CD-MPC's base-rotation charts, issue 13).

Run ``python tests/data/choreo/make_contacts.py`` after changing the moves below; the YAML files are
committed (tests/test_choreo_contacts.py checks they match this script). Toe and heel poses turn a
flat sole about its toe or heel line (the sole rectangle's x_max or x_min edge, from the robot's
metadata), so the line stays where it is on the floor.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import yaml

from hmpc.robot.model import Robot
from hmpc.rotations import matrix_to_rpy, rpy_to_matrix

HERE = Path(__file__).resolve().parent
HEIGHT = 0.85  # m, base height with both soles on the floor
HIP_Y = 0.08  # m, feet under the hips
DIGITS = 12  # decimals written (a toe line stays in place to 1e-12 m)


class Sequence:
    """Key frames: each `key` adds one after `dt` s with the current base (position [m], yaw [rad]) and feet
    (a foot: sole position [m], rpy [rad], contact kind and optionally a surface), the feet first at ±`width` [m]
    across."""

    def __init__(self, name: str, robot: Robot, width: float = HIP_Y):
        self.name, self.t, self.frames = name, 0.0, []
        self.sole = {side: robot.meta.feet[side].sole for side in ("left", "right")}
        self.base, self.yaw = [0.0, 0.0, HEIGHT], 0.0
        self.joints: dict[str, float] = {}
        self.feet = {side: {"pos": [0.0, sign * width, 0.0], "rpy": [0.0, 0.0, 0.0], "contact": "flat"}
                     for side, sign in (("left", 1.0), ("right", -1.0))}
        self.key(0.0)

    def key(self, dt: float, **joints: float) -> Sequence:
        self.t = round(self.t + dt, 6)
        frame = {"time": self.t, "base": {"pos": [round(v, DIGITS) for v in self.base],
                                          "rpy": [0.0, 0.0, round(self.yaw, DIGITS)]}}
        if joints:
            frame["joints"] = {k: float(v) for k, v in joints.items()}
        for side, foot in self.feet.items():
            out = copy.deepcopy(foot)
            out["pos"] = [round(v, DIGITS) for v in out["pos"]]
            out["rpy"] = [round(v, DIGITS) for v in out["rpy"]]
            frame[f"{side}_foot"] = out
        self.frames.append(frame)
        return self

    def over(self, side: str | None, share: float = 0.85, height: float = HEIGHT) -> None:
        """Base between the feet, or `share` of the way over one foot's sole centre, at `height` [m]."""
        f = {s: np.array(v["pos"]) for s, v in self.feet.items()}
        mid = (f["left"] + f["right"]) / 2
        if side is not None:
            mid = mid + share * (f[side] - mid)
        self.base = [float(mid[0]), float(mid[1]), height]

    def roll(self, side: str, line: str, pitch: float) -> None:
        """Turn `side`'s sole about its toe or heel line to `pitch` [rad] (yaw 0, on the floor), the
        line in place; pitch 0 puts it flat."""
        foot = self.feet[side]
        x_min, x_max, y_min, y_max = self.sole[side]
        rot = rpy_to_matrix(foot["rpy"])
        pos = np.array(foot["pos"], dtype=float)
        pivot = pos + rot @ [x_max if line == "toe" else x_min, 0.5 * (y_min + y_max), 0.0]
        new = rpy_to_matrix([0.0, pitch, float(matrix_to_rpy(rot)[2])])
        foot["pos"] = [float(v) for v in pivot + new @ rot.T @ (pos - pivot)]
        foot["rpy"] = [float(v) for v in matrix_to_rpy(new)]
        foot["contact"] = "flat" if pitch == 0.0 else line

    def move(self, side: str, dx: float = 0.0, dz: float = 0.0, contact: str = "free", dy: float = 0.0,
             **extra) -> None:
        foot = self.feet[side]
        foot["pos"] = [foot["pos"][0] + dx, foot["pos"][1] + dy, foot["pos"][2] + dz]
        foot["contact"] = contact
        foot.pop("surface", None)
        foot.update(extra)

    def write(self, folder: Path = HERE) -> Path:
        doc = {"format": "hmpc-choreography", "version": 2, "name": self.name, "robot": "humanoid32",
               "keyframes": self.frames}
        path = folder / f"{self.name}.yaml"
        header = f"# {self.name}: written by tests/data/choreo/make_contacts.py, do not edit by hand\n"
        path.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110))
        return path


def toe_step(robot: Robot) -> Sequence:
    """A step forward with the left foot finished on the ball of the foot (it lands on its toe and
    rolls down flat), then the right heel raised onto its toe in place and lowered (flat, toe, flat)."""
    s = Sequence("toe_step", robot)
    s.over("right")
    s.key(0.8)
    s.move("left", dx=0.06, dz=0.05)
    s.key(0.5)
    s.move("left", dx=0.06, dz=-0.05, contact="flat")
    s.roll("left", "toe", 0.25)
    s.key(0.5)
    s.roll("left", "toe", 0.0)
    s.key(0.6)
    s.over(None)
    s.key(0.7)
    s.over("left")
    s.key(0.7)
    s.roll("right", "toe", 0.3)
    s.key(0.7)
    s.key(0.5)
    s.roll("right", "toe", 0.0)
    s.key(0.6)
    s.over(None)
    s.key(0.6)
    return s


def heel_touch(robot: Robot) -> Sequence:
    """The left heel touched on the floor in front, toes up, held, and the foot brought back."""
    s = Sequence("heel_touch", robot)
    s.over("right", share=0.9)
    s.key(0.8)
    s.move("left", dx=0.08, dz=0.05)
    s.key(0.5)
    s.move("left", dx=0.06, dz=-0.05, contact="flat")
    s.roll("left", "heel", -0.3)
    s.key(0.5, l_shoulder_pitch=-0.6, r_shoulder_pitch=0.5)
    s.key(0.8, l_shoulder_pitch=0.5, r_shoulder_pitch=-0.6)
    s.roll("left", "heel", 0.0)
    s.move("left", dx=-0.07, dz=0.05)
    s.key(0.5)
    s.move("left", dx=-0.07, dz=-0.05, contact="flat")
    s.key(0.5, l_shoulder_pitch=0.2, r_shoulder_pitch=0.2)
    s.over(None)
    s.key(0.8)
    return s


def moonwalk(robot: Robot) -> Sequence:
    """Three moonwalk steps backwards: the weight on one flat foot while the other, on its toe, slides
    back past it; then that foot's heel drops (the weight goes over it) as the other rolls onto its toe."""
    s = Sequence("moonwalk", robot)
    s.over("right")
    s.key(0.8)
    s.roll("left", "toe", 0.3)
    s.key(0.5)
    carrying, sliding = "right", "left"
    for slide in (-0.12, -0.24, -0.24):
        s.move(sliding, dx=slide, contact="toe")
        s.key(0.6)
        s.roll(sliding, "toe", 0.0)
        s.roll(carrying, "toe", 0.3)
        s.over(sliding)
        s.key(0.5)
        carrying, sliding = sliding, carrying
    s.roll(sliding, "toe", 0.0)
    s.over(None)
    s.key(0.6)
    s.key(0.5)
    return s


def inclined_step(robot: Robot) -> Sequence:
    """The left foot steps 0.2 m out to the side onto a foothold 0.04 m high whose surface is inclined 12
    degrees (rising towards the body's middle: the sole rolled), stands there with the weight shared, and steps
    back down. Sideways, so that the foothold (a box a sole and a margin wide, hmpc.loop.terrain) stays clear of
    where the foot stood."""
    s = Sequence("inclined_step", robot)
    slope = -math.radians(12.0)
    s.over("right")
    s.key(0.8)
    s.move("left", dy=0.1, dz=0.08)
    s.feet["left"]["rpy"] = [slope / 2, 0.0, 0.0]
    s.key(0.5)
    s.move("left", dy=0.1, dz=-0.04, contact="flat")
    s.feet["left"]["rpy"] = [slope, 0.0, 0.0]
    normal = rpy_to_matrix([slope, 0.0, 0.0])[:, 2]
    s.feet["left"]["surface"] = {"point": [round(v, DIGITS) for v in s.feet["left"]["pos"]],
                                 "normal": [round(float(v), DIGITS) for v in normal], "friction": 2.0}
    s.key(0.5)
    s.over(None, height=HEIGHT)
    s.key(0.8, l_shoulder_roll=0.6, r_shoulder_roll=-0.6)
    s.key(0.8, l_shoulder_roll=0.15, r_shoulder_roll=-0.15)
    s.over("right")
    s.key(0.8)
    s.move("left", dy=-0.1, dz=0.04)
    s.feet["left"]["rpy"] = [slope / 2, 0.0, 0.0]
    s.key(0.5)
    s.move("left", dy=-0.1, dz=-0.08, contact="flat")
    s.feet["left"]["rpy"] = [0.0, 0.0, 0.0]
    s.key(0.5)
    s.over(None)
    s.key(0.8)
    return s


SPIN_WIDTH = 0.23  # m between the feet: at 45 degrees to each other the soles keep 2 cm apart
SPIN_STEP = math.radians(45.0)  # the turn of one step
SPIN_TIMES = (0.4, 0.3, 0.3)  # s: the weight over the stance foot, the swing foot at mid-step, landed


def spin_step(s: Sequence, side: str, yaw: float) -> None:
    """`side` steps to heading `yaw` [rad] beside the stance foot: SPIN_WIDTH from it, across the mean of the two
    headings (so the feet stand symmetric about it, toes in or out); three key frames: the weight over the stance
    foot, the foot lifted 5 cm half-way (position and heading), then down flat. The base yaw is the mean of the
    feet's headings (the swing foot's at each key), so the base turns over the stance foot."""
    stance = "right" if side == "left" else "left"
    sign = 1.0 if side == "left" else -1.0
    start, hold = s.feet[side]["rpy"][2], s.feet[stance]["rpy"][2]
    old, origin = np.array(s.feet[side]["pos"]), np.array(s.feet[stance]["pos"])
    across = 0.5 * (hold + yaw)
    new = origin + sign * SPIN_WIDTH * np.array([-math.sin(across), math.cos(across), 0.0])
    s.over(stance)
    s.yaw = 0.5 * (start + hold)
    s.key(SPIN_TIMES[0])
    for pos, heading, contact, dt in ((0.5 * (old + new) + [0.0, 0.0, 0.05], 0.5 * (start + yaw), "free",
                                       SPIN_TIMES[1]), (new, yaw, "flat", SPIN_TIMES[2])):
        s.feet[side] = {"pos": [float(v) for v in pos], "rpy": [0.0, 0.0, heading], "contact": contact}
        s.yaw = 0.5 * (heading + hold)
        s.key(dt)


def spin(robot: Robot) -> Sequence:
    """Stepping turns in place, 2 full turns in all: 450 degrees to the left, then 270 back to the right (the base
    yaw ends at 180 degrees). Each step turns the swing foot 45 degrees past the stance foot's heading (90 degrees
    in the air; the first and the squaring steps 45), so the base turns 45 degrees a step, 225 within 15 key
    frames while it turns."""
    s = Sequence("spin", robot, width=SPIN_WIDTH / 2)
    s.over(None)
    s.key(0.8)
    side = "left"
    for direction, steps in ((1.0, 10), (-1.0, 6)):
        if direction < 0:  # the foot that leads the other way goes first
            side = "right" if side == "left" else "left"
        for _ in range(steps):
            other = "right" if side == "left" else "left"
            spin_step(s, side, s.feet[other]["rpy"][2] + direction * SPIN_STEP)
            side = other
        spin_step(s, side, s.feet["right" if side == "left" else "left"]["rpy"][2])  # square up
    s.over(None)
    s.key(0.6)
    s.key(0.6)
    return s


def write(folder: Path = HERE) -> list[Path]:
    robot = Robot.load("humanoid32")
    return [make(robot).write(folder) for make in (toe_step, heel_touch, moonwalk, inclined_step, spin)]


if __name__ == "__main__":
    for path in write():
        print(path)
