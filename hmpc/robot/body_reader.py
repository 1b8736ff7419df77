"""Reader of Choreonoid body files (formats 1.0 and 2.0, YAML) into a `ParsedRobot`.

Frames and units of the file: each link frame is given in its parent's (``translation`` m,
``rotation`` axis-angle(s) in the file's angle unit or 9 numbers row-major); ``joint_axis``,
``center_of_mass`` and ``inertia`` (about the CoM, kg m^2, 9 numbers or the 6 of the upper
triangle) in the link frame; shapes in the link frame through nested Transform nodes (which may
scale). Choreonoid cylinders and capsules run along their local y axis, MJCF's along z.

Keys are read under their format 2.0 (snake_case) and format 1.0 (camelCase) names. The angle
unit (``angle_unit``, default degree) applies to every angle: rotations, ``joint_range``,
``joint_angle``, ``max_joint_velocity`` and ``joint_velocity_range`` (per second);
``joint_displacement`` is in radians. YAML anchors, aliases and merge keys are YAML's own.

Choices the file does not make (each import's notes say which it took):

* the root link's translation/rotation (its initial placement) is dropped: the root frame
  is the base frame and the metadata's nominal base height stands the soles on z = 0;
  without ``root_link`` the first link is the root, as in Choreonoid;
* fixed joints are merged into the parent link (mass, CoM, inertia, shapes, sensors);
  a fixed link may be massless (no ``mass`` or ``mass: 0``), other links may not;
* a revolute joint without ``joint_axis`` turns about z (Choreonoid's default);
* mesh files beside the body file that MuJoCo reads (STL, OBJ, MSH) and IndexedFaceSet
  geometry become MJCF meshes; other meshes are skipped (the link gets a stand-in later);
* every joint gets the torque limit `imported.default_torque_limit` and no damping (body files
  carry neither); ``joint_axis_inertia`` (or ``gear_ratio`` squared times ``rotor_inertia``) is the
  joint armature, 0 where the file gives neither;
* sensors and devices are ignored (the shapes under them are kept).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import yaml

from hmpc.errors import InputError
from hmpc.robot import meshes
from hmpc.robot.imported import (
    ParsedRobot,
    Pose,
    combined_inertial,
    moved_geom,
    moved_inertial,
    short,
    tidy,
)
from hmpc.robot.meta import yaml_where
from hmpc.robot.spec import Geom, Inertial, Joint, Link, Mesh, RobotSpec, axis_angle_matrix

MAX_FORMAT_VERSION = 2.1  # Choreonoid reads versions below this one
DEFAULT_RGBA = (0.7, 0.7, 0.75, 1.0)

AXES = {"X": (1, 0, 0), "Y": (0, 1, 0), "Z": (0, 0, 1), "-X": (-1, 0, 0), "-Y": (0, -1, 0), "-Z": (0, 0, -1)}
# format 1.0 spellings that Choreonoid still reads
ALIASES = {
    "root_link": "rootLink", "format_version": "formatVersion", "angle_unit": "angleUnit",
    "joint_name": "jointName", "joint_type": "jointType", "joint_axis": "jointAxis", "joint_id": "jointId",
    "joint_range": "jointRange", "center_of_mass": "centerOfMass", "joint_axis_inertia": "jointAxisInertia",
    "diffuse_color": "diffuseColor", "joint_angle": "jointAngle", "joint_displacement": "jointDisplacement",
    "max_joint_velocity": "maxJointVelocity", "joint_velocity_range": "jointVelocityRange",
    "rotor_inertia": "rotorInertia", "gear_ratio": "gearRatio", "foot_links": "footLinks",
}
PRIMITIVES = {"Box": "box", "Sphere": "sphere", "Cylinder": "cylinder", "Capsule": "capsule"}
# sensors and devices (compared in lower case: files write IMU as well as Imu); the shapes under them are kept
DEVICES = frozenset(name.lower() for name in (
    "ForceSensor", "RateGyroSensor", "AccelerationSensor", "Imu", "Camera", "CameraDevice", "RangeCamera",
    "RangeSensor", "PointLight", "SpotLight", "DirectionalLight", "Light",
))
Y_TO_Z = axis_angle_matrix((1.0, 0.0, 0.0), -np.pi / 2.0)  # R_geom = R_shape @ Y_TO_Z: shape y -> geom z
Frame = tuple[np.ndarray, np.ndarray]  # (position [m], linear part: rotation times a scale) in a link frame


@dataclass
class _Parts:
    """What a link's elements hold, in the link frame."""

    geoms: list[Geom] = field(default_factory=list)
    masses: list[Inertial] = field(default_factory=list)  # RigidBody nodes
    force_sensors: list[np.ndarray] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # mesh URIs that did not convert


@dataclass
class _RawLink:
    """One entry of `links`, frames as in the file (relative to the parent link)."""

    name: str
    parent: str | None
    pos: np.ndarray
    rot: np.ndarray
    kind: str  # "free", "revolute" or "fixed"
    joint: Joint | None
    inertials: list[Inertial]  # empty: massless (fixed links only)
    parts: _Parts
    initial: float | None  # initial joint angle [rad]


def read_body(body_path: str | Path) -> ParsedRobot:
    """Parse a body file into a `ParsedRobot` (fixed links merged, no feet yet). Raises
    InputError, naming the file, for every problem with it."""
    reader = BodyReader(Path(body_path))
    doc = reader.document()
    try:
        return reader.body(doc)
    except InputError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, IndexError, OverflowError) as exc:  # a shape missed
        reader.fail(f"malformed body file ({type(exc).__name__}: {exc})")


class BodyReader:
    """Parses one body file; every problem becomes a one-line InputError naming the file."""

    def __init__(self, path: Path):
        self.path = path
        self.notes: list[str] = []
        self.angle = np.pi / 180.0  # [rad] per angle unit of the file
        self.meshes: dict[tuple[str, tuple[float, ...]], Mesh] = {}  # (file, scale) -> asset
        self.inline: list[Mesh] = []
        self.devices: list[str] = []
        self.defaults: dict[str, list[str]] = {}  # what got a default -> the links concerned

    def fail(self, problem: str) -> NoReturn:
        raise InputError(self.path, problem) from None

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    # -- the document --
    def document(self) -> dict:
        """The top-level mapping, after checking the file is readable YAML of the right format."""
        if not self.path.exists():
            self.fail("no such file")
        if self.path.is_dir():
            self.fail("is a directory, not a body file")
        try:
            data = self.path.read_bytes()
        except OSError as exc:
            self.fail(f"cannot read: {exc.strerror or exc}")
        if not data.strip():
            self.fail("empty file")
        if b"\0" in data:
            self.fail("binary file, not a Choreonoid body (YAML text) file")
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            self.fail(f"not UTF-8 text (bad byte at offset {exc.start}), not a Choreonoid body file")
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            self.fail(f"YAML syntax error: {yaml_where(exc)}")
        except RecursionError:
            self.fail("YAML nested too deeply")
        if not isinstance(doc, dict):
            self.fail(f"not a Choreonoid body file: the top level is a {type(doc).__name__}, not a mapping")
        fmt = doc.get("format")
        if fmt != "ChoreonoidBody":
            self.fail("not a Choreonoid body file: no 'format: ChoreonoidBody'" if fmt is None
                      else f"not a Choreonoid body file: format is {fmt!r}, expected ChoreonoidBody")
        version = _get(doc, "format_version")
        if version is not None and not self.number(version, "format_version") < MAX_FORMAT_VERSION:
            self.fail(f"format_version {version} is not supported (Choreonoid body formats 1.0 and 2.0 are)")
        unit = _get(doc, "angle_unit", "degree")
        if unit not in ("degree", "radian"):
            self.fail(f"angle_unit must be degree or radian, got {short(unit)}")
        self.angle = np.pi / 180.0 if unit == "degree" else 1.0
        return doc

    def body(self, doc: dict) -> ParsedRobot:
        raw_links = doc.get("links")
        if not isinstance(raw_links, list) or not raw_links:
            self.fail("no links: the file needs a non-empty 'links' list")
        root = _get(doc, "root_link")
        if root is not None and not isinstance(root, str):
            self.fail(f"root_link must be a link name, got {short(root)}")
        if root is None:
            first = raw_links[0].get("name") if isinstance(raw_links[0], dict) else None
            if not isinstance(first, str) or not first:
                self.fail("root_link is missing and the first link has no name")
            root = first
            self.note(f"no root_link: the first link, {root}, is the root (as in Choreonoid)")
        links: dict[str, _RawLink] = {}
        for index, raw in enumerate(raw_links):
            if isinstance(raw, dict) and raw.get("type") == "Skip":
                continue
            link = self.link(raw, index, root)
            if link.name in links:
                self.fail(f"duplicate link name {link.name}")
            links[link.name] = link
        if root not in links:
            self.fail(f"root_link {root} is not a link of the file")
        name = doc.get("name", self.path.stem)
        if not isinstance(name, str) or not name:
            self.fail(f"name must be a string, got {short(name)}")
        spec_links, frames, sensors, skipped = self.merge(self.tree_order(links, root))
        spec = RobotSpec(name, spec_links, meshes=list(self.meshes.values()) + self.inline)
        self.check_joints(links)
        parsed = ParsedRobot(self.path, spec, frames, self.notes, force_sensors=sensors, skipped_meshes=skipped,
                             initial_angles={r.joint.name: r.initial for r in links.values()
                                             if r.joint is not None and r.initial is not None},
                             torque_defaulted=[j.name for j in spec.joints])
        parsed.checked(spec.validate)
        parsed.sole_centres = self.foot_links(_get(doc, "foot_links"), frames)
        self.summary_notes(spec)
        return parsed

    def summary_notes(self, spec: RobotSpec) -> None:
        """The notes that sum up the whole file: ignored devices, stated defaults."""
        if self.devices:
            self.note(f"sensors and devices are ignored (the shapes under them are kept): {', '.join(self.devices)}")
        for what, names in self.defaults.items():
            self.note(f"{what}: {', '.join(names)}")
        if spec.joints:
            self.note("body files give no joint damping: every joint gets 0 N m s/rad")

    def default(self, what: str, where: str) -> None:
        self.defaults.setdefault(what, []).append(where)

    # -- one link --
    def link(self, raw: Any, index: int, root: str) -> _RawLink:
        if not isinstance(raw, dict):
            self.fail(f"links[{index}] must be a mapping, got {short(raw)}")
        raw = self.imported(raw, index)
        if raw.get("type", "Link") != "Link":
            self.fail(f"links[{index}]: {short(raw.get('type'))} nodes are not supported, only links")
        name = raw.get("name")
        if not isinstance(name, str) or not name:
            self.fail(f"links[{index}] has no name")
        where = f"link {name}"
        parent = raw.get("parent")
        if parent is not None and not isinstance(parent, str):
            self.fail(f"{where}: parent must be a link name, got {short(parent)}")
        pos, rot = self.compose((np.zeros(3), np.eye(3)), raw, f"{where}:")
        kind = self.joint_type(raw, where, name == root)
        joint = self.joint(raw, name, where) if kind == "revolute" else None
        parts = _Parts()
        self.elements(raw.get("elements"), where, (np.zeros(3), np.eye(3)), "both", parts)
        own = self.inertial(raw, where, massless_ok=kind == "fixed" or bool(parts.masses))
        inertials = ([own] if own is not None else []) + parts.masses
        if not inertials and kind != "fixed":
            self.fail(f"{where}: mass is missing")
        if name == root and (np.any(pos != 0.0) or np.any(rot != np.eye(3))):
            self.note(f"root link {name}: its translation/rotation (initial placement) is not kept; "
                      "the nominal base height stands the robot on z = 0")
        initial = self.initial_angle(raw, where) if joint is not None else None
        return _RawLink(name, parent, pos, rot, kind, joint, inertials, parts, initial)

    def imported(self, raw: dict, index: int) -> dict:
        """The link with the keys of its ``import`` node(s) (mappings, usually YAML aliases) that it
        does not set itself."""
        value = raw.get("import")
        if value is None:
            return raw
        nodes = value if isinstance(value, list) else [value]
        if not all(isinstance(n, dict) for n in nodes):
            self.fail(f"links[{index}]: import must be a mapping or a list of mappings, got {short(value)}")
        out = dict(raw)
        for node in nodes:
            for key, item in node.items():
                out.setdefault(key, item)
        return out

    def joint_type(self, raw: dict, where: str, is_root: bool) -> str:
        """free (root), revolute or fixed; the default is free for the root, fixed otherwise."""
        kind = _get(raw, "joint_type")
        if is_root:
            if kind == "fixed":
                self.note(f"root {where}: joint_type fixed read as free (hmpc robots are free-floating)")
            elif kind not in (None, "free"):
                self.fail(f"root {where}: joint_type must be free, got {short(kind)}")
            return "free"
        if kind in ("prismatic", "slide"):
            self.fail(f"{where}: prismatic joints are not supported (hmpc supports revolute joints only)")
        if kind == "free":
            self.fail(f"{where}: only the root link may have a free joint")
        if kind not in (None, "revolute", "fixed"):
            self.fail(f"{where}: unknown joint_type {short(kind)} (expected revolute, fixed, prismatic or free)")
        return kind or "fixed"

    def joint(self, raw: dict, name: str, where: str) -> Joint:
        axis = _get(raw, "joint_axis")
        if axis is None:
            self.default("revolute joints without joint_axis turn about z (Choreonoid's default)", name)
            axis = "Z"
        joint_name = _get(raw, "joint_name", name)
        if not isinstance(joint_name, str) or not joint_name:
            self.fail(f"{where}: joint_name must be a string, got {short(joint_name)}")
        joint_id = _get(raw, "joint_id")
        if joint_id is not None and (isinstance(joint_id, bool) or not isinstance(joint_id, int)):
            self.fail(f"{where}: joint_id must be an integer, got {short(joint_id)}")
        if _get(raw, "joint_range") is None:
            self.default("joints without joint_range are unlimited", name)
        return Joint(
            name=joint_name,
            axis=self.axis(axis, f"{where}: joint_axis"),
            range=self.joint_range(_get(raw, "joint_range"), f"{where}: joint_range"),
            armature=self.armature(raw, name, where),
            choreonoid_id=joint_id if joint_id is not None and joint_id >= 0 else None,
            velocity_limit=self.velocity_limit(raw, where),
        )

    def armature(self, raw: dict, name: str, where: str) -> float:
        """[kg m^2]: joint_axis_inertia, else gear_ratio^2 rotor_inertia (Choreonoid's equivalent
        rotor inertia), else 0 (noted)."""
        if _get(raw, "joint_axis_inertia") is not None:
            value, what = self.number(_get(raw, "joint_axis_inertia"), f"{where}: joint_axis_inertia"), \
                "joint_axis_inertia"
        elif _get(raw, "rotor_inertia") is not None:
            gear = self.number(_get(raw, "gear_ratio", 1.0), f"{where}: gear_ratio")
            value, what = gear * gear * self.number(_get(raw, "rotor_inertia"), f"{where}: rotor_inertia"), \
                "rotor_inertia"
        else:
            self.default("joints without joint_axis_inertia or rotor_inertia get armature 0 kg m^2", name)
            return 0.0
        if value < 0.0:
            self.fail(f"{where}: {what} must not be negative, got {value:g} kg m^2")
        return value

    def velocity_limit(self, raw: dict, where: str) -> float | None:
        """[rad/s]: the smaller bound of joint_velocity_range, else max_joint_velocity (angle unit per s)."""
        bounds = _get(raw, "joint_velocity_range")
        if bounds is not None:
            lo, hi = self.numbers(bounds, 2, f"{where}: joint_velocity_range")
            if not lo <= 0.0 <= hi or lo == hi:
                self.fail(f"{where}: joint_velocity_range {short(bounds)} must contain 0 (min < max)")
            return float(min(-lo, hi) * self.angle)
        value = _get(raw, "max_joint_velocity")
        if value is None:
            return None
        limit = self.number(value, f"{where}: max_joint_velocity")
        if limit <= 0.0:
            self.fail(f"{where}: max_joint_velocity must be positive, got {limit:g}")
        return float(limit * self.angle)

    def initial_angle(self, raw: dict, where: str) -> float | None:
        """[rad]: joint_displacement (rad), else joint_angle (angle unit); None where neither."""
        if _get(raw, "joint_displacement") is not None:
            return self.number(_get(raw, "joint_displacement"), f"{where}: joint_displacement")
        if _get(raw, "joint_angle") is not None:
            return self.number(_get(raw, "joint_angle"), f"{where}: joint_angle") * self.angle
        return None

    def inertial(self, raw: dict, where: str, massless_ok: bool) -> Inertial | None:
        """Mass [kg], CoM [m] and inertia about the CoM [kg m^2] of a node, its frame; None if massless."""
        if raw.get("mass") is None and not massless_ok:
            self.fail(f"{where}: mass is missing")
        mass = self.number(raw.get("mass", 0.0), f"{where}: mass")
        if mass < 0.0 or (mass == 0.0 and not massless_ok):
            self.fail(f"{where}: mass must be positive, got {mass:g} kg")
        if mass == 0.0:
            return None
        if _get(raw, "center_of_mass") is None:
            self.default("no center_of_mass: the CoM is at the link origin", where.removeprefix("link "))
        com = self.numbers(_get(raw, "center_of_mass", [0, 0, 0]), 3, f"{where}: center_of_mass")
        if raw.get("inertia") is None:
            self.fail(f"{where}: inertia is missing")
        return Inertial(mass, com, self.inertia(raw["inertia"], f"{where}: inertia"))

    def inertia(self, value: Any, what: str) -> np.ndarray:
        """9 numbers row-major, or the 6 of the upper triangle (xx, xy, xz, yy, yz, zz), symmetric
        positive definite [kg m^2]."""
        if isinstance(value, list) and len(value) == 6:
            xx, xy, xz, yy, yz, zz = self.numbers(value, 6, what)
            m = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        elif isinstance(value, list) and len(value) == 9:
            m = self.numbers(value, 9, what).reshape(3, 3)
        else:
            self.fail(f"{what} must be a list of 9 numbers (row-major 3x3) or the 6 of its upper triangle, "
                      f"got {short(value)}")
        if np.max(np.abs(m - m.T)) > 1e-9 * max(1.0, np.max(np.abs(m))):
            self.fail(f"{what} is not symmetric")
        m = (m + m.T) / 2.0
        eig = np.linalg.eigvalsh(m)
        if eig[0] <= 0.0:
            self.fail(f"{what} is not positive definite (principal moments {', '.join(f'{e:.4g}' for e in eig)})")
        return m

    # -- elements --
    def elements(self, value: Any, where: str, frame: Frame, mode: str, parts: _Parts) -> None:
        """Collect the shapes, rigid bodies and force sensors of an `elements` value: a list of
        nodes, one node, or a mapping of type -> node. `mode`: both, visual or collision."""
        if value is None:
            return
        if isinstance(value, dict):
            nodes = [(value["type"], value)] if "type" in value else list(value.items())
        elif isinstance(value, list):
            nodes = [(node.get("type") if isinstance(node, dict) else None, node) for node in value]
        else:
            self.fail(f"{where}: elements must be a list or a mapping, got {short(value)}")
        for kind, node in nodes:
            if not isinstance(node, dict) or not isinstance(kind, str):
                self.fail(f"{where}: every element must be a mapping with a type, got {short(node)}")
            self.element(kind, node, where, frame, mode, parts)

    def element(self, kind: str, node: dict, where: str, frame: Frame, mode: str, parts: _Parts) -> None:
        if kind != "Group":  # Choreonoid groups carry no transform
            frame = self.compose(frame, node, f"{where}: {kind}")
        if kind in ("Visual", "Collision"):
            inner = kind.lower()
            if mode not in ("both", inner):
                self.fail(f"{where}: a {kind} node inside a {mode.capitalize()} node")
            for key, sub in (("shape", "Shape"), ("resource", "Resource")):
                if isinstance(node.get(key), dict):
                    self.element(sub, node[key], where, frame, inner, parts)
            self.elements(node.get("elements"), where, frame, inner, parts)
        elif kind in ("Transform", "Group"):
            self.elements(node.get("elements"), where, frame, mode, parts)
        elif kind == "Shape":
            geom = self.shape(node, where, frame, mode, parts)
            if geom is not None:
                parts.geoms.append(geom)
        elif kind == "Resource":
            geom = self.mesh_file(node.get("uri"), node.get("node"), where, frame, mode, parts, DEFAULT_RGBA)
            if geom is not None:
                parts.geoms.append(geom)
        elif kind == "RigidBody":
            inertial = self.inertial(node, f"{where}: RigidBody", massless_ok=True)
            if inertial is not None:
                parts.masses.append(moved_inertial(inertial, self.rigid(frame, f"{where}: RigidBody")))
            self.elements(node.get("elements"), where, frame, mode, parts)
        elif kind.lower() in DEVICES:
            if kind == "ForceSensor":
                parts.force_sensors.append(frame[0])
            name = node.get("name")
            self.devices.append(f"{kind} {name} ({where})" if isinstance(name, str) else f"{kind} ({where})")
            self.elements(node.get("elements"), where, frame, mode, parts)
        else:
            self.note(f"ignored an element of unknown type {kind} on {where}")

    def shape(self, node: dict, where: str, frame: Frame, mode: str, parts: _Parts) -> Geom | None:
        """The MJCF geom of a Shape node: primitives, meshes (Resource, IndexedFaceSet); None (with a
        note) for other geometry."""
        geo = node.get("geometry")
        if not isinstance(geo, dict):
            self.fail(f"{where}: Shape without a geometry mapping")
        kind = geo.get("type")
        rgba = self.colour(node, where)
        if kind == "Resource":
            return self.mesh_file(geo.get("uri"), geo.get("node"), where, frame, mode, parts, rgba)
        if kind == "IndexedFaceSet":
            return self.face_set(geo, where, frame, mode, rgba)
        if not isinstance(kind, str) or kind not in PRIMITIVES:
            self.note(f"skipped {short(kind)} geometry on {where} (Box, Sphere, Cylinder, Capsule, "
                      "IndexedFaceSet and mesh resources convert)")
            return None
        what = f"{where}: {kind} geometry"
        pos, linear = frame
        rot, scale = _rotation_and_scale(linear)
        if rot is None or not np.allclose(scale, scale[0], rtol=1e-9, atol=0.0):
            self.note(f"skipped a non-uniformly scaled {kind} on {where}")
            return None
        s = float(scale[0])
        if kind == "Box":
            size = tuple(s * self.numbers(geo.get("size"), 3, f"{what} size") / 2.0)
        elif kind == "Sphere":
            size = (s * self.number(geo.get("radius"), f"{what} radius"),)
        else:
            radius, height = (s * self.number(geo.get(key), f"{what} {key}") for key in ("radius", "height"))
            size = (radius, height / 2.0)
            rot = rot @ Y_TO_Z
        if min(size) <= 0.0:
            self.fail(f"{what}: sizes must be positive")
        return Geom(PRIMITIVES[kind], size, pos=tidy(pos), rot=tidy(rot), collide=mode != "visual", rgba=rgba)

    def mesh_file(self, uri: Any, sub: Any, where: str, frame: Frame, mode: str, parts: _Parts,
                  rgba: tuple[float, float, float, float]) -> Geom | None:
        """The mesh geom of a resource file that MuJoCo reads (beside the body file); None, with
        the mesh listed in `parts.skipped`, where it does not convert."""
        if not isinstance(uri, str) or not uri.strip():
            self.fail(f"{where}: a mesh resource needs a uri, got {short(uri)}")
        pos, linear = frame
        rot, scale = _rotation_and_scale(linear)
        try:
            if sub is not None:
                raise meshes.MeshError(f"{uri}: picking a node ({short(sub)}) of a mesh file is not supported")
            if rot is None or np.linalg.det(rot) < 0.0:
                raise meshes.MeshError(f"{uri}: sheared or mirrored by its Transform nodes")
            file = meshes.resolve(uri, self.path.parent)
            meshes.vertices(file, tuple(scale))  # MuJoCo reads it
        except meshes.MeshError as exc:
            parts.skipped.append(uri)
            self.note(f"skipped mesh resource {uri} on {where}")
            self.note(str(exc))
            return None
        key = (str(file), tuple(float(s) for s in scale))
        if key not in self.meshes:
            self.meshes[key] = Mesh(_mesh_name(file.stem, len(self.meshes) + len(self.inline)), file=file,
                                    scale=key[1])
        if mode != "visual":
            self.note("collision meshes: MuJoCo collides with their convex hulls")
        return Geom("mesh", (), pos=tidy(pos), rot=tidy(rot), collide=mode != "visual", rgba=rgba,
                    mesh=self.meshes[key].name)

    def face_set(self, geo: dict, where: str, frame: Frame, mode: str,
                 rgba: tuple[float, float, float, float]) -> Geom | None:
        """An IndexedFaceSet (vertices/faces, or coordinate/coordIndex of format 1.0; faces end with
        -1) as an inline mesh, its polygons split into triangles; the frame's scale goes into the
        vertices."""
        what = f"{where}: IndexedFaceSet"
        coords = geo.get("vertices", geo.get("coordinate"))
        index = geo.get("faces", geo.get("coordIndex"))
        if not isinstance(coords, list) or not coords or len(coords) % 3:
            self.fail(f"{what}: vertices must be a list of x, y, z numbers, got {short(coords)}")
        points = self.numbers(coords, len(coords), f"{what} vertices").reshape(-1, 3)
        if not isinstance(index, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in index):
            self.fail(f"{what}: faces must be a list of vertex indices ending each face with -1, got {short(index)}")
        triangles, polygon = [], []
        for i in [*index, -1]:
            if i >= 0:
                if i >= len(points):
                    self.fail(f"{what}: face index {i} is beyond the {len(points)} vertices")
                polygon.append(i)
                continue
            if polygon and len(polygon) < 3:
                self.fail(f"{what}: a face needs at least 3 vertices, got {polygon}")
            triangles += [(polygon[0], polygon[k], polygon[k + 1]) for k in range(1, len(polygon) - 1)]
            polygon = []
        pos, linear = frame
        points = points @ np.asarray(linear).T
        faces = np.array(triangles, dtype=int).reshape(-1, 3)
        try:
            meshes.check_inline(points, faces, what)
        except meshes.MeshError as exc:
            self.note(f"skipped {exc}")
            return None
        mesh = Mesh(_mesh_name("face_set", len(self.meshes) + len(self.inline)), vertices=points, faces=faces)
        self.inline.append(mesh)
        return Geom("mesh", (), pos=tidy(pos), collide=mode != "visual", rgba=rgba, mesh=mesh.name)

    def colour(self, node: dict, where: str) -> tuple[float, float, float, float]:
        """RGBA of a shape's appearance.material: diffuse (format 2.0), diffuse_color or diffuseColor
        (older), transparency; `DEFAULT_RGBA` where the material gives no colour."""
        appearance = node.get("appearance")
        material = appearance.get("material") if isinstance(appearance, dict) else None
        if not isinstance(material, dict):
            return DEFAULT_RGBA
        colour = material.get("diffuse", _get(material, "diffuse_color"))
        rgb = DEFAULT_RGBA[:3] if colour is None else self.numbers(colour, 3, f"{where}: diffuse colour")
        alpha = 1.0 - self.number(material.get("transparency", 0.0), f"{where}: transparency")
        r, g, b, a = (float(c) for c in np.clip([*rgb, alpha], 0.0, 1.0))
        return r, g, b, a

    def rigid(self, frame: Frame, what: str) -> Pose:
        """The pose of a frame that must not scale (rigid bodies)."""
        rot, scale = _rotation_and_scale(frame[1])
        if rot is None or not np.allclose(scale, 1.0, rtol=0.0, atol=1e-9):
            self.fail(f"{what} inside a scaled Transform is not supported")
        return frame[0], rot

    # -- values --
    def number(self, value: Any, what: str) -> float:
        """A finite number; strings such as '1e-5' (which YAML 1.1 leaves as text) are read too."""
        try:
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                raise ValueError
            x = float(value)
        except OverflowError:  # an integer beyond any float
            self.fail(f"{what} must be finite, got {short(value)}")
        except ValueError:
            self.fail(f"{what} must be a number, got {short(value)}")
        if not np.isfinite(x):
            self.fail(f"{what} must be finite, got {short(value)}")
        return x

    def numbers(self, value: Any, n: int, what: str) -> np.ndarray:
        if not isinstance(value, list) or len(value) != n:
            self.fail(f"{what} must be a list of {n} numbers, got {short(value)}")
        return np.array([self.number(v, f"{what}: each entry") for v in value])

    def compose(self, frame: Frame, node: dict, what: str) -> Frame:
        """`frame` followed by the node's own translation [m], rotation and scale."""
        if "translation" not in node and "rotation" not in node and "scale" not in node:
            return frame
        p, a = frame
        t = self.numbers(node.get("translation", [0, 0, 0]), 3, f"{what} translation")
        linear = a @ self.rotation(node.get("rotation"), f"{what} rotation")
        if node.get("scale") is not None:
            scale = self.numbers(node["scale"], 3, f"{what} scale")
            if np.any(scale == 0.0):
                self.fail(f"{what} scale must not be 0")
            linear = linear @ np.diag(scale)
        return p + a @ t, linear

    def rotation(self, value: Any, what: str) -> np.ndarray:
        """An axis-angle [x, y, z, angle], a list of them (applied in turn, R = R1 R2 ...) or 9
        numbers row-major."""
        if value is None:
            return np.eye(3)
        if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
            rot = np.eye(3)
            for v in value:
                rot = rot @ self.axis_angle(v, what)
            return rot
        if isinstance(value, list) and len(value) == 9:
            m = self.numbers(value, 9, what).reshape(3, 3)
            if not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0.0:
                self.fail(f"{what} is not a rotation matrix (rows must be orthonormal, determinant +1)")
            u, _, vt = np.linalg.svd(m)
            return u @ vt
        return self.axis_angle(value, what)

    def axis_angle(self, value: Any, what: str) -> np.ndarray:
        a = self.numbers(value, 4, f"{what} (axis-angle [x, y, z, angle])")
        if np.linalg.norm(a[:3]) < 1e-9:
            self.fail(f"{what}: the rotation axis is the zero vector")
        return axis_angle_matrix(a[:3], a[3] * self.angle)

    def axis(self, value: Any, what: str) -> np.ndarray:
        """A unit axis from [x, y, z] or X, Y, Z, -X, -Y, -Z."""
        if isinstance(value, str):
            key = value.strip().upper()
            if key not in AXES:
                self.fail(f"{what} must be X, Y, Z, -X, -Y, -Z or [x, y, z], got {short(value)}")
            return np.array(AXES[key], dtype=float)
        a = self.numbers(value, 3, what)
        norm = np.linalg.norm(a)
        if norm < 1e-9:
            self.fail(f"{what} is the zero vector")
        return tidy(a / norm)

    def joint_range(self, value: Any, what: str) -> tuple[float, float] | None:
        """[min, max] in the angle unit, a number r for [-r, r], or unlimited (None) -> rad."""
        if value is None or _unlimited(value):
            return None
        bounds = value if isinstance(value, list) else [-self.number(value, what), value]
        if len(bounds) != 2:
            self.fail(f"{what} must be [min, max], a number or unlimited, got {short(value)}")
        if any(_unlimited(v) for v in bounds):
            return None
        lo, hi = (self.number(v, what) * self.angle for v in bounds)
        if not lo < hi:
            self.fail(f"{what} {short(value)} is empty (min must be below max)")
        return lo, hi

    # -- the tree --
    def tree_order(self, links: dict[str, _RawLink], root: str) -> list[_RawLink]:
        """The links parents first (depth first, file order among siblings); checks parents and cycles."""
        children: dict[str, list[str]] = {name: [] for name in links}
        for link in links.values():
            if link.name == root:
                if link.parent is not None:
                    self.fail(f"root link {root} must not have a parent (it names {link.parent})")
            elif link.parent is None:
                self.fail(f"link {link.name} has no parent (only the root link {root} may lack one)")
            elif link.parent not in links:
                self.fail(f"link {link.name}: unknown parent {link.parent}")
            else:
                children[link.parent].append(link.name)
        order, stack = [], [root]
        while stack:
            name = stack.pop()
            order.append(links[name])
            stack.extend(reversed(children[name]))
        if len(order) < len(links):
            reached = {link.name for link in order}
            path = [next(name for name in links if name not in reached)]
            while links[path[-1]].parent not in path:  # every parent exists, so this walk must loop
                path.append(links[path[-1]].parent)
            loop = path[path.index(links[path[-1]].parent):]
            self.fail(f"link {loop[0]}: the parent links form a cycle {' -> '.join(loop + [loop[0]])}")
        return order

    def merge(self, order: list[_RawLink]) -> tuple[list[Link], dict[str, tuple[str, Pose]], dict, dict]:
        """The spec links: each fixed link folded into the nearest non-fixed ancestor."""
        frames: dict[str, tuple[str, Pose]] = {}
        kept: dict[str, dict] = {}
        masses: dict[str, list[Inertial]] = {}
        geoms: dict[str, list[Geom]] = {}
        sensors: dict[str, list[np.ndarray]] = {}
        skipped: dict[str, list[str]] = {}
        for raw in order:
            pose: Pose = (np.zeros(3), np.eye(3))
            if raw.parent is None:
                host = raw.name
                kept[host] = dict(parent=None, pos=np.zeros(3), rot=np.eye(3), joint=None)
            else:
                parent_host, (p0, r0) = frames[raw.parent]
                pose_in_host = (p0 + r0 @ raw.pos, r0 @ raw.rot)
                if raw.kind == "fixed":
                    host, pose = parent_host, pose_in_host
                    self.note(f"merged fixed link {raw.name} into link {host}")
                else:
                    host = raw.name
                    kept[host] = dict(parent=parent_host, pos=tidy(pose_in_host[0]), rot=tidy(pose_in_host[1]),
                                      joint=raw.joint)
            frames[raw.name] = (host, pose)
            masses.setdefault(host, []).extend(moved_inertial(m, pose) for m in raw.inertials)
            geoms.setdefault(host, []).extend(moved_geom(g, pose) for g in raw.parts.geoms)
            sensors.setdefault(host, []).extend(pose[0] + pose[1] @ s for s in raw.parts.force_sensors)
            skipped.setdefault(host, []).extend(raw.parts.skipped)
        links = [
            Link(name, k["parent"], k["pos"], k["rot"], combined_inertial(masses[name]), k["joint"], geoms[name])
            for name, k in kept.items()
        ]
        return (links, frames, {name: s for name, s in sensors.items() if s},
                {name: s for name, s in skipped.items() if s})

    def check_joints(self, links: dict[str, _RawLink]) -> None:
        """Joint names and joint ids must not repeat."""
        by_name: dict[str, str] = {}
        by_id: dict[int, str] = {}
        for link in links.values():
            if link.joint is None:
                continue
            j = link.joint
            if j.name in by_name:
                self.fail(f"link {link.name}: joint name {j.name} is also the joint of link {by_name[j.name]}")
            by_name[j.name] = link.name
            if j.choreonoid_id is not None:
                if j.choreonoid_id in by_id:
                    self.fail(f"link {link.name}: joint_id {j.choreonoid_id} is also that of link "
                              f"{by_id[j.choreonoid_id]}")
                by_id[j.choreonoid_id] = link.name

    def foot_links(self, value: Any, frames: dict[str, tuple[str, Pose]]) -> dict[str, np.ndarray | None]:
        """``foot_links`` (``footLinks``): ``[{link: NAME, sole_center: [x, y, z]}, ...]`` -> spec link ->
        sole centre in its frame."""
        if value is None:
            return {}
        if not isinstance(value, list):
            self.fail("footLinks must be a list of {link: NAME, sole_center: [x, y, z]}")
        out: dict[str, np.ndarray | None] = {}
        for entry in value:
            name = entry.get("link") if isinstance(entry, dict) else None
            if not isinstance(name, str) or name not in frames:
                self.fail(f"footLinks: {short(entry)} does not name a link of the file")
            host, (p, r) = frames[name]
            centre = entry.get("sole_center")
            out[host] = None if centre is None else p + r @ self.numbers(centre, 3, f"footLinks {name}: sole_center")
        return out


def _get(node: dict, key: str, default: Any = None) -> Any:
    """node[key] under its format 2.0 name or its older camelCase one."""
    if key in node:
        return node[key]
    return node.get(ALIASES.get(key, key), default)


def _unlimited(value: Any) -> bool:
    return isinstance(value, str) and value.strip().lstrip("+-").lower() in ("unlimited", "inf", "infinity")


def _rotation_and_scale(linear: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
    """(R, s) with linear = R diag(s), s > 0; R None where the linear part shears (no such split)."""
    a = np.asarray(linear, dtype=float)
    s = np.linalg.norm(a, axis=0)
    gram = a.T @ a
    if np.any(s < 1e-12) or np.max(np.abs(gram - np.diag(np.diag(gram)))) > 1e-9 * max(1.0, s.max() ** 2):
        return None, s
    rot = a / s
    if np.allclose(s, 1.0, rtol=0.0, atol=1e-12):
        return a, np.ones(3)  # no scale: the rotation exactly as composed
    return rot, s


def _mesh_name(stem: str, index: int) -> str:
    """A unique MJCF asset name from a file stem."""
    safe = "".join(c if c.isalnum() or c in "_-." else "_" for c in stem) or "mesh"
    return f"{safe}_{index}"
