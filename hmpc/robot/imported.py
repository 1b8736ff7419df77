"""What every robot importer hands on: a parsed robot, and the writing of its MJCF and metadata.

An importer (`body_reader` for Choreonoid ``.body`` files, `urdf_import` for URDF) turns its file
into a `ParsedRobot`: a `RobotSpec` with fixed links merged, the frame of every link of the file in
the spec, hints for the feet, and one-line notes of what it left out or made up.
`hmpc.robot.infer.write_import` then infers the metadata and writes ``OUT.xml`` and ``OUT.robot.yaml``.

Frames: a `Pose` is (position [m], rotation) of a frame in the frame of the spec link that
carries it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from hmpc.errors import InputError
from hmpc.robot.spec import Geom, Inertial, RobotSpec

T = TypeVar("T")
Pose = tuple[np.ndarray, np.ndarray]  # (position [m], rotation) in a link frame
TORQUE_LEVER = 0.25  # the default torque limit: the robot's weight at this fraction of its nominal CoM height


def default_torque_limit(mass: float, com_height: float, gravity: float = 9.81) -> float:
    """The torque limit [N m] a joint whose file gives none gets: the whole weight m g [N] at a lever of
    `TORQUE_LEVER` times the nominal CoM height above the soles [m], rounded up to 10 N m. A stance leg's joints
    carry the weight at levers of a few centimetres to a few decimetres; the rule scales with the robot (57 kg,
    0.8 m: 120 N m; SR1, 131 kg: 250 N m), where one fixed value either starves a heavy robot or lets a light
    one's arms push like its legs."""
    return float(10.0 * np.ceil(mass * gravity * TORQUE_LEVER * com_height / 10.0))


@dataclass
class ImportResult:
    """What an import wrote: the MJCF, its metadata, joint count, total mass [kg], notes."""

    out: Path
    meta_path: Path
    n_dof: int
    mass: float
    notes: list[str]


@dataclass
class ParsedRobot:
    """A robot read from a file, before its metadata is inferred.

    `frames` maps every link of the file to the link of `spec` carrying it and its pose in
    that link's frame; `sole_centres` (from the file's foot hints, None where not given) and
    `force_sensors` are in the frame of the `spec` link they are keyed by; `torque_defaulted` names the joints
    whose torque limit the file does not give. `skipped_meshes`
    lists, per spec link, the mesh files that did not convert (missing or unreadable: the
    link gets a visual stand-in). `initial_angles` [rad] is the file's initial posture by joint.
    """

    path: Path
    spec: RobotSpec
    frames: dict[str, tuple[str, Pose]]
    notes: list[str]
    sole_centres: dict[str, np.ndarray | None] = field(default_factory=dict)
    force_sensors: dict[str, list[np.ndarray]] = field(default_factory=dict)
    skipped_meshes: dict[str, list[str]] = field(default_factory=dict)
    initial_angles: dict[str, float] = field(default_factory=dict)
    # joints whose file gives no torque limit: `infer.robot_meta` gives them `default_torque_limit`
    torque_defaulted: list[str] = field(default_factory=list)

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def checked(self, call: Callable[[], T]) -> T:
        """`call()` with the spec's ValueErrors as InputErrors naming the file."""
        try:
            return call()
        except ValueError as exc:
            raise InputError(self.path, f"invalid robot: {exc}") from None


# ---- frames and rigid bodies ---------------------------------------------------------------

def tidy(a) -> np.ndarray:
    """Round-off removed (entries within 1e-12 of 0 or +-1 snapped), so that identity
    rotations stay exact in the MJCF."""
    a = np.array(a, dtype=float)
    a[np.abs(a) < 1e-12] = 0.0
    near_one = np.abs(np.abs(a) - 1.0) < 1e-12
    a[near_one] = np.sign(a[near_one])
    return a


def moved_inertial(inertial: Inertial, pose: Pose) -> Inertial:
    """The same body described in the frame where `pose` is given."""
    p, r = pose
    return Inertial(inertial.mass, p + r @ inertial.com, r @ inertial.inertia @ r.T)


def moved_geom(geom: Geom, pose: Pose) -> Geom:
    """The same geom in the frame where `pose` is given."""
    p, r = pose
    return dataclasses.replace(geom, pos=tidy(p + r @ geom.pos), rot=tidy(r @ geom.rot))


def combined_inertial(parts: list[Inertial]) -> Inertial:
    """One rigid body of several (one frame): total mass, mass-weighted CoM, inertia about it
    by the parallel-axis theorem."""
    if len(parts) == 1:
        return parts[0]
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * p.com for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        inertia += p.inertia + p.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return Inertial(mass, com, inertia)


def short(value, limit: int = 60) -> str:
    """A value for a one-line message, cut to `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
