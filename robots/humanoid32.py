"""Builder of hmpc's default robot, `humanoid32`: run it to rewrite humanoid32.xml and
humanoid32.robot.yaml beside it (``python -m robots.humanoid32``).

A 32-DoF torque-controlled humanoid in the layout of the paper's RHP-S1: torso yaw and
pitch, neck yaw and pitch, 8 joints per arm, 6 per leg (hip yaw-roll-pitch, knee,
ankle roll-pitch), knees that stretch fully (range starts at 0), flat rectangular soles.
Link offsets, masses, joint ranges and Choreonoid joint ids follow the public
stand-in model of that robot (57.32 kg; an arm 13.8 %, a leg 14.3 % of the mass), so
that Choreonoid pose sequences made for it drive this robot. Inertias are those of the
solid primitive shapes drawn here; armature, damping and torque limits are our own
estimates for an electric life-size humanoid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpc.robot.meta import Foot, RobotMeta
from hmpc.robot.spec import (
    Geom,
    Inertial,
    Joint,
    Link,
    RobotSpec,
    Site,
    axis_angle_matrix,
    box_inertia,
    cylinder_inertia,
    site_pose,
)

NAME = "humanoid32"
X, Y, Z = np.eye(3)
DEG = np.pi / 180.0

# sole rectangle in the sole frame [m]: the flat-contact CoP range of the paper's setup
SOLE = (-0.10, 0.15, -0.05, 0.05)
ANKLE_TO_SOLE = 0.104  # [m] ankle axes to sole
SOLE_THICKNESS = 0.03

GREY = (0.35, 0.37, 0.42, 1.0)
LIGHT = (0.82, 0.83, 0.86, 1.0)
ACCENT = (0.95, 0.55, 0.15, 1.0)


def _capsule(radius: float, z0: float, z1: float, rgba=GREY) -> Geom:
    """A capsule along the link z axis between heights z0 and z1 [m]."""
    return Geom("capsule", (radius, abs(z1 - z0) / 2.0), pos=np.array([0.0, 0.0, (z0 + z1) / 2.0]), rgba=rgba)


def _link(name, parent, pos, axis, rng_deg, cid, mass, com, inertia, geoms=(), *,
          torque, armature, damping, rot=None, sites=()) -> Link:
    joint = Joint(
        name=name, axis=np.asarray(axis, dtype=float), range=(rng_deg[0] * DEG, rng_deg[1] * DEG),
        armature=armature, damping=damping, torque_limit=torque, choreonoid_id=cid,
    )
    return Link(
        name=name + "_link", parent=parent, pos=np.asarray(pos, dtype=float),
        rot=np.eye(3) if rot is None else rot,
        inertial=Inertial(mass, np.asarray(com, dtype=float), inertia),
        joint=joint, geoms=list(geoms), sites=list(sites),
    )


def _leg(side: str, sign: float, first_id: int) -> list[Link]:
    s = side[0]
    base = "pelvis"
    big = dict(armature=0.05, damping=0.2)
    hip_r = (-45, 45)  # wide enough for the side steps of the shared Part 2 sequence (-38 deg at a key frame)
    knee = dict(armature=0.05, damping=0.2)
    sole_x = (SOLE[0] + SOLE[1]) / 2.0
    foot_geom = Geom(
        "box", ((SOLE[1] - SOLE[0]) / 2.0, (SOLE[3] - SOLE[2]) / 2.0, SOLE_THICKNESS / 2.0),
        pos=np.array([sole_x, 0.0, -ANKLE_TO_SOLE + SOLE_THICKNESS / 2.0]), rgba=ACCENT, name=f"{s}_sole_box",
    )
    return [
        _link(f"{s}_hip_yaw", base, (0, sign * 0.08, 0), Z, (-90, 90), first_id, 0.7, (0, 0, 0),
              cylinder_inertia(0.7, 0.05, 0.06), [Geom("sphere", (0.05,), rgba=GREY)], torque=200, **big),
        _link(f"{s}_hip_roll", f"{s}_hip_yaw_link", (0, 0, -0.055), X, hip_r, first_id + 1, 0.05, (0, 0, 0),
              box_inertia(0.05, 0.06, 0.06, 0.06), torque=300, **big),
        _link(f"{s}_hip_pitch", f"{s}_hip_roll_link", (0, 0, 0), Y, (-110, 35), first_id + 2, 3.0, (0, 0, -0.17),
              cylinder_inertia(3.0, 0.06, 0.34), [_capsule(0.06, -0.03, -0.31, LIGHT)], torque=300, **big),
        _link(f"{s}_knee", f"{s}_hip_pitch_link", (0, 0, -0.36), Y, (0, 140), first_id + 3, 3.1, (0, 0, -0.15),
              cylinder_inertia(3.1, 0.055, 0.32), [_capsule(0.055, -0.03, -0.31, LIGHT)], torque=300, **knee),
        _link(f"{s}_ankle_roll", f"{s}_knee_link", (0, 0, -0.36), X, (-40, 40), first_id + 4, 0.06, (0, 0, 0),
              box_inertia(0.06, 0.05, 0.05, 0.05), torque=200, armature=0.03, damping=0.1),
        _link(f"{s}_ankle_pitch", f"{s}_ankle_roll_link", (0, 0, 0), Y, (-90, 40), first_id + 5, 1.3,
              (sole_x, 0, -0.07), box_inertia(1.3, 0.25, 0.10, 0.06), [foot_geom], torque=200,
              armature=0.03, damping=0.1, sites=[Site(f"{s}_sole", np.array([0.0, 0.0, -ANKLE_TO_SOLE]))]),
    ]


def _arm(side: str, sign: float, first_id: int, roll_deg, wrist_roll_deg) -> list[Link]:
    s = side[0]
    chest = "torso_pitch_link"
    # the left hand link is turned half a turn about z, as on the reference model, so
    # that hand angles of pose sequences made for it mean the same here
    hand_rot = axis_angle_matrix(Z, np.pi) if sign > 0 else np.eye(3)
    shoulder = dict(armature=0.03, damping=0.1)
    small = dict(armature=0.01, damping=0.05)
    return [
        _link(f"{s}_shoulder_pitch", chest, (0, sign * 0.18, 0.33), Y, (-180, 180), first_id, 1.9, (0, 0, 0),
              cylinder_inertia(1.9, 0.06, 0.10), [Geom("sphere", (0.065,), rgba=GREY)], torque=150, **shoulder),
        _link(f"{s}_shoulder_roll", f"{s}_shoulder_pitch_link", (0, 0, -0.04), X, roll_deg, first_id + 1, 0.3,
              (0, 0, 0), box_inertia(0.3, 0.06, 0.06, 0.06), torque=150, **shoulder),
        _link(f"{s}_shoulder_yaw", f"{s}_shoulder_roll_link", (0, 0, 0), Z, (-180, 180), first_id + 2, 2.4,
              (0, 0, -0.12), cylinder_inertia(2.4, 0.05, 0.24), [_capsule(0.045, -0.02, -0.22, LIGHT)],
              torque=100, **shoulder),
        _link(f"{s}_elbow_pitch", f"{s}_shoulder_yaw_link", (0, 0, -0.26), Y, (-135, 0), first_id + 3, 0.2,
              (0, 0, 0), box_inertia(0.2, 0.06, 0.06, 0.06), [Geom("sphere", (0.045,), rgba=GREY)],
              torque=100, **shoulder),
        _link(f"{s}_elbow_yaw", f"{s}_elbow_pitch_link", (0, 0, 0), Z, (-180, 180), first_id + 4, 1.4,
              (0, 0, -0.11), cylinder_inertia(1.4, 0.04, 0.20), [_capsule(0.04, -0.03, -0.20, LIGHT)],
              torque=60, **small),
        _link(f"{s}_wrist_roll", f"{s}_elbow_yaw_link", (0, 0, -0.23), X, wrist_roll_deg, first_id + 5, 0.06,
              (0, 0, 0), box_inertia(0.06, 0.04, 0.04, 0.04), torque=40, **small),
        _link(f"{s}_wrist_yaw", f"{s}_wrist_roll_link", (0, 0, 0), Z, (-90, 90), first_id + 6, 1.6,
              (0, 0, -0.09), box_inertia(1.6, 0.075, 0.04, 0.12),
              [Geom("box", (0.0375, 0.02, 0.06), pos=np.array([0.0, 0.0, -0.09]), rgba=GREY)], torque=40, **small),
        _link(f"{s}_hand", f"{s}_wrist_yaw_link", (0, -sign * 0.02, -0.08), X, (-60, 120), first_id + 7, 0.04,
              (0, 0, -0.03), box_inertia(0.04, 0.02, 0.03, 0.06),
              [Geom("box", (0.01, 0.015, 0.03), pos=np.array([0.0, 0.0, -0.03]), rgba=ACCENT)],
              torque=20, armature=0.005, damping=0.02, rot=hand_rot),
    ]


def build() -> tuple[RobotSpec, RobotMeta]:
    pelvis = Link(
        "pelvis", None, np.array([0.0, 0.0, 0.0]), np.eye(3),
        Inertial(4.2, np.zeros(3), box_inertia(4.2, 0.16, 0.26, 0.12)),
        geoms=[Geom("box", (0.08, 0.13, 0.06), rgba=GREY)],
    )
    trunk = dict(armature=0.05, damping=0.2)
    torso = [
        _link("torso_yaw", "pelvis", (0, 0, 0.145), Z, (-30, 30), 6, 0.6, (0, 0, 0),
              cylinder_inertia(0.6, 0.06, 0.06), torque=300, **trunk),
        _link("torso_pitch", "torso_yaw_link", (0, 0, 0), Y, (-30, 70), 7, 18.8, (-0.05, 0, 0.2),
              box_inertia(18.8, 0.22, 0.32, 0.42),
              [Geom("box", (0.11, 0.16, 0.20), pos=np.array([-0.05, 0.0, 0.2]), rgba=LIGHT)], torque=300, **trunk),
        _link("neck_yaw", "torso_pitch_link", (0, 0, 0.45), Z, (-180, 180), 14, 0.1, (0, 0, 0),
              cylinder_inertia(0.1, 0.03, 0.04), torque=30, armature=0.005, damping=0.02),
        _link("neck_pitch", "neck_yaw_link", (0, 0, 0), Y, (-30, 30), 15, 1.4, (0, 0, 0.08),
              0.4 * 1.4 * 0.09**2 * np.eye(3), [Geom("sphere", (0.09,), pos=np.array([0.0, 0.0, 0.08]), rgba=LIGHT)],
              torque=30, armature=0.005, damping=0.02),
    ]
    links = (
        [pelvis] + torso[:2] + _leg("left", 1.0, 0) + _leg("right", -1.0, 8) + torso[2:]
        + _arm("left", 1.0, 16, (-40, 105), (-50, 90)) + _arm("right", -1.0, 24, (-105, 40), (-90, 50))
    )
    spec = RobotSpec(NAME, links)

    joints = {link.joint.name: link for link in links if link.joint is not None}
    nominal = {}
    for s, sign in (("l", 1.0), ("r", -1.0)):
        nominal |= {f"{s}_hip_pitch": -0.25, f"{s}_knee": 0.5, f"{s}_ankle_pitch": -0.25}
        nominal |= {f"{s}_shoulder_pitch": 0.2, f"{s}_shoulder_roll": sign * 0.15, f"{s}_elbow_pitch": -0.5}
    sole_z = site_pose(spec, "l_sole", nominal)[0][2]

    def names(prefix: str, parts: list[str]) -> list[str]:
        return [f"{prefix}_{p}" for p in parts]

    leg = ["hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_roll", "ankle_pitch"]
    arm = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow_pitch", "elbow_yaw",
           "wrist_roll", "wrist_yaw", "hand"]
    meta = RobotMeta(
        name=NAME,
        mjcf=Path(f"{NAME}.xml"),
        base_link="pelvis",
        feet={side: Foot(f"{side[0]}_sole", f"{side[0]}_ankle_pitch_link", SOLE) for side in ("left", "right")},
        torso=["torso_yaw", "torso_pitch"],
        head=["neck_yaw", "neck_pitch"],
        arms={side: names(side[0], arm) for side in ("left", "right")},
        legs={side: names(side[0], leg) for side in ("left", "right")},
        choreonoid_ids={name: link.joint.choreonoid_id for name, link in joints.items()},
        nominal_joints=nominal,
        nominal_base_height=float(-sole_z),
        cd_length_scale=0.9,  # [m] the CD-MPC weights were tuned with it (nominal CoM: 0.93 m)
    )
    return spec, meta


def write(folder: Path) -> tuple[Path, Path]:
    spec, meta = build()
    xml = folder / f"{NAME}.xml"
    xml.write_text(spec.to_mjcf())
    meta_path = folder / f"{NAME}.robot.yaml"
    meta.save(meta_path)
    return xml, meta_path


if __name__ == "__main__":
    for p in write(Path(__file__).resolve().parent):
        print(p)
