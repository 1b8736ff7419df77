"""Writes hmpc's built-in dance: part1.yaml, part2.yaml and dance.yaml (both parts).

Run ``python -m choreography.make_dance`` after changing the moves below; the YAML
files are committed and are what hmpc reads (a test checks they match this script).

The dance is our own choreography for the default robot (humanoid32), in two parts
as in the paper: an 11 s introduction (26 key frames) and a 24 s main part (81 key
frames). It has steps in place, side steps, a turn, fast arm swings and torso twists,
on nearly stretched knees (base 0.865 m up: knees at about 0.35 rad).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
HEIGHT = 0.865  # m, base height: knees nearly stretched
STEP_HEIGHT = 0.05  # m, sole height of a lifted foot at mid-swing
HIP_Y = 0.08  # m, feet under the hips
# humanoid32's leg geometry [m], for keeping every key pose within reach
HIP_DROP, THIGH, SHANK, ANKLE_TO_SOLE = 0.055, 0.36, 0.36, 0.104
MIN_KNEE = 0.15  # rad: the knees bend at least this much in every key pose

# Arm poses by name: angles [rad] of (shoulder_pitch, shoulder_roll, shoulder_yaw, elbow_pitch) for the
# left arm; the right arm mirrors roll and yaw. Shoulder pitch < 0 raises the arm forward, roll > 0
# (left) lifts it sideways, elbow pitch < 0 bends it.
ARMS = {
    "down": (0.2, 0.15, 0.0, -0.5),
    "side": (0.0, 1.45, 0.0, -0.2),
    "up": (-2.9, 0.25, 0.0, -0.1),
    "front": (-1.5, 0.1, 0.0, -0.2),
    "back": (0.8, 0.2, 0.0, -0.3),
    "bent": (-0.4, 0.6, 0.3, -1.9),
    "wave": (-0.3, 1.2, 0.0, -1.6),
    "hips": (0.3, 0.7, 0.8, -1.8),
    "punch": (-1.55, 0.05, 0.0, 0.0),
    "guard": (-1.2, 0.3, 0.4, -2.0),
}


@dataclass
class Foot:
    x: float
    y: float
    yaw: float = 0.0
    z: float = 0.0

    @property
    def contact(self) -> bool:
        return self.z == 0.0


@dataclass
class Pose:
    """The whole key pose: base, torso and arms, feet."""

    base: list[float] = field(default_factory=lambda: [0.0, 0.0, HEIGHT])
    yaw: float = 0.0  # base yaw [rad]
    joints: dict[str, float] = field(default_factory=dict)
    feet: dict[str, Foot] = field(default_factory=lambda: {"left": Foot(0.0, HIP_Y), "right": Foot(0.0, -HIP_Y)})


class Dance:
    """Accumulates key frames: each call of `key` adds one after `dt` seconds."""

    def __init__(self, name: str):
        self.name = name
        self.t = 0.0
        self.pose = Pose()
        self.frames: list[dict] = []
        self.key(0.0)

    def reachable_height(self) -> float:
        """The base height: HEIGHT, lowered where a leg would bend its knee less than MIN_KNEE."""
        p = self.pose
        reach = math.sqrt(THIGH**2 + SHANK**2 + 2 * THIGH * SHANK * math.cos(MIN_KNEE))
        height = HEIGHT
        for side, sign in (("left", 1.0), ("right", -1.0)):
            f = p.feet[side]
            hip = (p.base[0] - sign * HIP_Y * math.sin(p.yaw), p.base[1] + sign * HIP_Y * math.cos(p.yaw))
            horizontal = math.hypot(hip[0] - f.x, hip[1] - f.y)
            height = min(height, f.z + ANKLE_TO_SOLE + HIP_DROP + math.sqrt(reach**2 - horizontal**2))
        return height

    def key(self, dt: float, transition: float | None = None, **changes) -> Dance:
        self.t = round(self.t + dt, 6)
        self.pose.base[2] = self.reachable_height()
        for name, value in changes.items():
            self.pose.joints[name] = float(value)
        frame = {"time": self.t}
        if transition is not None:
            frame["transition"] = transition
        p = self.pose
        frame["base"] = {"pos": [round(v, 6) for v in p.base], "rpy": [0.0, 0.0, round(p.yaw, 6)]}
        if p.joints:
            frame["joints"] = {k: round(v, 6) for k, v in p.joints.items()}
            p.joints = {}
        for side, f in p.feet.items():
            frame[f"{side}_foot"] = {"pos": [round(f.x, 6), round(f.y, 6), round(f.z, 6)],
                                     "rpy": [0.0, 0.0, round(f.yaw, 6)], "contact": f.contact}
        self.frames.append(frame)
        return self

    # ---- moves ----------------------------------------------------------------------
    def arms(self, left: str, right: str | None = None) -> dict[str, float]:
        """Joint changes for named arm poses (right mirrors left by default)."""
        out = {}
        for side, name, sign in (("l", left, 1.0), ("r", right or left, -1.0)):
            pitch, roll, yaw, elbow = ARMS[name]
            out |= {f"{side}_shoulder_pitch": pitch, f"{side}_shoulder_roll": sign * roll,
                    f"{side}_shoulder_yaw": sign * yaw, f"{side}_elbow_pitch": elbow}
        return out

    def centre(self, over: str | None = None, share: float = 0.8) -> None:
        """Put the base between the feet, or `share` of the way over one foot."""
        f = self.pose.feet
        mid = [(f["left"].x + f["right"].x) / 2, (f["left"].y + f["right"].y) / 2]
        if over is not None:
            mid = [mid[0] + share * (f[over].x - mid[0]), mid[1] + share * (f[over].y - mid[1])]
        self.pose.base[0], self.pose.base[1] = mid

    def step(self, side: str, dx: float = 0.0, dy: float = 0.0, dyaw: float = 0.0, shift: float = 0.3,
             swing: float = 0.25, land: float = 0.3, **joints) -> Dance:
        """Weight over the other foot, lift `side` (half way), put it down displaced, recentre."""
        other = "right" if side == "left" else "left"
        self.centre(over=other)
        self.key(shift, **joints)
        foot = self.pose.feet[side]
        target = Foot(foot.x + dx, foot.y + dy, foot.yaw + dyaw)
        self.pose.feet[side] = Foot((foot.x + target.x) / 2, (foot.y + target.y) / 2, (foot.yaw + target.yaw) / 2,
                                    STEP_HEIGHT)
        self.pose.yaw += dyaw / 2
        self.key(swing)
        self.pose.feet[side] = target
        self.pose.yaw += dyaw / 2
        self.key(land)
        return self

    def write(self, path: Path) -> None:
        doc = {"format": "hmpc-choreography", "version": 1, "name": self.name, "robot": "humanoid32",
               "keyframes": copy.deepcopy(self.frames)}
        header = f"# hmpc's built-in dance, {self.name}: written by choreography/make_dance.py, do not edit by hand\n"
        path.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110))


def part1() -> Dance:
    """Introduction: 26 key frames over about 11 s."""
    d = Dance("part1")
    d.key(1.5, **d.arms("side"))
    d.key(0.5, **d.arms("up"))
    d.key(0.5, torso_yaw=0.4, **d.arms("side"))
    d.key(0.5, torso_yaw=-0.4, **d.arms("wave", "down"))
    d.key(0.5, torso_yaw=0.0, **d.arms("down", "wave"))
    d.step("left", **d.arms("front"))                      # step in place
    d.step("right", **d.arms("side"))
    d.centre()
    d.key(0.4, torso_pitch=0.3, **d.arms("back"))
    d.key(0.4, torso_pitch=0.0, **d.arms("up"))
    d.step("left", dy=0.1, **d.arms("side"))               # side step out ...
    d.step("right", dy=0.1, **d.arms("hips"))              # ... and follow
    d.centre()
    d.key(0.4, torso_yaw=0.45, **d.arms("punch", "guard"))
    d.key(0.3, torso_yaw=-0.45, **d.arms("guard", "punch"))
    d.key(0.4, torso_yaw=0.0, **d.arms("down"))
    d.key(0.6, **d.arms("side"))
    d.key(0.6, **d.arms("wave"))
    d.key(0.6, **d.arms("down"))
    return d


def part2() -> Dance:
    """Main part: 81 key frames over about 24 s."""
    d = Dance("part2")
    d.key(0.6, **d.arms("bent"))
    d.key(0.3, torso_yaw=0.35, **d.arms("punch", "bent"))
    d.key(0.3, torso_yaw=-0.35, **d.arms("bent", "punch"))
    d.key(0.3, torso_yaw=0.35, **d.arms("punch", "bent"))
    d.key(0.3, torso_yaw=0.0, **d.arms("up"))
    for side, arms in (("left", "front"), ("right", "side"), ("left", "up"), ("right", "down")):
        d.step(side, shift=0.3, swing=0.25, land=0.25, **d.arms(arms))        # steps in place, faster
    d.centre()
    d.key(0.4, **d.arms("wave", "side"))
    d.key(0.3, **d.arms("side", "wave"))
    d.key(0.3, **d.arms("wave", "side"))
    d.key(0.3, **d.arms("side"))
    d.step("right", dy=-0.1, **d.arms("up", "side"))                          # side steps to the right
    d.step("left", dy=-0.1, **d.arms("side", "up"))
    d.step("right", dy=-0.1, **d.arms("up", "side"))
    d.step("left", dy=-0.1, **d.arms("down"))
    d.centre()
    d.key(0.4, torso_pitch=0.35, **d.arms("back"))
    d.key(0.3, torso_pitch=0.0, **d.arms("front"))
    d.key(0.3, **d.arms("up"))
    turn = 0.4  # rad per step: a quarter turn to the left in two pairs of steps, then back
    for _ in range(2):
        d.step("left", dyaw=turn, **d.arms("side"))
        d.step("right", dyaw=turn, **d.arms("hips"))
    d.centre()
    d.key(0.4, torso_yaw=0.4, **d.arms("punch", "guard"))
    d.key(0.3, torso_yaw=-0.4, **d.arms("guard", "punch"))
    for _ in range(2):
        d.step("right", dyaw=-turn, **d.arms("side"))
        d.step("left", dyaw=-turn, **d.arms("front"))
    d.centre()
    d.key(0.4, torso_yaw=0.0, **d.arms("up"))
    d.step("left", dy=0.1, **d.arms("side"))                                  # side steps back to the left
    d.step("right", dy=0.1, **d.arms("wave", "side"))
    d.step("left", dy=0.1, **d.arms("side", "wave"))
    d.step("right", dy=0.1, **d.arms("down"))
    d.centre()
    d.key(0.4, torso_pitch=0.3, **d.arms("bent"))
    d.key(0.3, torso_pitch=0.0, torso_yaw=0.4, **d.arms("punch", "bent"))
    d.key(0.3, torso_yaw=-0.4, **d.arms("bent", "punch"))
    d.key(0.3, torso_yaw=0.0, **d.arms("up"))
    d.key(0.6, **d.arms("down"))
    return d


def write() -> list[Path]:
    paths = []
    for dance in (part1(), part2()):
        path = HERE / f"{dance.name}.yaml"
        dance.write(path)
        paths.append(path)
    whole = HERE / "dance.yaml"
    whole.write_text("# hmpc's built-in dance: both parts, one second apart (written by make_dance.py)\n"
                     + yaml.safe_dump({"name": "dance", "parts": ["part1.yaml", "part2.yaml"], "gap": 1.0},
                                      sort_keys=False))
    return paths + [whole]


if __name__ == "__main__":
    for p in write():
        print(p)
