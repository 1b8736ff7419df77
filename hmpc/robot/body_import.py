"""Importer of Choreonoid body files (format 2.0, YAML) into an hmpc robot: MJCF + metadata.

`import_body` reads a ``.body`` file into a `RobotSpec` (whose `to_mjcf` writes the MJCF),
finds the feet and limb groups for the `RobotMeta` written beside it, and reports what it
left out or made up as one-line notes.

Frames and units of the file: each link frame is given in its parent's (``translation``
m, ``rotation`` axis-angle(s) in ``angle_unit`` or 9 numbers row-major); ``joint_axis``,
``center_of_mass`` and ``inertia`` (about the CoM, kg m^2) in the link frame; shapes in
the link frame through nested Transform nodes. Choreonoid cylinders and capsules run along
their local y axis, MJCF's along z.

Choices the file does not make (the lead's defaults, see the notes of each import):

* the root link's translation/rotation (its initial placement) is dropped: the root frame
  is the base frame and the metadata's nominal base height stands the soles on z = 0;
* fixed joints are merged into the parent link (mass, CoM, inertia, shapes, sensors);
  a fixed link may be massless (no ``mass`` or ``mass: 0``), other links may not;
* meshes are skipped; a foot left with no collision geometry gets a sole box (`SOLE_BOX`);
* every joint gets the torque limit `DEFAULT_TORQUE_LIMIT` and no damping (body files
  carry neither); ``joint_axis_inertia`` becomes the joint armature;
* the nominal posture is every joint at 0 rad (clamped into its range).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import numpy as np
import yaml

from hmpc.errors import InputError
from hmpc.robot.meta import SIDES, Foot, RobotMeta, metadata_path_for, yaml_where
from hmpc.robot.spec import Geom, Inertial, Joint, Link, RobotSpec, Site, axis_angle_matrix, link_poses

DEFAULT_TORQUE_LIMIT = 100.0  # [N m] for every joint: body files give none
SOLE_BOX = (0.25, 0.10, 0.03)  # [m] length (x), width (y), thickness of an added sole box
MAX_FORMAT_VERSION = 2.1  # Choreonoid reads versions below this one
HEIGHT_TIE = 1e-9  # [m] link heights closer than this count as equal
DEFAULT_RGBA = (0.7, 0.7, 0.75, 1.0)

AXES = {"X": (1, 0, 0), "Y": (0, 1, 0), "Z": (0, 0, 1), "-X": (-1, 0, 0), "-Y": (0, -1, 0), "-Z": (0, 0, -1)}
# format 1.0 spellings that Choreonoid still reads
ALIASES = {
    "root_link": "rootLink", "format_version": "formatVersion", "angle_unit": "angleUnit",
    "joint_name": "jointName", "joint_type": "jointType", "joint_axis": "jointAxis", "joint_id": "jointId",
    "joint_range": "jointRange", "center_of_mass": "centerOfMass", "joint_axis_inertia": "jointAxisInertia",
    "diffuse_color": "diffuseColor",
}
PRIMITIVES = {"Box": "box", "Sphere": "sphere", "Cylinder": "cylinder", "Capsule": "capsule"}
IGNORED_ELEMENTS = frozenset({
    "ForceSensor", "RateGyroSensor", "AccelerationSensor", "Imu", "Camera", "CameraDevice", "RangeCamera",
    "RangeSensor", "PointLight", "SpotLight", "Skip",
})
Y_TO_Z = axis_angle_matrix((1.0, 0.0, 0.0), -np.pi / 2.0)  # R_geom = R_shape @ Y_TO_Z: shape y -> geom z

T = TypeVar("T")
Pose = tuple[np.ndarray, np.ndarray]  # (position [m], rotation) in a link frame


@dataclass
class ImportResult:
    """What `import_body` wrote: the MJCF, its metadata, joint count, total mass [kg], notes."""

    out: Path
    meta_path: Path
    n_dof: int
    mass: float
    notes: list[str]


@dataclass
class Body:
    """A parsed body file: the robot (fixed links merged) and the hints for its feet.

    `frames` maps every link of the file to the link of `spec` carrying it and its pose in
    that link's frame; `sole_centres` (from ``footLinks``, None where not given) and
    `force_sensors` are in the frame of the `spec` link they are keyed by.
    """

    path: Path
    spec: RobotSpec
    frames: dict[str, tuple[str, Pose]]
    sole_centres: dict[str, np.ndarray | None]
    force_sensors: dict[str, list[np.ndarray]]
    notes: list[str]


@dataclass
class _Parts:
    """What a link's elements hold, in the link frame."""

    geoms: list[Geom] = field(default_factory=list)
    masses: list[Inertial] = field(default_factory=list)  # RigidBody nodes
    force_sensors: list[np.ndarray] = field(default_factory=list)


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


# ---- public API ------------------------------------------------------------------------

def import_body(body_path: str | Path, out_xml: str | Path, feet: tuple[str, str] | None = None) -> ImportResult:
    """Convert a Choreonoid body file into `out_xml` (MJCF) and its ``<stem>.robot.yaml``.

    `feet` names the left and right foot links; without it they come from the file's
    ``footLinks`` or are detected (the lowest link of each of the two lowest branches).
    Raises InputError for every problem with the input.
    """
    out = Path(out_xml)
    if out.suffix != ".xml":
        raise InputError(out, "the output MJCF file must end in .xml")
    body = read_body(body_path)
    meta = body_meta(body, out, feet)
    meta_path = metadata_path_for(out)
    mjcf = _checked(body, body.spec.to_mjcf)
    try:
        out.write_text(mjcf)
        meta.save(meta_path)
    except OSError as exc:
        raise InputError(out, f"cannot write: {exc.strerror or exc}") from None
    return ImportResult(out, meta_path, len(body.spec.joints), body.spec.mass, list(body.notes))


def read_body(body_path: str | Path) -> Body:
    """Parse a body file into a `RobotSpec` with fixed links merged (no feet yet)."""
    reader = _Reader(Path(body_path))
    doc = reader.document()
    try:
        return reader.body(doc)
    except InputError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:  # a shape this reader missed
        reader.fail(f"malformed body file ({type(exc).__name__}: {exc})")


def body_meta(body: Body, out_xml: Path, feet: tuple[str, str] | None = None) -> RobotMeta:
    """The metadata of a parsed body: feet (adding their sole sites, and sole boxes where a
    foot has no collision geometry, to `body.spec`), limb groups, Choreonoid joint ids and
    the nominal posture. Notes go to `body.notes`."""
    spec, notes = body.spec, body.notes
    nominal = _nominal_angles(spec, notes)
    poses = link_poses(spec, nominal)
    left, right = _foot_links(body, feet, poses)
    foot = {side: _add_sole(body, link, poses) for side, link in zip(SIDES, (left, right))}
    torso, head, arms, legs = _limb_groups(spec, left, right, poses, notes)
    sole_z = min(_site_height(spec, foot[side].frame, poses) for side in SIDES)
    if spec.joints:
        notes.append(f"body files give no torque limits: every joint gets {DEFAULT_TORQUE_LIMIT:g} N m")
    return RobotMeta(
        name=spec.name,
        mjcf=out_xml.resolve(),
        base_link=spec.root.name,
        feet=foot,
        torso=torso,
        head=head,
        arms=arms,
        legs=legs,
        choreonoid_ids={j.name: j.choreonoid_id for j in spec.joints if j.choreonoid_id is not None},
        nominal_joints=nominal,
        nominal_base_height=float(-sole_z),
        notes=notes,
    )


# ---- parsing ---------------------------------------------------------------------------

class _Reader:
    """Parses one body file; every problem becomes a one-line InputError naming the file."""

    def __init__(self, path: Path):
        self.path = path
        self.notes: list[str] = []
        self.angle = np.pi / 180.0  # [rad] per angle unit of the file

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
            self.fail(f"format_version {version} is not supported (Choreonoid body format 2.0 is)")
        unit = _get(doc, "angle_unit", "degree")
        if unit not in ("degree", "radian"):
            self.fail(f"angle_unit must be degree or radian, got {_short(unit)}")
        self.angle = np.pi / 180.0 if unit == "degree" else 1.0
        return doc

    def body(self, doc: dict) -> Body:
        raw_links = doc.get("links")
        if not isinstance(raw_links, list) or not raw_links:
            self.fail("no links: the file needs a non-empty 'links' list")
        root = _get(doc, "root_link")
        if not isinstance(root, str):
            self.fail("root_link is missing" if root is None else f"root_link must be a link name, got {_short(root)}")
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
            self.fail(f"name must be a string, got {_short(name)}")
        spec_links, frames, sensors = self.merge(self.tree_order(links, root))
        spec = RobotSpec(name, spec_links)
        self.check_joints(links)
        body = Body(self.path, spec, frames, {}, sensors, self.notes)
        _checked(body, spec.validate)
        body.sole_centres = self.foot_links(doc.get("footLinks"), frames)
        return body

    # -- one link --
    def link(self, raw: Any, index: int, root: str) -> _RawLink:
        if not isinstance(raw, dict):
            self.fail(f"links[{index}] must be a mapping, got {_short(raw)}")
        if raw.get("type", "Link") != "Link":
            self.fail(f"links[{index}]: {_short(raw.get('type'))} nodes are not supported, only links")
        name = raw.get("name")
        if not isinstance(name, str) or not name:
            self.fail(f"links[{index}] has no name")
        where = f"link {name}"
        parent = raw.get("parent")
        if parent is not None and not isinstance(parent, str):
            self.fail(f"{where}: parent must be a link name, got {_short(parent)}")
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
        return _RawLink(name, parent, pos, rot, kind, joint, inertials, parts)

    def joint_type(self, raw: dict, where: str, is_root: bool) -> str:
        """free (root), revolute or fixed; the default is free for the root, fixed otherwise."""
        kind = _get(raw, "joint_type")
        if is_root:
            if kind == "fixed":
                self.note(f"root {where}: joint_type fixed read as free (hmpc robots are free-floating)")
            elif kind not in (None, "free"):
                self.fail(f"root {where}: joint_type must be free, got {_short(kind)}")
            return "free"
        if kind in ("prismatic", "slide"):
            self.fail(f"{where}: prismatic joints are not supported (hmpc supports revolute joints only)")
        if kind == "free":
            self.fail(f"{where}: only the root link may have a free joint")
        if kind not in (None, "revolute", "fixed"):
            self.fail(f"{where}: unknown joint_type {_short(kind)} (expected revolute, fixed, prismatic or free)")
        return kind or "fixed"

    def joint(self, raw: dict, name: str, where: str) -> Joint:
        axis = _get(raw, "joint_axis")
        if axis is None:
            self.fail(f"{where}: revolute joint without joint_axis")
        joint_name = _get(raw, "joint_name", name)
        if not isinstance(joint_name, str) or not joint_name:
            self.fail(f"{where}: joint_name must be a string, got {_short(joint_name)}")
        joint_id = _get(raw, "joint_id")
        if joint_id is not None and (isinstance(joint_id, bool) or not isinstance(joint_id, int)):
            self.fail(f"{where}: joint_id must be an integer, got {_short(joint_id)}")
        armature = self.number(_get(raw, "joint_axis_inertia", 0.0), f"{where}: joint_axis_inertia")
        if armature < 0.0:
            self.fail(f"{where}: joint_axis_inertia must not be negative, got {armature:g} kg m^2")
        return Joint(
            name=joint_name,
            axis=self.axis(axis, f"{where}: joint_axis"),
            range=self.joint_range(_get(raw, "joint_range"), f"{where}: joint_range"),
            armature=armature,
            torque_limit=DEFAULT_TORQUE_LIMIT,
            choreonoid_id=joint_id if joint_id is not None and joint_id >= 0 else None,
        )

    def inertial(self, raw: dict, where: str, massless_ok: bool) -> Inertial | None:
        """Mass [kg], CoM [m] and inertia about the CoM [kg m^2] of a node, its frame; None if massless."""
        if raw.get("mass") is None and not massless_ok:
            self.fail(f"{where}: mass is missing")
        mass = self.number(raw.get("mass", 0.0), f"{where}: mass")
        if mass < 0.0 or (mass == 0.0 and not massless_ok):
            self.fail(f"{where}: mass must be positive, got {mass:g} kg")
        if mass == 0.0:
            return None
        com = self.numbers(_get(raw, "center_of_mass", [0, 0, 0]), 3, f"{where}: center_of_mass")
        if raw.get("inertia") is None:
            self.fail(f"{where}: inertia is missing")
        return Inertial(mass, com, self.inertia(raw["inertia"], f"{where}: inertia"))

    def inertia(self, value: Any, what: str) -> np.ndarray:
        """9 numbers, row-major, symmetric positive definite [kg m^2]."""
        m = self.numbers(value, 9, f"{what} (row-major 3x3)").reshape(3, 3)
        if np.max(np.abs(m - m.T)) > 1e-9 * max(1.0, np.max(np.abs(m))):
            self.fail(f"{what} is not symmetric")
        m = (m + m.T) / 2.0
        eig = np.linalg.eigvalsh(m)
        if eig[0] <= 0.0:
            self.fail(f"{what} is not positive definite (principal moments {', '.join(f'{e:.4g}' for e in eig)})")
        return m

    # -- elements --
    def elements(self, value: Any, where: str, pose: Pose, mode: str, parts: _Parts) -> None:
        """Collect the shapes, rigid bodies and force sensors of an `elements` value: a list of
        nodes, one node, or a mapping of type -> node. `mode`: both, visual or collision."""
        if value is None:
            return
        if isinstance(value, dict):
            nodes = [(value["type"], value)] if "type" in value else list(value.items())
        elif isinstance(value, list):
            nodes = [(node.get("type") if isinstance(node, dict) else None, node) for node in value]
        else:
            self.fail(f"{where}: elements must be a list or a mapping, got {_short(value)}")
        for kind, node in nodes:
            if not isinstance(node, dict) or not isinstance(kind, str):
                self.fail(f"{where}: every element must be a mapping with a type, got {_short(node)}")
            self.element(kind, node, where, pose, mode, parts)

    def element(self, kind: str, node: dict, where: str, pose: Pose, mode: str, parts: _Parts) -> None:
        if kind != "Group":  # Choreonoid groups carry no transform
            pose = self.compose(pose, node, f"{where}: {kind}")
        if kind in ("Visual", "Collision"):
            inner = kind.lower()
            if mode not in ("both", inner):
                self.fail(f"{where}: a {kind} node inside a {mode.capitalize()} node")
            for key, sub in (("shape", "Shape"), ("resource", "Resource")):
                if isinstance(node.get(key), dict):
                    self.element(sub, node[key], where, pose, inner, parts)
            self.elements(node.get("elements"), where, pose, inner, parts)
        elif kind in ("Transform", "Group"):
            scale = node.get("scale")
            if scale is not None and not np.allclose(self.numbers(scale, 3, f"{where}: scale"), 1.0):
                self.note(f"skipped a scaled {kind} on {where}")
                return
            self.elements(node.get("elements"), where, pose, mode, parts)
        elif kind == "Shape":
            geom = self.shape(node, where, pose, mode)
            if geom is not None:
                parts.geoms.append(geom)
        elif kind == "Resource":
            self.note(f"skipped mesh resource {node.get('uri', '(no uri)')} on {where}")
        elif kind == "RigidBody":
            inertial = self.inertial(node, f"{where}: RigidBody", massless_ok=True)
            if inertial is not None:
                parts.masses.append(_moved(inertial, pose))
            self.elements(node.get("elements"), where, pose, mode, parts)
        elif kind == "ForceSensor":
            parts.force_sensors.append(pose[0])
        elif kind not in IGNORED_ELEMENTS:
            self.note(f"ignored an element of unknown type {kind} on {where}")

    def shape(self, node: dict, where: str, pose: Pose, mode: str) -> Geom | None:
        """The MJCF primitive of a Shape node; None (with a note) for meshes and other geometry."""
        geo = node.get("geometry")
        if not isinstance(geo, dict):
            self.fail(f"{where}: Shape without a geometry mapping")
        kind = geo.get("type")
        if kind == "Resource":
            self.note(f"skipped mesh resource {geo.get('uri', '(no uri)')} on {where}")
            return None
        if not isinstance(kind, str) or kind not in PRIMITIVES:
            self.note(f"skipped {_short(kind)} geometry on {where} (only Box, Sphere, Cylinder, Capsule convert)")
            return None
        what = f"{where}: {kind} geometry"
        pos, rot = pose
        if kind == "Box":
            size = tuple(self.numbers(geo.get("size"), 3, f"{what} size") / 2.0)
        elif kind == "Sphere":
            size = (self.number(geo.get("radius"), f"{what} radius"),)
        else:
            radius, height = (self.number(geo.get(key), f"{what} {key}") for key in ("radius", "height"))
            size = (radius, height / 2.0)
            rot = rot @ Y_TO_Z
        if min(size) <= 0.0:
            self.fail(f"{what}: sizes must be positive")
        return Geom(PRIMITIVES[kind], size, pos=_tidy(pos), rot=_tidy(rot), collide=mode != "visual",
                    rgba=self.colour(node, where))

    def colour(self, node: dict, where: str) -> tuple[float, float, float, float]:
        """RGBA of a shape's appearance.material (diffuse_color, transparency)."""
        appearance = node.get("appearance")
        material = appearance.get("material") if isinstance(appearance, dict) else None
        if not isinstance(material, dict):
            return DEFAULT_RGBA
        rgb = self.numbers(_get(material, "diffuse_color", DEFAULT_RGBA[:3]), 3, f"{where}: diffuse_color")
        alpha = 1.0 - self.number(material.get("transparency", 0.0), f"{where}: transparency")
        r, g, b, a = (float(c) for c in np.clip([*rgb, alpha], 0.0, 1.0))
        return r, g, b, a

    # -- values --
    def number(self, value: Any, what: str) -> float:
        """A finite number; strings such as '1e-5' (which YAML 1.1 leaves as text) are read too."""
        try:
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                raise ValueError
            x = float(value)
        except ValueError:
            self.fail(f"{what} must be a number, got {_short(value)}")
        if not np.isfinite(x):
            self.fail(f"{what} must be finite, got {_short(value)}")
        return x

    def numbers(self, value: Any, n: int, what: str) -> np.ndarray:
        if not isinstance(value, list) or len(value) != n:
            self.fail(f"{what} must be a list of {n} numbers, got {_short(value)}")
        return np.array([self.number(v, f"{what}: each entry") for v in value])

    def compose(self, pose: Pose, node: dict, what: str) -> Pose:
        """`pose` followed by the node's own translation [m] and rotation."""
        if "translation" not in node and "rotation" not in node:
            return pose
        p, r = pose
        t = self.numbers(node.get("translation", [0, 0, 0]), 3, f"{what} translation")
        return p + r @ t, r @ self.rotation(node.get("rotation"), f"{what} rotation")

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
                self.fail(f"{what} must be X, Y, Z, -X, -Y, -Z or [x, y, z], got {_short(value)}")
            return np.array(AXES[key], dtype=float)
        a = self.numbers(value, 3, what)
        norm = np.linalg.norm(a)
        if norm < 1e-9:
            self.fail(f"{what} is the zero vector")
        return _tidy(a / norm)

    def joint_range(self, value: Any, what: str) -> tuple[float, float] | None:
        """[min, max] in the angle unit, a number r for [-r, r], or unlimited (None) -> rad."""
        if value is None or _unlimited(value):
            return None
        bounds = value if isinstance(value, list) else [-self.number(value, what), value]
        if len(bounds) != 2:
            self.fail(f"{what} must be [min, max], a number or unlimited, got {_short(value)}")
        if any(_unlimited(v) for v in bounds):
            return None
        lo, hi = (self.number(v, what) * self.angle for v in bounds)
        if not lo < hi:
            self.fail(f"{what} {_short(value)} is empty (min must be below max)")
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

    def merge(self, order: list[_RawLink]) -> tuple[list[Link], dict[str, tuple[str, Pose]], dict]:
        """The spec links: each fixed link folded into the nearest non-fixed ancestor."""
        frames: dict[str, tuple[str, Pose]] = {}
        kept: dict[str, dict] = {}
        masses: dict[str, list[Inertial]] = {}
        geoms: dict[str, list[Geom]] = {}
        sensors: dict[str, list[np.ndarray]] = {}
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
                    kept[host] = dict(parent=parent_host, pos=_tidy(pose_in_host[0]), rot=_tidy(pose_in_host[1]),
                                      joint=raw.joint)
            frames[raw.name] = (host, pose)
            masses.setdefault(host, []).extend(_moved(m, pose) for m in raw.inertials)
            geoms.setdefault(host, []).extend(_moved_geom(g, pose) for g in raw.parts.geoms)
            sensors.setdefault(host, []).extend(pose[0] + pose[1] @ s for s in raw.parts.force_sensors)
        links = [
            Link(name, k["parent"], k["pos"], k["rot"], _combined(masses[name]), k["joint"], geoms[name])
            for name, k in kept.items()
        ]
        return links, frames, {name: s for name, s in sensors.items() if s}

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
        """``footLinks: [{link: NAME, sole_center: [x, y, z]}, ...]``: spec link -> sole centre in its frame."""
        if value is None:
            return {}
        if not isinstance(value, list):
            self.fail("footLinks must be a list of {link: NAME, sole_center: [x, y, z]}")
        out: dict[str, np.ndarray | None] = {}
        for entry in value:
            name = entry.get("link") if isinstance(entry, dict) else None
            if not isinstance(name, str) or name not in frames:
                self.fail(f"footLinks: {_short(entry)} does not name a link of the file")
            host, (p, r) = frames[name]
            centre = entry.get("sole_center")
            out[host] = None if centre is None else p + r @ self.numbers(centre, 3, f"footLinks {name}: sole_center")
        return out


# ---- feet, groups, posture -----------------------------------------------------------------

def _foot_links(body: Body, feet: tuple[str, str] | None, poses: dict[str, Pose]) -> tuple[str, str]:
    """(left, right) foot links of the spec: as given, else from footLinks, else detected."""
    if feet is not None:
        names = list(feet)
        if len(names) != 2:
            raise InputError(body.path, f"feet must name two links, left and right, got {_short(names)}")
        for name in names:
            if not isinstance(name, str) or name not in body.frames:
                raise InputError(body.path, f"feet: {_short(name)} is not a link of the file")
        pair = [body.frames[name][0] for name in names]
        _check_feet(body, pair)
        return pair[0], pair[1]
    if len(body.sole_centres) == 2:
        pair = list(body.sole_centres)
    else:
        if body.sole_centres:
            body.notes.append(f"footLinks names {len(body.sole_centres)} links, not 2: ignored, feet detected")
        pair = _detect_feet(body, poses)
    _check_feet(body, pair)
    pair.sort(key=lambda name: -poses[name][0][1])
    dy = poses[pair[0]][0][1] - poses[pair[1]][0][1]
    if dy < HEIGHT_TIE:
        raise InputError(body.path, f"cannot tell left from right: feet {pair[0]} and {pair[1]} have the same y; "
                                    "give the feet (left, right)")
    return pair[0], pair[1]


def _check_feet(body: Body, pair: list[str]) -> None:
    if pair[0] == pair[1] or pair[1] in _ancestors(body.spec, pair[0]) or pair[0] in _ancestors(body.spec, pair[1]):
        raise InputError(body.path, f"feet {pair[0]} and {pair[1]} must be two different legs' links")
    if body.spec.root.name in pair:
        raise InputError(body.path, f"the root link {body.spec.root.name} cannot be a foot")


def _detect_feet(body: Body, poses: dict[str, Pose]) -> list[str]:
    """The lowest link (ties: the deepest) of each of the two branches, below the first
    branching link, that reach lowest. Heights with all joints at the nominal posture."""
    spec = body.spec
    children = _children(spec)
    top = spec.root.name
    while len(children[top]) == 1:
        top = children[top][0]
    if len(children[top]) < 2:
        raise InputError(body.path, "cannot find two legs (the link tree does not branch); give the feet")
    depth = {link.name: len(_ancestors(spec, link.name)) for link in spec.links}
    lows = []
    for branch in children[top]:
        sub = _subtree(children, branch)
        z_min = min(poses[n][0][2] for n in sub)
        lows.append(max((n for n in sub if poses[n][0][2] <= z_min + HEIGHT_TIE), key=lambda n: depth[n]))
    lows.sort(key=lambda n: poses[n][0][2])
    return lows[:2]


def _add_sole(body: Body, link_name: str, poses: dict[str, Pose]) -> Foot:
    """Put the sole-centre site on a foot link and return the foot.

    The site's axes are the world's at the nominal posture (x forward, z up). Its place:
    footLinks' sole_center, else the bottom centre of the lowest Box collision geometry,
    else the ForceSensor, else the link origin. A foot without collision geometry gets a
    `SOLE_BOX` whose bottom face is centred on the site.
    """
    link = body.spec.link(link_name)
    r_world = poses[link_name][1]
    r_site = _tidy(r_world.T)
    boxes = [_corners(g, r_world) for g in link.geoms if g.collide and g.type == "box"]
    lowest = min(boxes, key=lambda c: c[:, 2].min()) if boxes else None
    centre = body.sole_centres.get(link_name)
    if centre is None and lowest is not None:
        lo, hi = lowest.min(axis=0), lowest.max(axis=0)
        centre = r_world.T @ np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    elif centre is None and body.force_sensors.get(link_name):
        centre = body.force_sensors[link_name][0]
    elif centre is None:
        centre = np.zeros(3)
        body.notes.append(f"foot link {link_name}: no sole hint (footLinks, Box collision, ForceSensor): "
                          "sole site at the link origin")
    centre = _tidy(centre)
    length, width, thickness = SOLE_BOX
    sole = (-length / 2.0, length / 2.0, -width / 2.0, width / 2.0)
    if lowest is not None:
        s = r_world @ centre
        lo, hi = lowest.min(axis=0) - s, lowest.max(axis=0) - s
        sole = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    elif not any(g.collide for g in link.geoms):
        link.geoms.append(Geom(
            "box", (length / 2.0, width / 2.0, thickness / 2.0), pos=_tidy(centre + r_site @ [0, 0, thickness / 2.0]),
            rot=r_site, rgba=(0.95, 0.55, 0.15, 1.0), name=f"{link_name}_sole_box",
        ))
        body.notes.append(f"foot link {link_name} has no collision geometry: added a {length:g} x {width:g} x "
                          f"{thickness:g} m sole box above its sole site")
    else:
        body.notes.append(f"foot link {link_name} has no Box collision geometry: sole rectangle taken as "
                          f"{length:g} x {width:g} m")
    frame = f"{link_name}_sole"
    link.sites.append(Site(frame, centre, r_site))
    return Foot(frame=frame, link=link_name, sole=sole)


def _limb_groups(
    spec: RobotSpec, left: str, right: str, poses: dict[str, Pose], notes: list[str]
) -> tuple[list[str], list[str], dict[str, list[str]], dict[str, list[str]]]:
    """(torso, head, arms, legs) joint names. Legs: the joints from the feet's common ancestor
    (excluded) down to each foot. Other limbs: the run of joints from each other leaf up to
    the nearest branching ancestor; the highest-ending is the head when there are 3 or more,
    the others are arms by the sign of y of their end. Torso: every other joint."""
    joint_of = {link.name: link.joint.name for link in spec.links if link.joint is not None}
    children = _children(spec)
    common = next(a for a in _ancestors(spec, left) if a in _ancestors(spec, right))
    leg_links = {side: _path_below(spec, foot, common) for side, foot in zip(SIDES, (left, right))}
    on_legs = set(leg_links["left"]) | set(leg_links["right"])
    chains = []
    for link in spec.links:
        if children[link.name] or link.name in on_legs or link.parent is None:
            continue
        chain = [link.name]
        while (parent := spec.link(chain[-1]).parent) is not None and parent in joint_of \
                and len(children[parent]) == 1:
            chain.append(parent)
        chains.append(chain[::-1])

    def leftover(chain: list[str], why: str) -> None:
        notes.append(f"joints {', '.join(joint_of[n] for n in chain)} ({why}) are listed under torso")

    limbs = []
    for chain in chains:
        if spec.link(chain[0]).parent in on_legs:
            leftover(chain, "hang from a leg")
        else:
            limbs.append(chain)
    head = max(limbs, key=lambda c: poses[c[-1]][0][2]) if len(limbs) >= 3 else []
    arms: dict[str, list[str]] = {side: [] for side in SIDES}
    for chain in sorted((c for c in limbs if c is not head), key=len, reverse=True):
        y = poses[chain[-1]][0][1]
        side = "left" if y > HEIGHT_TIE else "right" if y < -HEIGHT_TIE else None
        if side is None:
            leftover(chain, "a limb ending at y = 0")
        elif arms[side]:
            leftover(chain, f"a second {side} arm")
        else:
            arms[side] = chain
    grouped = set(on_legs) | set(head) | set(arms["left"]) | set(arms["right"])
    torso = [joint_of[link.name] for link in spec.links if link.name in joint_of and link.name not in grouped]

    def joints(names: list[str]) -> list[str]:
        return [joint_of[n] for n in names]

    return (torso, joints(head), {s: joints(arms[s]) for s in SIDES},
            {s: joints(leg_links[s]) for s in SIDES})


def _nominal_angles(spec: RobotSpec, notes: list[str]) -> dict[str, float]:
    """Every joint at 0 rad, clamped into its range."""
    out = {}
    for joint in spec.joints:
        q = 0.0 if joint.range is None else float(np.clip(0.0, *joint.range))
        if q != 0.0:
            notes.append(f"joint {joint.name}: 0 is outside its range, nominal angle {q:.6g} rad")
        out[joint.name] = q
    return out


def _site_height(spec: RobotSpec, site: str, poses: dict[str, Pose]) -> float:
    """Height [m] of a site above the root origin, at the posture of `poses`."""
    for link in spec.links:
        for s in link.sites:
            if s.name == site:
                p, r = poses[link.name]
                return float((p + r @ s.pos)[2])
    raise KeyError(site)


# ---- small helpers -----------------------------------------------------------------------

def _get(node: dict, key: str, default: Any = None) -> Any:
    """node[key] under its format 2.0 name or its older camelCase one."""
    if key in node:
        return node[key]
    return node.get(ALIASES.get(key, key), default)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _unlimited(value: Any) -> bool:
    return isinstance(value, str) and value.strip().lstrip("+-").lower() in ("unlimited", "inf", "infinity")


def _tidy(a: Any) -> np.ndarray:
    """Round-off removed (entries within 1e-12 of 0 or +-1 snapped), so that identity
    rotations stay exact in the MJCF."""
    a = np.array(a, dtype=float)
    a[np.abs(a) < 1e-12] = 0.0
    near_one = np.abs(np.abs(a) - 1.0) < 1e-12
    a[near_one] = np.sign(a[near_one])
    return a


def _moved(inertial: Inertial, pose: Pose) -> Inertial:
    """The same body described in the frame where `pose` is given."""
    p, r = pose
    return Inertial(inertial.mass, p + r @ inertial.com, r @ inertial.inertia @ r.T)


def _moved_geom(geom: Geom, pose: Pose) -> Geom:
    p, r = pose
    return dataclasses.replace(geom, pos=_tidy(p + r @ geom.pos), rot=_tidy(r @ geom.rot))


def _combined(parts: list[Inertial]) -> Inertial:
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


def _corners(geom: Geom, r_world: np.ndarray) -> np.ndarray:
    """The 8 corners of a box geom, relative to its link origin, in world-parallel axes."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    local = geom.pos + (signs * np.asarray(geom.size)) @ np.asarray(geom.rot).T
    return local @ r_world.T


def _children(spec: RobotSpec) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {link.name: [] for link in spec.links}
    for link in spec.links:
        if link.parent is not None:
            out[link.parent].append(link.name)
    return out


def _ancestors(spec: RobotSpec, name: str) -> list[str]:
    """The links above `name`, nearest first."""
    parent = {link.name: link.parent for link in spec.links}
    out = []
    while (name := parent[name]) is not None:
        out.append(name)
    return out


def _path_below(spec: RobotSpec, name: str, top: str) -> list[str]:
    """The links from just below `top` down to `name`."""
    path = [name]
    for ancestor in _ancestors(spec, name):
        if ancestor == top:
            break
        path.append(ancestor)
    return path[::-1]


def _subtree(children: dict[str, list[str]], name: str) -> list[str]:
    out, stack = [], [name]
    while stack:
        out.append(stack.pop())
        stack.extend(children[out[-1]])
    return out


def _checked(body: Body, call: Callable[[], T]) -> T:
    """`call()` with the spec's ValueErrors as InputErrors of the body file."""
    try:
        return call()
    except ValueError as exc:
        raise InputError(body.path, f"invalid robot: {exc}") from None
