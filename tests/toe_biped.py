"""A URDF biped of our own whose legs end in a toe joint: hips yaw-roll-pitch, knee, ankle pitch-roll, then the
toe (pitch) 9.5 cm ahead of and 5 cm below the ankle, and two-joint arms. 26.0 kg, legs 0.78 m from the hip
joints to the sole. The foot (heel part) and the toe each carry a collision box; both bottoms lie 6 cm below the
ankle, the foot's spanning x -0.08 .. 0.08 m and the toe's 0.095 .. 0.155 m (ankle frame)."""

from __future__ import annotations

from pathlib import Path

ANKLE_TO_SOLE = 0.06  # m
HEEL_X, TOE_X = (-0.08, 0.08), (0.095, 0.155)  # m, the collision boxes' extent along x from the ankle
HALF_WIDTH = 0.05  # m, both boxes'


def _inertial(mass: float, size: tuple[float, float, float], com: tuple[float, float, float] = (0, 0, 0)) -> str:
    """A uniform box's inertia about its CoM [kg m^2]."""
    a, b, c = size
    ixx, iyy, izz = (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)
    return (f'<inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>')


def _joint(name: str, parent: str, child: str, xyz: tuple[float, float, float], axis: str, lower: float,
           upper: float, effort: float = 120.0) -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><axis xyz="{axis}"/>'
            f'<limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="10"/>'
            '<dynamics damping="0.2"/></joint>')


def _box(size: tuple[float, float, float], xyz: tuple[float, float, float]) -> str:
    shape = (f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/>'
             f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry>')
    return f"<visual>{shape}</visual><collision>{shape}</collision>"


def _leg(p: str, y: float) -> str:
    heel, toe = HEEL_X[1] - HEEL_X[0], TOE_X[1] - TOE_X[0]
    links = [
        f'<link name="{p}_hip_yaw_link">{_inertial(0.5, (0.05, 0.05, 0.05))}</link>',
        f'<link name="{p}_hip_roll_link">{_inertial(0.5, (0.05, 0.05, 0.05))}</link>',
        f'<link name="{p}_thigh">{_inertial(3.0, (0.08, 0.08, 0.36), (0, 0, -0.18))}</link>',
        f'<link name="{p}_shank">{_inertial(2.0, (0.07, 0.07, 0.36), (0, 0, -0.18))}</link>',
        f'<link name="{p}_ankle_link">{_inertial(0.3, (0.04, 0.04, 0.04))}</link>',
        f'<link name="{p}_foot">{_inertial(0.8, (heel, 0.1, 0.03), (0, 0, -0.045))}'
        f'{_box((heel, 2 * HALF_WIDTH, 0.03), ((HEEL_X[0] + HEEL_X[1]) / 2, 0, -ANKLE_TO_SOLE + 0.015))}</link>',
        f'<link name="{p}_toe_link">{_inertial(0.2, (toe, 0.1, 0.02), (toe / 2, 0, 0))}'
        f'{_box((toe, 2 * HALF_WIDTH, 0.02), (toe / 2, 0, 0.05 - ANKLE_TO_SOLE + 0.01))}</link>',
    ]
    joints = [
        _joint(f"{p}_hip_yaw", "pelvis", f"{p}_hip_yaw_link", (0, y, -0.1), "0 0 1", -1.0, 1.0),
        _joint(f"{p}_hip_roll", f"{p}_hip_yaw_link", f"{p}_hip_roll_link", (0, 0, 0), "1 0 0", -0.6, 0.6),
        _joint(f"{p}_hip_pitch", f"{p}_hip_roll_link", f"{p}_thigh", (0, 0, 0), "0 1 0", -2.0, 1.0),
        _joint(f"{p}_knee", f"{p}_thigh", f"{p}_shank", (0, 0, -0.36), "0 1 0", 0.0, 2.5),
        _joint(f"{p}_ankle_pitch", f"{p}_shank", f"{p}_ankle_link", (0, 0, -0.36), "0 1 0", -1.0, 1.0),
        _joint(f"{p}_ankle_roll", f"{p}_ankle_link", f"{p}_foot", (0, 0, 0), "1 0 0", -0.5, 0.5),
        _joint(f"{p}_toe", f"{p}_foot", f"{p}_toe_link", (TOE_X[0], 0, -0.05), "0 1 0", -0.6, 0.6, 30.0),
    ]
    return "\n  ".join(links + joints)


def _arm(p: str, y: float) -> str:
    return "\n  ".join([
        f'<link name="{p}_upper_arm">{_inertial(1.0, (0.06, 0.06, 0.25), (0, 0, -0.12))}</link>',
        f'<link name="{p}_forearm">{_inertial(0.7, (0.05, 0.05, 0.25), (0, 0, -0.12))}</link>',
        _joint(f"{p}_shoulder_pitch", "pelvis", f"{p}_upper_arm", (0, y, 0.35), "0 1 0", -2.5, 2.5, 40.0),
        _joint(f"{p}_elbow", f"{p}_upper_arm", f"{p}_forearm", (0, 0, -0.25), "0 1 0", -2.0, 0.0, 40.0),
    ])


def write_toe_biped(folder: Path) -> Path:
    """Write toe_biped.urdf into `folder`; its path."""
    body = "\n  ".join([
        f'<link name="pelvis">{_inertial(8.0, (0.2, 0.3, 0.5), (0, 0, 0.15))}'
        f'{_box((0.2, 0.3, 0.5), (0, 0, 0.15))}</link>',
        _leg("l", 0.1), _leg("r", -0.1), _arm("l", 0.2), _arm("r", -0.2),
    ])
    path = Path(folder) / "toe_biped.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="toe_biped">\n  {body}\n</robot>\n')
    return path
