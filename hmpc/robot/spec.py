"""A robot description independent of file formats, and its MJCF writer.

`RobotSpec` is the one intermediate form between robot sources (our own builder
scripts, Choreonoid ``.body`` files, URDF) and the MJCF file that MuJoCo and pinocchio
both load. Frames: every link frame is given relative to its parent link frame;
inertial, geometry and site poses relative to their link frame. Units are SI,
angles radians, quaternions (w, x, y, z) as in MJCF.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from hmpc.rotations import matrix_to_quat

GEOM_TYPES = ("box", "sphere", "capsule", "cylinder", "mesh")


@dataclass
class Inertial:
    """Mass [kg], centre of mass [m] in the link frame, inertia [kg m^2] about the CoM."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray  # 3x3, link-frame axes

    def validate(self, where: str) -> None:
        if not np.isfinite(self.mass) or self.mass <= 0.0:
            raise ValueError(f"{where}: mass must be positive, got {self.mass}")
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise ValueError(f"{where}: inertia must be a finite 3x3 matrix")
        if np.max(np.abs(inertia - inertia.T)) > 1e-9 * max(1.0, np.max(np.abs(inertia))):
            raise ValueError(f"{where}: inertia is not symmetric")
        eig = np.linalg.eigvalsh(inertia)
        if eig[0] <= 0.0:
            raise ValueError(f"{where}: inertia is not positive definite (eigenvalues {eig})")
        # triangle inequality of principal moments (physical realizability), with slack
        if eig[2] > eig[0] + eig[1] + 1e-9 * eig[2]:
            raise ValueError(f"{where}: inertia violates the triangle inequality (eigenvalues {eig})")


@dataclass
class Mesh:
    """A mesh asset: a file MuJoCo reads (STL, OBJ, MSH) or inline `vertices` [m] (n x 3) and
    triangles `faces` (m x 3 vertex indices), scaled per axis by `scale`. Its vertices are in
    the frame of the geoms that use it (MuJoCo keeps a mesh geom where the file puts it)."""

    name: str
    file: Path | None = None
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass
class Geom:
    """A shape. size follows MJCF: box half-sizes, sphere (r,), capsule and cylinder
    (r, half-length) along the geom's z axis; a mesh geom has no size and names its `mesh`."""

    type: str
    size: tuple[float, ...]
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rot: np.ndarray = field(default_factory=lambda: np.eye(3))
    collide: bool = True
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.75, 1.0)
    name: str | None = None
    mesh: str | None = None


@dataclass
class Site:
    """A named frame on a link (e.g. a sole centre)."""

    name: str
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rot: np.ndarray = field(default_factory=lambda: np.eye(3))


@dataclass
class Joint:
    """A revolute joint about `axis` (unit, link frame), angles in rad, torque in N m."""

    name: str
    axis: np.ndarray
    range: tuple[float, float] | None = None
    armature: float = 0.0  # reflected rotor inertia [kg m^2]
    damping: float = 0.0  # viscous damping [N m s/rad]
    torque_limit: float = 100.0  # [N m]
    choreonoid_id: int | None = None
    velocity_limit: float | None = None  # [rad/s], not part of the MJCF (metadata only)


@dataclass
class Link:
    """A rigid body. The root link (parent None) carries the free joint."""

    name: str
    parent: str | None
    pos: np.ndarray
    rot: np.ndarray
    inertial: Inertial
    joint: Joint | None = None
    geoms: list[Geom] = field(default_factory=list)
    sites: list[Site] = field(default_factory=list)


@dataclass
class RobotSpec:
    """A tree of links, listed parents before children."""

    name: str
    links: list[Link]
    root_joint_name: str = "root"
    meshes: list[Mesh] = field(default_factory=list)

    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(name)

    def children(self, name: str | None) -> list[Link]:
        return [link for link in self.links if link.parent == name]

    @property
    def root(self) -> Link:
        roots = self.children(None)
        if len(roots) != 1:
            raise ValueError(f"robot {self.name!r} must have exactly one root link, has {len(roots)}")
        return roots[0]

    @property
    def joints(self) -> list[Joint]:
        return [link.joint for link in self.links if link.joint is not None]

    @property
    def mass(self) -> float:
        return float(sum(link.inertial.mass for link in self.links))

    def validate(self) -> None:
        """Raise ValueError naming the first structural or physical problem."""
        names = [link.name for link in self.links]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"duplicate link names {dup}")
        seen: set[str] = set()
        root = self.root
        mesh_names = {mesh.name for mesh in self.meshes}
        if len(mesh_names) != len(self.meshes):
            raise ValueError("duplicate mesh names")
        for link in self.links:
            if link.parent is not None and link.parent not in seen:
                raise ValueError(f"link {link.name!r}: parent {link.parent!r} is not listed before it")
            seen.add(link.name)
            link.inertial.validate(f"link {link.name!r}")
            if link is not root and link.joint is None:
                raise ValueError(f"link {link.name!r}: only the root may lack a joint (fixed joints are merged)")
            if link.joint is not None:
                axis = np.asarray(link.joint.axis, dtype=float)
                if axis.shape != (3,) or not np.isclose(np.linalg.norm(axis), 1.0, atol=1e-9):
                    raise ValueError(f"joint {link.joint.name!r}: axis must be a unit 3-vector")
                rng = link.joint.range
                if rng is not None and not rng[0] < rng[1]:
                    raise ValueError(f"joint {link.joint.name!r}: range {rng} is empty")
            for geom in link.geoms:
                if geom.type not in GEOM_TYPES:
                    raise ValueError(f"link {link.name!r}: unknown geometry type {geom.type!r}")
                if geom.type == "mesh" and geom.mesh not in mesh_names:
                    raise ValueError(f"link {link.name!r}: mesh geometry names no mesh asset ({geom.mesh!r})")
                if geom.type != "mesh" and (not geom.size or any(not (s > 0.0) for s in geom.size)):
                    raise ValueError(f"link {link.name!r}: geometry sizes must be positive")
        joint_names = [j.name for j in self.joints]
        if len(set(joint_names)) != len(joint_names):
            raise ValueError("duplicate joint names")

    def to_mjcf(self, folder: str | Path | None = None) -> str:
        """The MJCF text: one free-floating tree, motor actuators, no floor. Mesh files are
        named relative to `folder` (where the MJCF is written), absolute without it."""
        self.validate()
        out = [
            f"<mujoco model={quoteattr(self.name)}>",
            '  <compiler angle="radian" autolimits="true"/>',
            "  <default>",
            "    <!-- robot geoms collide with the world (floor) only, never with each other -->",
            '    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.02 0.001"/>',
            "  </default>",
        ]
        if self.meshes:
            out.append("  <asset>")
            out += [f"    {_mesh_element(mesh, folder)}" for mesh in self.meshes]
            out.append("  </asset>")
        out.append("  <worldbody>")
        self._write_body(self.root, out, 2)
        out.append("  </worldbody>")
        out.append("  <actuator>")
        for joint in self.joints:
            lim = _num(joint.torque_limit)
            out.append(
                f'    <motor name={quoteattr(joint.name)} joint={quoteattr(joint.name)} gear="1"'
                f' ctrlrange="-{lim} {lim}"/>'
            )
        out.append("  </actuator>")
        out.append("</mujoco>")
        return "\n".join(out) + "\n"

    def _write_body(self, link: Link, out: list[str], depth: int) -> None:
        ind = "  " * depth
        out.append(f"{ind}<body name={quoteattr(link.name)} {_pose_attrs(link.pos, link.rot)}>")
        if link.joint is None:
            out.append(f"{ind}  <freejoint name={quoteattr(self.root_joint_name)}/>")
        else:
            j = link.joint
            attrs = f'name={quoteattr(j.name)} type="hinge" axis="{_vec(j.axis)}"'
            if j.range is not None:
                attrs += f' range="{_num(j.range[0])} {_num(j.range[1])}"'
            attrs += f' armature="{_num(j.armature)}" damping="{_num(j.damping)}"'
            attrs += f' actuatorfrcrange="-{_num(j.torque_limit)} {_num(j.torque_limit)}"'
            out.append(f"{ind}  <joint {attrs}/>")
        inr = link.inertial
        full = np.asarray(inr.inertia, dtype=float)
        fi = " ".join(_num(v) for v in (full[0, 0], full[1, 1], full[2, 2], full[0, 1], full[0, 2], full[1, 2]))
        out.append(f'{ind}  <inertial pos="{_vec(inr.com)}" mass="{_num(inr.mass)}" fullinertia="{fi}"/>')
        for geom in link.geoms:
            if geom.type == "mesh":
                attrs = f'type="mesh" mesh={quoteattr(geom.mesh or "")} {_pose_attrs(geom.pos, geom.rot)}'
            else:
                size = " ".join(_num(s) for s in geom.size)
                attrs = f'type="{geom.type}" size="{size}" {_pose_attrs(geom.pos, geom.rot)}'
            if geom.name:
                attrs = f"name={quoteattr(geom.name)} " + attrs
            if not geom.collide:
                attrs += ' contype="0" conaffinity="0" group="1"'
            attrs += f' rgba="{" ".join(_num(c) for c in geom.rgba)}"'
            out.append(f"{ind}  <geom {attrs}/>")
        for site in link.sites:
            out.append(f"{ind}  <site name={quoteattr(site.name)} {_pose_attrs(site.pos, site.rot)} size=\"0.01\"/>")
        for child in self.children(link.name):
            self._write_body(child, out, depth + 1)
        out.append(f"{ind}</body>")


def _mesh_element(mesh: Mesh, folder: str | Path | None) -> str:
    """The ``<mesh>`` asset element: a file (relative to `folder` where given) or inline data."""
    attrs = f"name={quoteattr(mesh.name)}"
    if mesh.file is not None:
        file = Path(mesh.file).resolve()
        text = os.path.relpath(file, Path(folder).resolve()) if folder is not None else str(file)
        attrs += f" file={quoteattr(Path(text).as_posix())}"
    else:
        attrs += f' vertex="{_vec(mesh.vertices)}" face="{" ".join(str(int(i)) for i in np.ravel(mesh.faces))}"'
    if tuple(mesh.scale) != (1.0, 1.0, 1.0):
        attrs += f' scale="{_vec(mesh.scale)}"'
    return f"<mesh {attrs}/>"


def _num(x: float) -> str:
    """Twelve significant digits: exact for the figures we write, readable."""
    x = float(x)
    return "0" if x == 0.0 else f"{x:.12g}"


def _vec(v) -> str:
    return " ".join(_num(x) for x in np.asarray(v, dtype=float).ravel())


def _pose_attrs(pos, rot) -> str:
    attrs = f'pos="{_vec(pos)}"'
    rot = np.asarray(rot, dtype=float)
    if not np.allclose(rot, np.eye(3), atol=0.0, rtol=0.0):
        attrs += f' quat="{_vec(matrix_to_quat(rot))}"'
    return attrs


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rotation matrix of `angle` rad about `axis` (normalized here)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def link_poses(spec: RobotSpec, angles: dict[str, float] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World pose (position, rotation) of every link with the root at the origin,
    for the given joint angles [rad] by joint name (others 0)."""
    angles = angles or {}
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for link in spec.links:
        if link.parent is None:
            p0, r0 = np.zeros(3), np.eye(3)
        else:
            p0, r0 = poses[link.parent]
        pos, rot = p0 + r0 @ link.pos, r0 @ link.rot
        if link.joint is not None:
            rot = rot @ axis_angle_matrix(link.joint.axis, angles.get(link.joint.name, 0.0))
        poses[link.name] = (pos, rot)
    return poses


def site_pose(spec: RobotSpec, site: str, angles: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pose of a site relative to the root link frame (see `link_poses`)."""
    poses = link_poses(spec, angles)
    for link in spec.links:
        for s in link.sites:
            if s.name == site:
                p, r = poses[link.name]
                return p + r @ s.pos, r @ s.rot
    raise KeyError(site)


def box_inertia(mass: float, sx: float, sy: float, sz: float) -> np.ndarray:
    """Inertia [kg m^2] about the centre of a solid box with full side lengths [m]."""
    return mass / 12.0 * np.diag([sy * sy + sz * sz, sx * sx + sz * sz, sx * sx + sy * sy])


def cylinder_inertia(mass: float, radius: float, length: float) -> np.ndarray:
    """Inertia [kg m^2] about the centre of a solid cylinder along z."""
    side = mass * (3.0 * radius * radius + length * length) / 12.0
    return np.diag([side, side, 0.5 * mass * radius * radius])
