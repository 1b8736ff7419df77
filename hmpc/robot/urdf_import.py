"""Importer of URDF robots into an hmpc robot: the same MJCF and metadata as `import_body`.

The kinematics and inertias come from pinocchio's URDF parser (`pinocchio.buildModelFromUrdf`,
urdfdom underneath): the joint tree, each joint's placement in its parent's frame and axis, each
body's mass, CoM and inertia about the CoM with the links of fixed joints merged in, the joint
limits (rad), efforts (N m), velocities (rad/s) and damping. What pinocchio does not keep (the
visual and collision geometry with its poses in the link frames, materials, and whether a limit
was given at all) is read from the file with xml.etree. Units are URDF's: SI, angles in rad,
``rpy`` fixed-axis roll, pitch, yaw (R = Rz Ry Rx).

Defaults, stated in the notes: a joint without a positive effort gets `imported.default_torque_limit`;
without damping 0; armature 0 (URDF has none); a velocity of 0 means no velocity limit; a
continuous joint is unlimited. Mesh files that MuJoCo reads (STL, OBJ) become MJCF meshes,
others (e.g. COLLADA .dae) are skipped and get stand-ins. The metadata is inferred as for body
files (`hmpc.robot.infer`); a URDF carries no Choreonoid joint ids.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin

from hmpc.errors import InputError
from hmpc.robot import meshes
from hmpc.robot.imported import ImportResult, ParsedRobot, Pose, moved_geom, short, tidy
from hmpc.robot.infer import check_output, write_import
from hmpc.robot.spec import Geom, Inertial, Joint, Link, Mesh, RobotSpec
from hmpc.rotations import rpy_to_matrix

DEFAULT_RGBA = (0.7, 0.7, 0.75, 1.0)
REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}


def import_urdf(urdf_path: str | Path, out_xml: str | Path, feet: tuple[str, str] | None = None,
                knee_bend: float = 0.0) -> ImportResult:
    """Convert a URDF file into `out_xml` (MJCF) and its ``<stem>.robot.yaml``.

    `feet` names the left and right foot links (default: detected, the lowest link of each of
    the two lowest branches); `knee_bend` [rad] bends the knees of the nominal posture.
    Raises InputError for every problem with the input.
    """
    check_output(out_xml)
    return write_import(read_urdf(urdf_path), out_xml, feet, knee_bend)


def read_urdf(urdf_path: str | Path) -> ParsedRobot:
    """Parse a URDF file into a `ParsedRobot` (fixed links merged, no feet yet)."""
    path = Path(urdf_path)
    root = _xml_root(path)
    model, messages = _pinocchio_model(path)
    notes: list[str] = []
    if messages:
        notes.append(f"urdfdom (pinocchio's parser) reported: {' | '.join(messages)}")
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, element in joints.items():
        if element.find("mimic") is not None:
            raise InputError(path, f"joint {name}: mimic joints are not supported")
    spec, frames, torque_defaulted = _spec(path, root.get("name") or path.stem, model, joints, notes)
    parsed = ParsedRobot(path, spec, frames, notes, torque_defaulted=torque_defaulted)
    _geometry(parsed, root)
    parsed.checked(spec.validate)
    return parsed


def _xml_root(path: Path) -> ET.Element:
    """The <robot> element, after checking the file reads as XML."""
    if not path.exists():
        raise InputError(path, "no such file")
    if path.is_dir():
        raise InputError(path, "is a directory, not a URDF file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, column = exc.position
        raise InputError(path, f"XML syntax error at line {line}, column {column + 1}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read: {exc}") from None
    if root.tag != "robot":
        raise InputError(path, f"not a URDF file: the root element is <{root.tag}>, not <robot>")
    if root.find("link") is None:
        raise InputError(path, "no links: a URDF robot needs at least one <link>")
    return root


@contextmanager
def _captured_stderr():
    """Collect what C libraries write to file descriptor 2 (urdfdom's messages) into a list."""
    lines: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace")
            lines += [" ".join(line.split()) for line in text.splitlines() if line.strip().startswith("Error")]


def _pinocchio_model(path: Path) -> tuple[pin.Model, list[str]]:
    """pinocchio's model of the URDF on a free flyer, and urdfdom's error lines."""
    with _captured_stderr() as messages:
        try:
            model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        except Exception as exc:  # pinocchio raises plain RuntimeError / ValueError variants
            first = next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), type(exc).__name__)
            error = InputError(path, f"pinocchio cannot read it: {first}")
        else:
            error = None
    if error is not None:
        raise error
    return model, list(messages)


def _spec(path: Path, name: str, model: pin.Model, joints: dict[str, ET.Element],
          notes: list[str]) -> tuple[RobotSpec, dict[str, tuple[str, Pose]], list[str]]:
    """The spec links (one per pinocchio joint, the root on the free flyer), the frame of every
    URDF link in them, and the joints without a positive effort limit (their torque limit is
    `infer.robot_meta`'s default)."""
    body_of = {}  # pinocchio joint -> the URDF link it moves (the body frame right after its joint frame)
    frames: dict[str, tuple[str, Pose]] = {}
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and model.frames[frame.parentFrame].type == pin.FrameType.JOINT:
            body_of.setdefault(frame.parentJoint, frame.name)
    merged = []
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY:
            frames[frame.name] = (body_of[frame.parentJoint], (tidy(frame.placement.translation),
                                                               tidy(frame.placement.rotation)))
        elif frame.type == pin.FrameType.FIXED_JOINT and frame.name != "universe":
            merged.append(frame.name)
    if merged:
        notes.append(f"merged the links of fixed joints into their parents: {', '.join(merged)}")
    links, defaults = [], {"torque": [], "damping": [], "velocity": [], "range": []}
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        inertial = Inertial(float(inertia.mass), np.array(inertia.lever), np.array(inertia.inertia))
        parent = None if j == 1 else body_of[model.parents[j]]
        placement = model.jointPlacements[j]
        joint = None if j == 1 else _joint(path, model, j, joints.get(model.names[j]), defaults)
        links.append(Link(body_of[j], parent, tidy(placement.translation), tidy(placement.rotation), inertial, joint))
    texts = {
        "damping": "joints without damping get 0 N m s/rad",
        "velocity": "joints with velocity 0 (or none) get no velocity limit",
        "range": "joints without a joint range (continuous, or lower >= upper) are unlimited",
    }
    notes += [f"{texts[key]}: {', '.join(names)}" for key, names in defaults.items() if names and key in texts]
    if len(links) > 1:
        notes.append("URDF gives no armature: every joint gets 0 kg m^2")
    return RobotSpec(name, links), frames, defaults["torque"]


def _joint(path: Path, model: pin.Model, j: int, element: ET.Element | None, defaults: dict[str, list[str]]) -> Joint:
    """The hinge of pinocchio joint j: axis (its own frame), range, effort, velocity and damping."""
    jm, name = model.joints[j], model.names[j]
    kind = jm.shortname()
    if kind not in REVOLUTE | CONTINUOUS:
        what = (element.get("type") if element is not None else None) or kind
        raise InputError(path, f"joint {name}: {what} joints are not supported (hmpc supports revolute and "
                               "continuous joints only)")
    specific = jm.extract()  # RX, RY, RZ (and their unbounded kinds) name their axis, the unaligned ones keep it
    axis = np.asarray(specific.getMotionAxis() if hasattr(specific, "getMotionAxis") else specific.axis, dtype=float)
    if not np.linalg.norm(axis) > 1e-9:
        raise InputError(path, f"joint {name}: the axis is the zero vector")
    iv = jm.idx_v
    rng = None
    if kind in REVOLUTE:
        lo, hi = float(model.lowerPositionLimit[jm.idx_q]), float(model.upperPositionLimit[jm.idx_q])
        limited = element is not None and element.find("limit") is not None and np.isfinite(lo) and np.isfinite(hi)
        rng = (lo, hi) if limited and lo < hi else None
    if rng is None:
        defaults["range"].append(name)
    effort, velocity, damping = (float(a[iv]) for a in (model.effortLimit, model.velocityLimit, model.damping))
    if not (np.isfinite(effort) and effort > 0.0):
        defaults["torque"].append(name)
        effort = 0.0  # set by infer.robot_meta
    if not (np.isfinite(velocity) and velocity > 0.0):
        defaults["velocity"].append(name)
        velocity = None
    if damping <= 0.0 or not np.isfinite(damping):
        defaults["damping"].append(name)
        damping = 0.0
    return Joint(name=name, axis=tidy(axis / np.linalg.norm(axis)), range=rng, damping=damping, torque_limit=effort,
                 velocity_limit=velocity)


# ---- geometry -----------------------------------------------------------------------------------

def _geometry(parsed: ParsedRobot, root: ET.Element) -> None:
    """The visual and collision shapes of every link, moved into the spec link that carries it.
    Collision shapes of a link that has visual ones are drawn transparent."""
    colours = _named_colours(root)
    spec = parsed.spec
    mesh_assets: dict[tuple[str, tuple[float, ...]], Mesh] = {}
    for element in root.iter("link"):
        name = element.get("name")
        if name not in parsed.frames:
            continue
        host, pose = parsed.frames[name]
        unseen = DEFAULT_RGBA[:3] + (0.0,) if element.findall("visual") else DEFAULT_RGBA  # collision shapes
        for kind, collide in (("visual", False), ("collision", True)):
            for item in element.findall(kind):
                rgba = unseen if collide else _colour(item, colours)
                geom = _shape(parsed, item, f"link {name}", collide, rgba, mesh_assets)
                if geom is not None:
                    spec.link(host).geoms.append(moved_geom(geom, pose))
                    if geom.type == "mesh" and collide:
                        parsed.note("collision meshes: MuJoCo collides with their convex hulls")
                elif item.find("geometry/mesh") is not None:
                    parsed.skipped_meshes.setdefault(host, []).append(item.find("geometry/mesh").get("filename", ""))
    spec.meshes = list(mesh_assets.values())


def _shape(parsed: ParsedRobot, item: ET.Element, where: str, collide: bool,
           rgba: tuple[float, float, float, float], mesh_assets: dict) -> Geom | None:
    """The geom of a <visual> or <collision> element in its link frame; None (noted) where it
    does not convert."""
    pos, rot = _origin(parsed.path, item.find("origin"), where)
    geometry = item.find("geometry")
    shape = geometry[0] if geometry is not None and len(geometry) else None
    if shape is None:
        raise InputError(parsed.path, f"{where}: a <{item.tag}> without geometry")
    what = f"{where}: {shape.tag}"
    if shape.tag == "mesh":
        return _mesh(parsed, shape, what, pos, rot, collide, rgba, mesh_assets)
    if shape.tag == "box":
        size = tuple(v / 2.0 for v in _numbers(parsed.path, shape.get("size"), 3, f"{what} size"))
        kind = "box"
    elif shape.tag == "sphere":
        size, kind = (_numbers(parsed.path, shape.get("radius"), 1, f"{what} radius")[0],), "sphere"
    elif shape.tag in ("cylinder", "capsule"):
        radius = _numbers(parsed.path, shape.get("radius"), 1, f"{what} radius")[0]
        length = _numbers(parsed.path, shape.get("length"), 1, f"{what} length")[0]
        size, kind = (radius, length / 2.0), shape.tag
    else:
        parsed.note(f"skipped {shape.tag} geometry on {where} (box, sphere, cylinder, capsule and mesh convert)")
        return None
    if min(size) <= 0.0:
        raise InputError(parsed.path, f"{what}: sizes must be positive")
    return Geom(kind, tuple(float(s) for s in size), pos=pos, rot=rot, collide=collide, rgba=rgba)


def _mesh(parsed: ParsedRobot, shape: ET.Element, what: str, pos: np.ndarray, rot: np.ndarray, collide: bool,
          rgba: tuple[float, float, float, float], mesh_assets: dict) -> Geom | None:
    uri = shape.get("filename", "")
    scale = tuple(_numbers(parsed.path, shape.get("scale", "1 1 1"), 3, f"{what} scale"))
    try:
        if min(scale) <= 0.0:
            raise meshes.MeshError(f"{uri}: mirrored or flat (scale {scale})")
        file = meshes.resolve(uri, parsed.path.parent)
        meshes.vertices(file, scale)
    except meshes.MeshError as exc:
        parsed.note(f"skipped mesh {uri} on {what.rsplit(':', 1)[0]}")
        parsed.note(str(exc))
        return None
    key = (str(file), scale)
    if key not in mesh_assets:
        safe = "".join(c if c.isalnum() or c in "_-." else "_" for c in file.stem)
        mesh_assets[key] = Mesh(f"{safe}_{len(mesh_assets)}", file=file, scale=scale)
    return Geom("mesh", (), pos=pos, rot=rot, collide=collide, rgba=rgba, mesh=mesh_assets[key].name)


def _origin(path: Path, element: ET.Element | None, where: str) -> Pose:
    """(xyz [m], R = Rz Ry Rx of rpy [rad]) of an <origin>; identity where absent."""
    if element is None:
        return np.zeros(3), np.eye(3)
    xyz = _numbers(path, element.get("xyz", "0 0 0"), 3, f"{where}: origin xyz")
    rpy = _numbers(path, element.get("rpy", "0 0 0"), 3, f"{where}: origin rpy")
    return tidy(xyz), tidy(rpy_to_matrix(rpy))


def _named_colours(root: ET.Element) -> dict[str, tuple[float, float, float, float]]:
    """Every material of the file that has a name and a colour (top level or inside a link)."""
    out = {}
    for material in root.iter("material"):
        colour = material.find("color")
        if material.get("name") and colour is not None and colour.get("rgba"):
            out.setdefault(material.get("name"), _rgba(colour.get("rgba")))
    return out


def _colour(item: ET.Element, colours: dict) -> tuple[float, float, float, float]:
    """A visual's colour: its material's own <color>, else the named material's, else the default."""
    material = item.find("material")
    if material is None:
        return DEFAULT_RGBA
    colour = material.find("color")
    if colour is not None and colour.get("rgba"):
        return _rgba(colour.get("rgba"))
    return colours.get(material.get("name", ""), DEFAULT_RGBA)


def _rgba(text: str) -> tuple[float, float, float, float]:
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != 4 or not all(np.isfinite(values)):
        return DEFAULT_RGBA
    r, g, b, a = (float(c) for c in np.clip(values, 0.0, 1.0))
    return r, g, b, a


def _numbers(path: Path, text: str | None, n: int, what: str) -> np.ndarray:
    """n finite numbers from a space-separated attribute."""
    try:
        values = np.array([float(v) for v in (text or "").split()])
    except ValueError:
        values = np.array([])
    if values.size != n or not np.all(np.isfinite(values)):
        raise InputError(path, f"{what} must be {n} number{'s' if n > 1 else ''}, got {short(text)}")
    return values
