"""Terrain in the MuJoCo scene: the contact surfaces of a choreography that are not the floor, as static boxes.

A surface is anything with `point` (3,) [m, world], `normal` (3,) [unit, world] and `friction` (`Surface`:
`hmpc.choreography.model.ContactSurface` is one; this module does not import the choreography). Every surface
that is not the floor (normal +z and on z = 0, within `FLOOR_TOL`) becomes a `TerrainBox`:

* its top face contains the surface point, at the face's centre, and has the surface normal;
* the face is a rectangle of half-sizes `foot_extent` + `MARGIN`, its x axis world x projected onto the face
  (the dance's forward direction), y = normal x x. `foot_extent` (`sole_extent`) is the farthest the robot's
  sole rectangle reaches from its sole frame's origin along x and along y, so the face holds a foot whose sole
  frame is at the point and faces ±x, with `MARGIN` to spare for a yaw of up to about 10°, for the point being
  the toe or heel line's centre of a pitched foot (only that line touches) and for placement errors; it stays
  narrow, so a foot beside the foothold, on the floor, does not touch the box;
* the box reaches down through the floor, its bottom face at least `DEPTH` below z = 0 (so it stands on the floor,
  whatever its inclination, and its sides hide below the floor plane);
* its friction is the surface's (the box geom has priority over the robot's geoms in MuJoCo's contact mixing, so
  the contact uses exactly that coefficient); its contact stiffness is the floor's (`SimConfig.contact_timeconst`).

`add_terrain` adds the boxes to an `mujoco.MjSpec` as geoms of the world body named ``terrain0``, ``terrain1``, ...
(they render in the video like the floor). Without a box the spec is left as it is.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from hmpc.errors import InputError

FLOOR_TOL = 1e-6  # m and unit-normal components: a surface this close to the floor plane z = 0 is the floor
MARGIN = 0.02  # m, added to the sole's reach on every side of a box's top face
DEPTH = 0.05  # m, how far a box's lowest corner reaches below the floor
MIN_NORMAL_Z = 0.25  # a foothold's normal points up: slopes up to about 75 deg
TERRAIN_RGBA = (0.55, 0.5, 0.45, 1.0)  # stone
TORSION, ROLLING = 0.005, 0.0001  # MuJoCo's torsional and rolling friction of a box, as the floor's


class Surface(Protocol):
    """A contact surface: a point of it [m, world], its unit normal (world) and its friction coefficient."""

    point: np.ndarray
    normal: np.ndarray
    friction: float


@dataclass(frozen=True)
class TerrainBox:
    """A static box of the scene: centre `pos` [m, world], orientation `rot` (3, 3) (columns: the box's x, y, z
    axes in the world; z is the surface normal), `half_size` (3,) [m], sliding `friction`; `point` and `normal`:
    the surface it stands for (the centre of its top face, and that face's normal)."""

    pos: np.ndarray
    rot: np.ndarray
    half_size: np.ndarray
    friction: float
    point: np.ndarray
    normal: np.ndarray

    def quat(self) -> np.ndarray:
        """The orientation as a unit quaternion (w, x, y, z), MuJoCo's convention."""
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(self.rot).reshape(-1))
        return q


def is_floor(surface: Surface, tol: float = FLOOR_TOL) -> bool:
    """Whether `surface` is the floor: normal +z and its point on z = 0, within `tol`."""
    normal, point = np.asarray(surface.normal, dtype=float), np.asarray(surface.point, dtype=float)
    return bool(np.abs(normal - (0.0, 0.0, 1.0)).max() <= tol and abs(point[2]) <= tol)


def sole_extent(soles: Iterable[Sequence[float]]) -> tuple[float, float]:
    """How far the sole rectangles (x_min, x_max, y_min, y_max) [m, sole frame] reach from their frame's
    origin: (max |x|, max |y|) over the corners of all of them."""
    rects = np.abs(np.asarray(list(soles), dtype=float).reshape(-1, 4))
    return float(rects[:, :2].max()), float(rects[:, 2:].max())


def _face_axes(normal: np.ndarray) -> np.ndarray:
    """The top face's frame (columns x, y, z) for a unit `normal` (z): x is world x projected onto the face."""
    x = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    x /= np.linalg.norm(x)  # |x|^2 = 1 - n_x^2 >= n_z^2 > 0 for a foothold
    return np.column_stack([x, np.cross(normal, x), normal])


def terrain_box(surface: Surface, foot_extent: tuple[float, float], margin: float = MARGIN,
                depth: float = DEPTH) -> TerrainBox:
    """The box of one surface that is not the floor (see the module docstring); an InputError where its normal
    is not finite, has zero length or does not point up (z component below `MIN_NORMAL_Z`), or its friction is
    not positive."""
    point = np.asarray(surface.point, dtype=float).reshape(3)
    normal = np.asarray(surface.normal, dtype=float).reshape(3)
    friction = float(surface.friction)
    length = float(np.linalg.norm(normal))
    if not (np.all(np.isfinite(point)) and np.isfinite(length) and length > 1e-9):
        raise InputError(None, f"terrain surface at {point.tolist()}: normal {normal.tolist()} is not a direction")
    normal = normal / length
    if normal[2] < MIN_NORMAL_Z:
        raise InputError(None, f"terrain surface at {point.tolist()}: normal {normal.round(3).tolist()} does not "
                               f"point up (z component below {MIN_NORMAL_Z}): not a foothold")
    if not friction > 0.0:
        raise InputError(None, f"terrain surface at {point.tolist()}: friction {friction} is not positive")
    rot = _face_axes(normal)
    a, b = foot_extent[0] + margin, foot_extent[1] + margin
    # the bottom face's highest corner: the top face's, down the box's height along -normal
    top = point[2] + a * abs(rot[2, 0]) + b * abs(rot[2, 1])
    h = max((top + depth) / (2.0 * normal[2]), margin)
    return TerrainBox(pos=point - h * normal, rot=rot, half_size=np.array([a, b, h]), friction=friction,
                      point=point, normal=normal)


def terrain_boxes(surfaces: Iterable[Surface], foot_extent: tuple[float, float] = (0.15, 0.05),
                  margin: float = MARGIN) -> list[TerrainBox]:
    """One `TerrainBox` for every surface that is not the floor, in order. `foot_extent`: (x, y) reach [m] of the
    sole from its frame's origin (`sole_extent`; the default: humanoid32's sole (-0.10, 0.15, -0.05, 0.05))."""
    return [terrain_box(s, foot_extent, margin) for s in surfaces if not is_floor(s)]


def choreography_surfaces(choreo) -> list[Surface]:
    """The contact surfaces of a choreography (`Choreography.surfaces()`, floor first): the terrain of a run."""
    return list(choreo.surfaces())


def add_terrain(spec: mujoco.MjSpec, boxes: Sequence[TerrainBox], solref: Sequence[float]) -> list[str]:
    """Add `boxes` to `spec`'s world body as box geoms colliding with the robot (contype and conaffinity 1, as
    the floor), with contact `solref` (MuJoCo's (time constant [s], damping ratio)); their names, in order."""
    names = []
    for i, box in enumerate(boxes):
        geom = spec.worldbody.add_geom()
        geom.name, geom.type = f"terrain{i}", mujoco.mjtGeom.mjGEOM_BOX
        geom.size, geom.pos, geom.quat = box.half_size, box.pos, box.quat()
        geom.contype, geom.conaffinity, geom.priority = 1, 1, 1
        geom.friction = [box.friction, TORSION, ROLLING]
        geom.solref = list(solref)
        geom.rgba = TERRAIN_RGBA
        names.append(geom.name)
    return names
