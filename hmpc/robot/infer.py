"""The metadata of an imported robot, inferred from its tree and geometry, and the writing of the import.

`write_import` turns a `ParsedRobot` (from `body_reader` or `urdf_import`) into ``OUT.xml`` and
``OUT.robot.yaml``. What it infers, each stated in the import's notes:

* the feet: as given, else the file's foot links (``footLinks``), else the lowest link of each
  of the two branches below the first branching link that reach lowest; left is the one at +y;
* a sole site on each foot (axes the world's at the nominal posture, x forward, z up) at the
  file's sole centre, else the bottom centre of the foot's lowest collision box, else its force
  sensor, else the link origin; the sole is always a box: a foot without a collision box gets one
  (`SOLE_BOX`, or spanning its other collision shapes, whose meshes then stop colliding);
* the limb groups: legs from the feet's common ancestor down to each foot, arms and head from the
  other leaves up to their branching link, the torso the rest;
* toes: a leg that ends in its toe joint (the role, a pitch joint beyond the ankle) has its foot where the toe
  hangs: the foot link is the toe joint's parent, the toe joint leaves the leg (its inverse kinematics is the six
  joints to the ankle) for the torso group, and the links hanging from a foot keep visual shapes only, the
  foot's sole box spanning their collision shapes and its own (a foot touches the ground with one flat sole);
* the joint roles (`hmpc.robot.roles`) and the Choreonoid joint ids (where the file has them);
* the nominal posture: the file's initial angles, else 0, clamped into the joint ranges; with a
  `knee_bend`, each knee bent by it, the hip and ankle pitch keeping the sole flat with the ankle
  above its unbent place; the nominal base height stands the lower sole on z = 0;
* the ankle links (the foot link's ancestors at its origin: a multi-axis ankle's intermediate links)
  have visual shapes only: the foot touches the ground with its sole;
* the torque limit of every joint whose file gives none (`imported.default_torque_limit` of the mass
  and the nominal CoM height above the soles);
* visual stand-ins (capsules) on links whose meshes did not convert.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpc.errors import InputError
from hmpc.robot.imported import ImportResult, ParsedRobot, Pose, default_torque_limit, short, tidy
from hmpc.robot.meshes import vertices
from hmpc.robot.meta import SIDES, Foot, RobotMeta, metadata_path_for
from hmpc.robot.roles import infer_roles
from hmpc.robot.spec import Geom, RobotSpec, Site, link_poses

SOLE_BOX = (0.25, 0.10, 0.03)  # [m] length (x), width (y), thickness of an added sole box
HEIGHT_TIE = 1e-9  # [m] link heights closer than this count as equal
STAND_IN_RADIUS = 0.02  # [m] of a visual capsule standing in for meshes that did not convert
STAND_IN_RGBA = (0.6, 0.6, 0.65, 0.6)
SOLE_RGBA = (0.95, 0.55, 0.15, 1.0)


def write_import(parsed: ParsedRobot, out_xml: str | Path, feet: tuple[str, str] | None = None,
                 knee_bend: float = 0.0) -> ImportResult:
    """Infer the metadata of `parsed` and write `out_xml` (MJCF) and ``<stem>.robot.yaml`` beside it.
    `knee_bend` [rad] bends the nominal knees. Raises InputError for every problem with the input."""
    out = check_output(out_xml)
    meta = robot_meta(parsed, out, feet, knee_bend)
    meta_path = metadata_path_for(out)
    mjcf = parsed.checked(lambda: parsed.spec.to_mjcf(out.parent))
    try:
        out.write_text(mjcf)
        meta.save(meta_path)
    except OSError as exc:
        raise InputError(out, f"cannot write: {exc.strerror or exc}") from None
    return ImportResult(out, meta_path, len(parsed.spec.joints), parsed.spec.mass, list(parsed.notes))


def check_output(out_xml: str | Path) -> Path:
    """The output MJCF path, which must end in .xml."""
    out = Path(out_xml)
    if out.suffix != ".xml":
        raise InputError(out, "the output MJCF file must end in .xml")
    return out


def robot_meta(parsed: ParsedRobot, out_xml: Path, feet: tuple[str, str] | None = None,
               knee_bend: float = 0.0) -> RobotMeta:
    """The metadata of a parsed robot (module docstring). Adds the sole sites, sole boxes and
    stand-ins to `parsed.spec`; notes go to `parsed.notes`."""
    spec = parsed.spec
    nominal = _nominal_angles(spec, parsed.initial_angles, parsed.notes, bent=bool(knee_bend))
    unbent = link_poses(spec, nominal)
    left, right = _foot_links(parsed, feet, unbent)
    torso, head, arms, legs = _limb_groups(spec, left, right, unbent, parsed.notes)
    roles, role_notes = infer_roles(spec, torso, head, arms, legs)
    left, right = (_off_the_toe(parsed, side, link, legs, torso, roles) for side, link in zip(SIDES, (left, right)))
    if knee_bend:
        nominal = _bend_knees(parsed, nominal, roles, knee_bend)
    poses = link_poses(spec, nominal)
    foot = {side: _add_sole(parsed, link, poses) for side, link in zip(SIDES, (left, right))}
    for link in (left, right):
        _visual_ankle(parsed, link)
    _add_stand_ins(parsed, {left, right})
    sole_z = min(_site_height(spec, foot[side].frame, poses) for side in SIDES)
    ids = {j.name: j.choreonoid_id for j in spec.joints if j.choreonoid_id is not None}
    for note in _group_notes(spec, torso, head, arms, legs, ids) + role_notes:
        parsed.note(note)
    parsed.note(f"nominal base height {-sole_z:.6g} m: the lower sole on z = 0 in the nominal posture")
    _default_torques(parsed, poses, sole_z)
    return RobotMeta(
        name=spec.name,
        mjcf=out_xml.resolve(),
        base_link=spec.root.name,
        feet=foot,
        torso=torso,
        head=head,
        arms=arms,
        legs=legs,
        choreonoid_ids=ids,
        nominal_joints=nominal,
        nominal_base_height=float(-sole_z),
        notes=parsed.notes,
        roles=roles,
        velocity_limits={j.name: j.velocity_limit for j in spec.joints if j.velocity_limit is not None},
    )


# ---- feet and soles ---------------------------------------------------------------------------

def _foot_links(parsed: ParsedRobot, feet: tuple[str, str] | None, poses: dict[str, Pose]) -> tuple[str, str]:
    """(left, right) foot links of the spec: as given, else from the file's foot links, else detected."""
    if feet is not None:
        names = list(feet)
        if len(names) != 2:
            raise InputError(parsed.path, f"feet must name two links, left and right, got {short(names)}")
        for name in names:
            if not isinstance(name, str) or name not in parsed.frames:
                raise InputError(parsed.path, f"feet: {short(name)} is not a link of the file")
        pair = [parsed.frames[name][0] for name in names]
        _check_feet(parsed, pair)
        parsed.note(f"feet: left {pair[0]}, right {pair[1]} (as given)")
        return pair[0], pair[1]
    if len(parsed.sole_centres) == 2:
        pair, how = list(parsed.sole_centres), "the file's foot links"
    else:
        if parsed.sole_centres:
            parsed.notes.append(f"footLinks names {len(parsed.sole_centres)} links, not 2: ignored, feet detected")
        pair, how = _detect_feet(parsed, poses), "detected: the lowest links of the two lowest branches"
    _check_feet(parsed, pair)
    pair.sort(key=lambda name: -poses[name][0][1])
    dy = poses[pair[0]][0][1] - poses[pair[1]][0][1]
    if dy < HEIGHT_TIE:
        raise InputError(parsed.path, f"cannot tell left from right: feet {pair[0]} and {pair[1]} have the same y; "
                                      "give the feet (left, right)")
    parsed.note(f"feet: left {pair[0]}, right {pair[1]} ({how}; left at +y)")
    return pair[0], pair[1]


def _check_feet(parsed: ParsedRobot, pair: list[str]) -> None:
    spec = parsed.spec
    if pair[0] == pair[1] or pair[1] in ancestors(spec, pair[0]) or pair[0] in ancestors(spec, pair[1]):
        raise InputError(parsed.path, f"feet {pair[0]} and {pair[1]} must be two different legs' links")
    if spec.root.name in pair:
        raise InputError(parsed.path, f"the root link {spec.root.name} cannot be a foot")


def _detect_feet(parsed: ParsedRobot, poses: dict[str, Pose]) -> list[str]:
    """The lowest link (ties: the deepest) of each of the two branches, below the first
    branching link, that reach lowest. Heights with all joints at the nominal posture."""
    spec = parsed.spec
    kids = children(spec)
    top = spec.root.name
    while len(kids[top]) == 1:
        top = kids[top][0]
    if len(kids[top]) < 2:
        raise InputError(parsed.path, "cannot find two legs (the link tree does not branch); give the feet")
    depth = {link.name: len(ancestors(spec, link.name)) for link in spec.links}
    lows = []
    for branch in kids[top]:
        sub = subtree(kids, branch)
        z_min = min(poses[n][0][2] for n in sub)
        lows.append(max((n for n in sub if poses[n][0][2] <= z_min + HEIGHT_TIE), key=lambda n: depth[n]))
    lows.sort(key=lambda n: poses[n][0][2])
    return lows[:2]


def _off_the_toe(parsed: ParsedRobot, side: str, foot: str, legs: dict[str, list[str]], torso: list[str],
                 roles: dict[str, str]) -> str:
    """The foot link of a leg that ends in its toe joint (role ``l_toe`` / ``r_toe``): the link the toe hangs from,
    the toe joint moved from the leg to the torso group (with a note); else `foot`."""
    toe = roles.get(("l_" if side == "left" else "r_") + "toe")
    if toe is None or not legs[side] or legs[side][-1] != toe:
        return foot
    spec = parsed.spec
    toe_link = next(link for link in spec.links if link.joint is not None and link.joint.name == toe)
    legs[side].pop()
    torso.append(toe)
    parsed.note(f"{side} foot: {toe_link.parent}, the link its toe joint {toe} hangs from (the leg's inverse "
                f"kinematics ends at the ankle; the toe joint is listed under torso)")
    return toe_link.parent


def _add_sole(parsed: ParsedRobot, link_name: str, poses: dict[str, Pose]) -> Foot:
    """Put the sole-centre site on a foot link and return the foot.

    The site's axes are the world's at the nominal posture (x forward, z up). Its place: the
    file's sole centre, else the bottom centre of the lowest Box collision geometry, else the
    ForceSensor, else the link origin. A foot without a collision box gets one: `SOLE_BOX`, its
    bottom face centred on the site, where it has no collision geometry at all, else a box under
    its collision shapes (their footprint, the site at its bottom centre; meshes stop colliding). Links hanging
    from the foot (toes) with collision shapes: one box under theirs and the foot's, which all stop colliding.
    """
    spec = parsed.spec
    link = spec.link(link_name)
    r_world = poses[link_name][1]
    r_site = tidy(r_world.T)
    toes = [name for name in subtree(children(spec), link_name)[1:] if any(g.collide for g in spec.link(name).geoms)]
    if toes or not any(g.collide and g.type == "box" for g in link.geoms) and any(g.collide for g in link.geoms):
        _box_under_shapes(parsed, link_name, poses, r_site, toes)
    boxes = [_corners(g, r_world) for g in link.geoms if g.collide and g.type == "box"]
    lowest = min(boxes, key=lambda c: c[:, 2].min()) if boxes else None
    centre = parsed.sole_centres.get(link_name)
    how = "the file's sole centre"
    if centre is None and lowest is not None:
        lo, hi = lowest.min(axis=0), lowest.max(axis=0)
        centre = r_world.T @ np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
        how = "the bottom centre of its lowest collision box"
    elif centre is None and parsed.force_sensors.get(link_name):
        centre, how = parsed.force_sensors[link_name][0], "its force sensor"
    elif centre is None:
        centre, how = np.zeros(3), "the link origin"
        parsed.notes.append(f"foot link {link_name}: no sole hint (footLinks, Box collision, ForceSensor): "
                            "sole site at the link origin")
    centre = tidy(centre)
    length, width, thickness = SOLE_BOX
    sole = (-length / 2.0, length / 2.0, -width / 2.0, width / 2.0)
    if lowest is not None:
        s = r_world @ centre
        lo, hi = lowest.min(axis=0) - s, lowest.max(axis=0) - s
        sole = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    else:
        what = "no collision box" if any(g.collide for g in link.geoms) else "no collision geometry"
        link.geoms.append(Geom(
            "box", (length / 2.0, width / 2.0, thickness / 2.0), pos=tidy(centre + r_site @ [0, 0, thickness / 2.0]),
            rot=r_site, rgba=SOLE_RGBA, name=f"{link_name}_sole_box",
        ))
        parsed.notes.append(f"foot link {link_name} has {what}: added a {length:g} x {width:g} x "
                            f"{thickness:g} m sole box above its sole site")
    frame = f"{link_name}_sole"
    link.sites.append(Site(frame, centre, r_site))
    parsed.note(f"sole frame {frame} at ({', '.join(f'{v:.6g}' for v in centre)}) m in link {link_name}, from {how}; "
                f"sole x {sole[0]:.4g} to {sole[1]:.4g} m, y {sole[2]:.4g} to {sole[3]:.4g} m")
    return Foot(frame=frame, link=link_name, sole=sole)


def ankle_links(spec: RobotSpec, foot: str, tol: float = 1e-3) -> list[str]:
    """The intermediate links of a multi-axis ankle above foot link `foot`: its ancestors that share its origin
    at every joint angle (each one's child on the way down sits within `tol` [m] of its origin), nearest first."""
    out, link = [], spec.link(foot)
    while link.parent is not None and np.linalg.norm(link.pos) < tol:
        link = spec.link(link.parent)
        if link.parent is None:
            break  # the root is never an ankle
        out.append(link.name)
    return out


def _visual_ankle(parsed: ParsedRobot, foot: str) -> None:
    """Make the collision shapes of the ankle links above `foot` visual only, with a note. They hang at the sole
    (SR1's ankle-pitch cylinder: 5 mm above it), so a leg leaning 6 degrees over a flat foot would put them on the
    ground beside the sole, a contact no MPC of hmpc models (a foot's contact is its sole)."""
    names = [name for name in ankle_links(parsed.spec, foot)
             if any(g.collide for g in parsed.spec.link(name).geoms)]
    for name in names:
        for geom in parsed.spec.link(name).geoms:
            geom.collide = False
    if names:
        parsed.note(f"ankle links of {foot} ({', '.join(names)}): visual shapes only (a foot touches the ground "
                    "with its sole)")


def _box_under_shapes(parsed: ParsedRobot, link_name: str, poses: dict[str, Pose], r_site: np.ndarray,
                      toes: list[str]) -> None:
    """A sole box under the collision shapes of a foot (none of them a box) and of the links `toes` hanging from
    it, at the posture of `poses`: their footprint in the world-aligned axes, `SOLE_BOX`'s thickness (at most
    theirs), its bottom at their lowest point. The foot's collision meshes become visual only; with toes, every
    collision shape of the foot and the toes does."""
    spec = parsed.spec
    link = spec.link(link_name)
    origin, r_world = poses[link_name]
    points = np.vstack([_extent_points(spec, g) @ poses[name][1].T + (poses[name][0] - origin)
                        for name in (link_name, *toes) for g in spec.link(name).geoms if g.collide])
    lo, hi = points.min(axis=0), points.max(axis=0)
    thickness = min(SOLE_BOX[2], float(hi[2] - lo[2])) or SOLE_BOX[2]
    half = ((hi[0] - lo[0]) / 2.0, (hi[1] - lo[1]) / 2.0, thickness / 2.0)
    if min(half[:2]) <= 0.0:
        return  # a line or a point: the SOLE_BOX rule applies
    centre = r_world.T @ np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2] + thickness / 2.0])
    for name in (link_name, *toes):
        for geom in spec.link(name).geoms:
            if geom.type == "mesh" or toes:
                geom.collide = False
    link.geoms.append(Geom("box", tuple(float(h) for h in half), pos=tidy(centre), rot=r_site, rgba=SOLE_RGBA,
                           name=f"{link_name}_sole_box"))
    size = f"{2 * half[0]:.4g} x {2 * half[1]:.4g} x {thickness:.4g} m sole box"
    if toes:
        parsed.notes.append(f"foot link {link_name} has links hanging from it ({', '.join(toes)}): added a {size} "
                            "under their collision shapes and its own, which are visual only (a foot touches the "
                            "ground with its sole)")
    else:
        parsed.notes.append(f"foot link {link_name} has no Box collision geometry: added a {size} under its "
                            "collision shapes (soles are boxes)")


def _extent_points(spec: RobotSpec, geom: Geom) -> np.ndarray:
    """Points whose bounding box is that of a geom, in its link frame: box corners, the corners of
    the boxes around spheres, capsules and cylinders, mesh vertices."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    if geom.type == "mesh":
        mesh = next(m for m in spec.meshes if m.name == geom.mesh)
        local = mesh.vertices if mesh.file is None else vertices(Path(mesh.file), mesh.scale)
    elif geom.type == "box":
        local = signs * np.asarray(geom.size)
    elif geom.type == "sphere":
        local = signs * geom.size[0]
    else:  # capsule, cylinder: (r, half-length) along z
        r, h = geom.size
        local = signs * np.array([r, r, h + (r if geom.type == "capsule" else 0.0)])
    return geom.pos + local @ np.asarray(geom.rot).T


def _corners(geom: Geom, r_world: np.ndarray) -> np.ndarray:
    """The 8 corners of a box geom, relative to its link origin, in world-parallel axes."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    local = geom.pos + (signs * np.asarray(geom.size)) @ np.asarray(geom.rot).T
    return local @ r_world.T


def _default_torques(parsed: ParsedRobot, poses: dict[str, Pose], sole_z: float) -> None:
    """Give the joints of `parsed.torque_defaulted` `default_torque_limit` (the CoM height above the lower sole
    at the posture of `poses`, root at the origin), with a note."""
    if not parsed.torque_defaulted:
        return
    spec = parsed.spec
    com = sum(link.inertial.mass * (poses[link.name][0] + poses[link.name][1] @ link.inertial.com)
              for link in spec.links) / spec.mass
    limit = default_torque_limit(spec.mass, float(com[2] - sole_z))
    names = set(parsed.torque_defaulted)
    for joint in spec.joints:
        if joint.name in names:
            joint.torque_limit = limit
    which = "every joint" if len(names) == len(spec.joints) else ", ".join(parsed.torque_defaulted)
    parsed.note(f"no torque limit in the file: {which} gets {limit:g} N m (the weight, {spec.mass:.4g} kg, at a "
                f"quarter of the CoM height, {com[2] - sole_z:.3f} m)")


def _site_height(spec: RobotSpec, site: str, poses: dict[str, Pose]) -> float:
    """Height [m] of a site above the root origin, at the posture of `poses`."""
    for link in spec.links:
        for s in link.sites:
            if s.name == site:
                p, r = poses[link.name]
                return float((p + r @ s.pos)[2])
    raise KeyError(site)


def _add_stand_ins(parsed: ParsedRobot, feet: set[str]) -> None:
    """A visual capsule, from the link origin to its children's mean origin (else its CoM), on
    each link but the feet (whose sole box stands in) whose meshes did not convert and that has
    no other visual geometry."""
    spec = parsed.spec
    for name in parsed.skipped_meshes:
        link = spec.link(name)
        if name in feet or link.geoms and any(g.rgba[3] > 0.0 for g in link.geoms):
            continue
        kids = spec.children(name)
        end = np.mean([k.pos for k in kids], axis=0) if kids else np.asarray(link.inertial.com, dtype=float)
        length = float(np.linalg.norm(end))
        if length < 2.0 * STAND_IN_RADIUS:
            link.geoms.append(Geom("sphere", (STAND_IN_RADIUS,), pos=tidy(end), collide=False, rgba=STAND_IN_RGBA,
                                   name=f"{name}_stand_in"))
        else:
            z = end / length
            x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
            x /= np.linalg.norm(x)
            rot = np.column_stack([x, np.cross(z, x), z])
            link.geoms.append(Geom("capsule", (STAND_IN_RADIUS, length / 2.0), pos=tidy(end / 2.0), rot=tidy(rot),
                                   collide=False, rgba=STAND_IN_RGBA, name=f"{name}_stand_in"))
        parsed.note(f"link {name}: a visual {link.geoms[-1].type} stands in for its meshes that did not convert")


# ---- groups and posture ---------------------------------------------------------------------

def _limb_groups(
    spec: RobotSpec, left: str, right: str, poses: dict[str, Pose], notes: list[str]
) -> tuple[list[str], list[str], dict[str, list[str]], dict[str, list[str]]]:
    """(torso, head, arms, legs) joint names. Legs: the joints from the feet's common ancestor
    (excluded) down to each foot. Other limbs: the run of joints from each other leaf up to
    the nearest branching ancestor; the highest-ending is the head when there are 3 or more,
    the others are arms by the sign of y of their end. Torso: every other joint."""
    joint_of = {link.name: link.joint.name for link in spec.links if link.joint is not None}
    kids = children(spec)
    common = next(a for a in ancestors(spec, left) if a in ancestors(spec, right))
    leg_links = {side: path_below(spec, foot, common) for side, foot in zip(SIDES, (left, right))}
    on_legs = set(leg_links["left"]) | set(leg_links["right"])
    chains = []
    for link in spec.links:
        if kids[link.name] or link.name in on_legs or link.parent is None:
            continue
        chain = [link.name]
        while (parent := spec.link(chain[-1]).parent) is not None and parent in joint_of \
                and len(kids[parent]) == 1:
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


def _group_notes(spec: RobotSpec, torso: list[str], head: list[str], arms: dict[str, list[str]],
                 legs: dict[str, list[str]], ids: dict[str, int]) -> list[str]:
    """One note per inferred group, and the Choreonoid ids."""
    def listed(joints: list[str]) -> str:
        return f"{len(joints)} joints ({', '.join(joints)})" if joints else "none"

    notes = [f"{side} leg from the base {spec.root.name}: {listed(legs[side])}" for side in SIDES]
    notes += [f"{side} arm: {listed(arms[side])}" for side in SIDES]
    notes += [f"torso: {listed(torso)}", f"head: {listed(head)}"]
    missing = [j.name for j in spec.joints if j.name not in ids]
    if not ids:
        notes.append("Choreonoid joint ids for .pseq import: the file gives none (.pseq files, which key joints "
                     "by id, cannot drive this robot)")
    else:
        notes.append(f"Choreonoid joint ids for .pseq import: {len(ids)} of {len(spec.joints)} joints"
                     + (f" (none for {', '.join(missing)})" if missing else ""))
    return notes


def _nominal_angles(spec: RobotSpec, initial: dict[str, float], notes: list[str], bent: bool) -> dict[str, float]:
    """The file's initial angle of each joint, else 0 rad, clamped into its range (`bent`: the knees
    will be bent after)."""
    out = {}
    for joint in spec.joints:
        q0 = initial.get(joint.name, 0.0)
        q = q0 if joint.range is None else float(np.clip(q0, *joint.range))
        if q != q0:
            notes.append(f"joint {joint.name}: {q0:.6g} is outside its range, nominal angle {q:.6g} rad")
        out[joint.name] = q
    what = f"the file's initial angles of {', '.join(initial)}, 0 rad for the other joints" if initial else \
        "every joint at 0 rad"
    notes.append(f"nominal posture: {what}, clamped into the joint ranges"
                 + ("" if bent else " (knees unbent: knee_bend, --knee-bend DEG, bends them)"))
    return out


def _bend_knees(parsed: ParsedRobot, nominal: dict[str, float], roles: dict[str, str], bend: float) -> dict[str, float]:
    """The nominal posture with each knee bent by |bend| [rad] (the way that moves the ankle back),
    the hip and ankle pitch solved (Newton) so that the sole keeps its rotation and the ankle stays
    above its unbent place. A leg that lacks one of the three roles, or whose solution leaves a
    joint range, keeps its posture (noted)."""
    spec = parsed.spec
    out = dict(nominal)
    link_of = {link.joint.name: link.name for link in spec.links if link.joint is not None}
    for side, prefix in zip(SIDES, ("l_", "r_")):
        names = [roles.get(prefix + role) for role in ("hip_pitch", "knee", "ankle_pitch")]
        if None in names:
            parsed.note(f"knees not bent on the {side} leg: it has no hip pitch, knee and ankle pitch roles")
            continue
        hip, knee, ankle = names
        leg = _SagittalLeg(spec, out, link_of[ankle])
        knee_angle = leg.bent_knee(knee, abs(bend))
        solved = None if knee_angle is None else leg.solve(hip, knee, ankle, knee_angle)
        bad = [n for n in names if solved is not None and not _in_range(spec, n, solved[n])]
        if solved is None or bad:
            why = "no bend within the knee's range" if knee_angle is None else \
                "no solution" if solved is None else f"{', '.join(bad)} would leave its range"
            parsed.note(f"knees not bent on the {side} leg: {why}")
            continue
        out.update(solved)
        parsed.note(f"nominal posture: {side} knee {knee} bent to {solved[knee]:.6g} rad, hip pitch {hip} "
                    f"{solved[hip]:.6g} rad, ankle pitch {ankle} {solved[ankle]:.6g} rad (sole flat, ankle above "
                    "its unbent place)")
    return out


class _SagittalLeg:
    """Forward kinematics of the ankle link (base frame) as hip pitch, knee and ankle pitch vary."""

    def __init__(self, spec: RobotSpec, angles: dict[str, float], ankle_link: str):
        self.spec, self.angles, self.ankle_link = spec, dict(angles), ankle_link
        self.p0, self.r0 = link_poses(spec, angles)[ankle_link]

    def pose(self, change: dict[str, float]) -> Pose:
        return link_poses(self.spec, {**self.angles, **change})[self.ankle_link]

    def bent_knee(self, knee: str, bend: float) -> float | None:
        """The knee angle, `bend` away from the current one, that moves the ankle back (-x), if in range."""
        q = self.angles[knee]
        candidates = [q + s * bend for s in (1.0, -1.0) if _in_range(self.spec, knee, q + s * bend)]
        return min(candidates, key=lambda c: self.pose({knee: c})[0][0], default=None)

    def solve(self, hip: str, knee: str, ankle: str, knee_angle: float) -> dict[str, float] | None:
        """Hip and ankle pitch with the knee at `knee_angle`: the ankle's x and its rotation about y
        as unbent (Newton, finite-difference Jacobian)."""
        x = np.array([self.angles[hip], self.angles[ankle]])

        def residual(v: np.ndarray) -> np.ndarray:
            p, r = self.pose({hip: v[0], knee: knee_angle, ankle: v[1]})
            return np.array([p[0] - self.p0[0], (self.r0.T @ r)[0, 2]])

        for _ in range(30):
            f = residual(x)
            if np.max(np.abs(f)) < 1e-13:
                return {hip: float(x[0]), knee: float(knee_angle), ankle: float(x[1])}
            h = 1e-7
            jac = np.column_stack([(residual(x + h * e) - f) / h for e in np.eye(2)])
            if abs(np.linalg.det(jac)) < 1e-12:
                return None
            x = x - np.linalg.solve(jac, f)
        return None


def _in_range(spec: RobotSpec, joint: str, q: float) -> bool:
    rng = next(j.range for j in spec.joints if j.name == joint)
    return rng is None or rng[0] <= q <= rng[1]


# ---- the tree -----------------------------------------------------------------------------------

def children(spec: RobotSpec) -> dict[str, list[str]]:
    """The child links of every link."""
    out: dict[str, list[str]] = {link.name: [] for link in spec.links}
    for link in spec.links:
        if link.parent is not None:
            out[link.parent].append(link.name)
    return out


def ancestors(spec: RobotSpec, name: str) -> list[str]:
    """The links above `name`, nearest first."""
    parent = {link.name: link.parent for link in spec.links}
    out = []
    while (name := parent[name]) is not None:
        out.append(name)
    return out


def path_below(spec: RobotSpec, name: str, top: str) -> list[str]:
    """The links from just below `top` down to `name`."""
    path = [name]
    for ancestor in ancestors(spec, name):
        if ancestor == top:
            break
        path.append(ancestor)
    return path[::-1]


def subtree(kids: dict[str, list[str]], name: str) -> list[str]:
    """`name` and every link below it."""
    out, stack = [], [name]
    while stack:
        out.append(stack.pop())
        stack.extend(kids[out[-1]])
    return out
