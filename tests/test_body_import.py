"""The Choreonoid body importer: the shared sample robot, a synthetic robot, bad inputs."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from mesh_files import box_obj, box_stl

from hmpc.errors import InputError
from hmpc.robot.body_import import import_body
from hmpc.robot.meta import RobotMeta
from hmpc.robot.model import Robot

CHOREONOID = Path(__file__).resolve().parents[2] / "shared" / "reference" / "choreonoid"
DEG = np.pi / 180.0


def imported_reference(tmp_path_factory, relative: str, **options):
    """A body file of ../shared/reference/choreonoid imported into a temporary folder, and its Robot
    (skipped where the file is absent)."""
    body = CHOREONOID / relative
    if not body.is_file():
        pytest.skip(f"reference file {body} is absent")
    res = import_body(body, tmp_path_factory.mktemp(body.stem) / f"{body.stem}.xml", **options)
    return res, Robot.load(res.out)


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    return imported_reference(tmp_path_factory, "sample_robot1.body")


def test_sample_robot_figures(sample):
    res, robot = sample
    # figures read off sample_robot1.body by hand
    assert res.n_dof == 32 and robot.n_dof == 32  # 32 revolute joints, the root is free
    assert res.mass == pytest.approx(57.32, abs=1e-9)  # 4.2 + 0.6 + 18.8 + 0.1 + 1.4 + 2 * 7.9 + 2 * 8.21
    assert robot.mass == pytest.approx(57.32, abs=1e-9)
    pm = robot.pin_model
    assert pm.inertias[pm.getJointId("CHEST_P")].mass == pytest.approx(18.8, abs=1e-12)
    assert pm.inertias[pm.getJointId("R_KNEE_P")].mass == pytest.approx(3.1, abs=1e-12)
    ids = robot.meta.choreonoid_ids
    assert (ids["L_CROTCH_Y"], ids["CHEST_Y"], ids["R_CROTCH_Y"], ids["HEAD_P"], ids["R_HAND"]) == (0, 6, 8, 15, 31)
    lo, hi = robot.joint_limits
    i = robot.index["R_CROTCH_P"]
    assert (lo[i], hi[i]) == pytest.approx((-110 * DEG, 35 * DEG), abs=1e-9)  # joint_range: [-110, 35] (degree)
    assert robot.mj_model.dof_armature[robot.mj_dof_index[i]] == pytest.approx(0.1)  # joint_axis_inertia
    # an arm: 1.9 + 0.3 + 2.4 + 0.2 + 1.4 + 0.06 + 1.6 + 0.04; a leg: 0.7 + 0.05 + 3.0 + 3.1 + 0.06 + 1.3
    assert robot.limb_mass == pytest.approx({"left_arm": 7.9, "right_arm": 7.9, "left_leg": 8.21,
                                             "right_leg": 8.21}, abs=1e-9)


def test_sample_robot_groups_feet_and_notes(sample):
    res, robot = sample
    meta = robot.meta
    assert (meta.feet["left"].link, meta.feet["right"].link) == ("L_ANKLE_P", "R_ANKLE_P")
    assert meta.legs["left"] == ["L_CROTCH_Y", "L_CROTCH_R", "L_CROTCH_P", "L_KNEE_P", "L_ANKLE_R", "L_ANKLE_P"]
    assert meta.arms["right"][0] == "R_SHOULDER_P" and meta.arms["right"][-1] == "R_HAND"
    assert meta.head == ["HEAD_Y", "HEAD_P"] and meta.torso == ["CHEST_Y", "CHEST_P"]
    # footLinks sole_center [0, 0, -0.104] under the ankle; the ankle is 0.055 + 0.36 + 0.36 below the waist
    assert meta.nominal_base_height == pytest.approx(0.879, abs=1e-12)
    assert meta.feet["left"].sole == pytest.approx((-0.125, 0.125, -0.05, 0.05))  # the added sole box
    for side in ("left", "right"):
        link = meta.feet[side].link
        assert f"skipped mesh resource R_ANKLE_P_LINK_SIMPLE_FRIENDS.wrl on link {link}" in res.notes
        assert any(n.startswith(f"foot link {link} has no collision geometry") for n in res.notes)
    # standing in the nominal state, the sole boxes rest on z = 0
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    d.qpos[:], _ = robot.to_mujoco(robot.nominal_state())
    mujoco.mj_forward(m, d)
    for side in ("L", "R"):
        g = m.geom(f"{side}_ANKLE_P_sole_box")
        assert d.geom_xpos[g.id][2] - g.size[2] == pytest.approx(0.0, abs=1e-12)


SYNTHETIC = """\
format: ChoreonoidBody
format_version: 2.0
angle_unit: radian
name: tripod
root_link: base
shared:
  grey: &grey {diffuse_color: [0.4, 0.4, 0.4]}
  small: &small [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
links:
  - name: base
    joint_type: free
    translation: [0, 0, 0.8]
    mass: 5.0
    center_of_mass: [0, 0, 0.05]
    inertia: [0.05, 0, 0, 0, 0.04, 0, 0, 0, 0.03]
    elements:
      type: Shape
      geometry: {type: Box, size: [0.2, 0.3, 0.1]}
      appearance: {material: *grey}
  - {name: lhip, parent: base, translation: [0, 0.1, -0.05], joint_type: revolute, joint_axis: Z,
     joint_id: 0, joint_range: [-1.0, 1.0], mass: 1.0, inertia: *small}
  - {name: lknee, parent: lhip, translation: [0, 0, -0.3], joint_type: revolute, joint_axis: [0, 2, 0],
     joint_id: 1, joint_range: unlimited, mass: 1.0, inertia: *small}
  - name: lsole
    parent: lknee
    translation: [0, 0, -0.3]
    joint_type: revolute
    joint_axis: Y
    joint_id: 2
    mass: 0.5
    inertia: *small
    elements:
      - type: Collision
        elements:
          type: Transform
          translation: [0.03, 0, 0]
          elements:
            - {type: Shape, translation: [0, 0, -0.05], geometry: &plate {type: Box, size: [0.2, 0.08, 0.02]}}
      - {type: Visual, elements: {Shape: {translation: [0.03, 0, -0.05], geometry: *plate}}}
  - {name: rhip, parent: base, translation: [0, -0.1, -0.05], joint_type: revolute, joint_axis: Z,
     joint_id: 3, mass: 1.0, inertia: *small}
  - {name: rknee, parent: rhip, translation: [0, 0, -0.3], joint_type: revolute, joint_axis: -Y,
     joint_id: 4, mass: 1.0, inertia: *small}
  - name: rsole
    parent: rknee
    translation: [0, 0, -0.3]
    joint_type: revolute
    joint_axis: Y
    joint_id: 5
    mass: 0.5
    inertia: *small
    elements:
      - {type: Resource, uri: "foot.wrl"}
      - {type: ForceSensor, name: rfs, translation: [0, 0, -0.06]}
  - name: payload
    parent: base
    translation: [-0.1, 0, 0.1]
    rotation: [0, 0, 1, 1.5707963267948966]
    joint_type: fixed
    mass: 2.0
    center_of_mass: [0.05, 0, 0]
    inertia: [0.02, 0, 0, 0, 0.03, 0, 0, 0, 0.04]
  - {name: shoulder, parent: payload, translation: [0.2, 0, 0.1], joint_type: revolute, joint_axis: Y,
     joint_id: 6, mass: 0.8, inertia: *small}
  - name: forearm
    parent: shoulder
    translation: [0, 0, -0.25]
    joint_type: revolute
    joint_axis: [1, 0, 0]
    joint_id: 7
    mass: 0.6
    center_of_mass: [0, 0, -0.1]
    inertia: *small
    elements:
      - type: Shape
        translation: [0, 0, -0.1]
        rotation: [0, 0, 1, 0.5]
        geometry: {type: Capsule, radius: 0.03, height: 0.2}
        appearance: {material: *grey}
"""


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synthetic")
    body = folder / "tripod.body"
    body.write_text(SYNTHETIC)
    res = import_body(body, folder / "tripod.xml")
    return res, Robot.load(res.out)


def test_synthetic_robot_structure(synthetic):
    res, robot = synthetic
    meta = robot.meta
    assert res.n_dof == robot.n_dof == 8  # 9 links but one fixed
    assert robot.joint_names == ["lhip", "lknee", "lsole", "rhip", "rknee", "rsole", "shoulder", "forearm"]
    assert (meta.feet["left"].link, meta.feet["right"].link) == ("lsole", "rsole")
    assert meta.legs == {"left": ["lhip", "lknee", "lsole"], "right": ["rhip", "rknee", "rsole"]}
    assert meta.arms == {"left": ["shoulder", "forearm"], "right": []}  # shoulder at y = +0.2
    assert meta.head == [] and meta.torso == []
    assert meta.choreonoid_ids["forearm"] == 7
    m = robot.mj_model
    assert m.jnt_range[m.joint("lhip").id] == pytest.approx([-1.0, 1.0])  # radian file
    assert not m.jnt_limited[m.joint("lknee").id]  # unlimited
    assert m.jnt_axis[m.joint("lknee").id] == pytest.approx([0, 1, 0])  # [0, 2, 0] normalized
    assert m.jnt_axis[m.joint("rknee").id] == pytest.approx([0, -1, 0])  # -Y
    # left sole: bottom centre of the plate (x 0.03, z -0.05 - 0.01); right: the ForceSensor, with an added box
    assert meta.feet["left"].sole == pytest.approx((-0.1, 0.1, -0.04, 0.04))
    assert m.site_pos[m.site("lsole_sole").id] == pytest.approx([0.03, 0, -0.06])
    assert m.site_pos[m.site("rsole_sole").id] == pytest.approx([0, 0, -0.06])
    assert meta.nominal_base_height == pytest.approx(0.05 + 0.3 + 0.3 + 0.06)
    assert "skipped mesh resource foot.wrl on link rsole" in res.notes
    assert "merged fixed link payload into link base" in res.notes
    assert m.geom_rgba[m.geom("rsole_sole_box").id][3] == 1.0
    # the YAML-aliased colour reached both shapes that use it
    assert sum(np.allclose(c, [0.4, 0.4, 0.4, 1.0]) for c in m.geom_rgba) == 2


def test_synthetic_robot_merged_mass_and_com(synthetic):
    res, robot = synthetic
    pm = robot.pin_model
    assert res.mass == robot.mass == pytest.approx(13.4, abs=1e-12)  # 5 + 2 * (1 + 1 + 0.5) + 2 + 0.8 + 0.6
    assert pm.inertias[1].mass == pytest.approx(7.0, abs=1e-12)  # base 5 kg + the fixed payload 2 kg
    # link origins at q = 0 with the base at the origin; the payload frame is turned 90 deg about z
    # so its CoM [0.05, 0, 0] sits at (-0.1, 0.05, 0.1), the shoulder at (-0.1, 0, 0.1) + Rz(90) (0.2, 0, 0.1)
    weighted = (
        5.0 * np.array([0, 0, 0.05])
        + 1.0 * np.array([0, 0.1, -0.05]) + 1.0 * np.array([0, 0.1, -0.35]) + 0.5 * np.array([0, 0.1, -0.65])
        + 1.0 * np.array([0, -0.1, -0.05]) + 1.0 * np.array([0, -0.1, -0.35]) + 0.5 * np.array([0, -0.1, -0.65])
        + 2.0 * np.array([-0.1, 0.05, 0.1])
        + 0.8 * np.array([-0.1, 0.2, 0.2])
        + 0.6 * np.array([-0.1, 0.2, -0.15])
    )
    data = pm.createData()
    com = pin.centerOfMass(pm, data, pin.neutral(pm))
    assert com == pytest.approx(weighted / 13.4, abs=1e-12)


def test_synthetic_capsule_follows_the_choreonoid_y_axis(synthetic):
    _, robot = synthetic
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    mujoco.mj_forward(m, d)  # qpos0: base at the origin, joints 0
    capsules = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    assert len(capsules) == 1
    g = capsules[0]
    # forearm frame = payload's, turned pi/2 about z; the shape turns 0.5 rad more: its y axis is the capsule axis
    a = np.pi / 2 + 0.5
    assert d.geom_xmat[g].reshape(3, 3)[:, 2] == pytest.approx([-np.sin(a), np.cos(a), 0.0], abs=1e-12)
    assert m.geom_size[g][:2] == pytest.approx([0.03, 0.1])


def test_feet_argument_and_metadata_round_trip(tmp_path):
    body = tmp_path / "tripod.body"
    body.write_text(SYNTHETIC)
    res = import_body(body, tmp_path / "t.xml", feet=("rsole", "lsole"))  # deliberately swapped
    meta = RobotMeta.load(res.meta_path)
    assert (meta.feet["left"].link, meta.feet["right"].link) == ("rsole", "lsole")
    assert meta.mjcf == (tmp_path / "t.xml").resolve()
    with pytest.raises(InputError, match="feet: 'nowhere' is not a link"):
        import_body(body, tmp_path / "t.xml", feet=("nowhere", "lsole"))


MINI = """\
format: ChoreonoidBody
format_version: 2.0
root_link: base
links:
  - name: base
    mass: 2.0
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
  - name: thigh
    parent: base
    rotation: [0, 0, 1, 90]
    joint_type: revolute
    joint_axis: Y
    mass: 1.0
    inertia: [0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.02]
"""
CYCLE = "\n  - {name: a, parent: b, joint_type: fixed}\n  - {name: b, parent: a, joint_type: fixed}\n"


@pytest.mark.parametrize("content, fragments", [
    (MINI.replace("links:", "links: [\n"), ("YAML syntax error", "line")),
    (MINI.replace("    mass: 1.0\n", ""), ("link thigh", "mass is missing")),
    (MINI.replace("mass: 1.0", "mass: -1.0"), ("link thigh", "mass must be positive")),
    (MINI.replace("joint_type: revolute", "joint_type: spherical"), ("link thigh", "unknown joint_type")),
    (MINI.replace("joint_type: revolute", "joint_type: prismatic"), ("link thigh", "revolute joints only")),
    (MINI.replace("[0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.02]", "[0.02, 0, 0, 0, -0.02, 0, 0, 0, 0.02]"),
     ("link thigh", "not positive definite")),
    (MINI.replace("[0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.02]", "[0.02, 0, 0, 0, 0.02, 0, 0, 0]"),
     ("link thigh", "inertia", "9 numbers")),
    (MINI.replace("[0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.02]", "[0.02, 0.01, 0, 0, 0.02, 0, 0, 0, 0.02]"),
     ("link thigh", "not symmetric")),
    (MINI.replace("[0, 0, 1, 90]", "[1, 0, 0, 0, 2, 0, 0, 0, 1]"), ("link thigh", "not a rotation")),
    (MINI.replace("parent: base", "parent: pelvis"), ("link thigh", "unknown parent pelvis")),
    (MINI + CYCLE, ("cycle", "a -> b -> a")),
    (MINI.replace("ChoreonoidBody", "OpenHRP"), ("format", "ChoreonoidBody")),
    (MINI.replace("root_link: base\n", "").replace("- name: base", "- nam: base"), ("root_link is missing",)),
    (MINI.split("links:")[0], ("no links",)),
    ("", ("empty file",)),
    (bytes(range(256)) * 4, ("binary file",)),
    ("- just\n- a list\n", ("not a Choreonoid body file",)),
])
def test_bad_input(tmp_path, content, fragments):
    body = tmp_path / "bad.body"
    if isinstance(content, bytes):
        body.write_bytes(content)
    else:
        body.write_text(content)
    with pytest.raises(InputError) as info:
        import_body(body, tmp_path / "out.xml")
    text = str(info.value)
    assert text.startswith(str(body)) and "\n" not in text
    for fragment in fragments:
        assert fragment in text
    assert not (tmp_path / "out.xml").exists()


def test_missing_file_and_bad_output(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        import_body(tmp_path / "absent.body", tmp_path / "out.xml")
    body = tmp_path / "mini.body"
    body.write_text(MINI)
    with pytest.raises(InputError, match=r"\.xml"):
        import_body(body, tmp_path / "out.mjcf")


# ---------------------------------------------------------------- what Choreonoid takes: format 1.0, defaults

LEGACY = """\
format: ChoreonoidBody
formatVersion: 1.0
angleUnit: degree
name: legacy
links:
  - name: base
    jointType: free
    mass: 3.0
    inertia: [0.03, 0.001, 0, 0.04, 0, 0.05]
  - name: yaw
    parent: base
    translation: [0, 0, 0.1]
    rotation: [0, 0, 1, 90]
    jointType: revolute
    jointId: 0
    jointRange: [-45, 30]
    jointAngle: 10
    maxJointVelocity: 180
    rotorInertia: 0.01
    gearRatio: 10
    mass: 1.0
    centerOfMass: [0, 0, 0.05]
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
  - name: pitch
    parent: yaw
    translation: [0.2, 0, 0]
    jointType: revolute
    jointAxis: -Y
    jointId: 1
    jointRange: 60
    jointDisplacement: 0.5
    jointAngle: 20
    jointVelocityRange: [-90, 120]
    mass: 0.5
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
"""


def test_format_1_degrees_and_stated_defaults(tmp_path):
    from hmpc.robot.body_import import read_body

    body = tmp_path / "legacy.body"
    body.write_text(LEGACY)
    parsed = read_body(body)
    spec, notes = parsed.spec, parsed.notes
    assert "no root_link: the first link, base, is the root (as in Choreonoid)" in notes
    assert "revolute joints without joint_axis turn about z (Choreonoid's default): yaw" in notes
    assert "joints without joint_axis_inertia or rotor_inertia get armature 0 kg m^2: pitch" in notes
    yaw, pitch = spec.joints
    assert yaw.axis == pytest.approx([0, 0, 1]) and pitch.axis == pytest.approx([0, -1, 0])
    assert yaw.range == pytest.approx((-45 * DEG, 30 * DEG), abs=1e-15)  # jointRange in degrees
    assert pitch.range == pytest.approx((-60 * DEG, 60 * DEG), abs=1e-15)  # a scalar r is [-r, r]
    assert yaw.armature == pytest.approx(10 ** 2 * 0.01, abs=1e-15)  # gear ratio^2 x rotor inertia
    assert yaw.velocity_limit == pytest.approx(np.pi, abs=1e-15)  # 180 deg/s
    assert pitch.velocity_limit == pytest.approx(90 * DEG, abs=1e-15)  # the smaller bound of [-90, 120] deg/s
    # initial angles: jointAngle in degrees, jointDisplacement in radians and first
    assert parsed.initial_angles == pytest.approx({"yaw": 10 * DEG, "pitch": 0.5}, abs=1e-15)
    assert (yaw.choreonoid_id, pitch.choreonoid_id) == (0, 1)
    # the 6-number inertia is the upper triangle xx, xy, xz, yy, yz, zz
    assert spec.root.inertial.inertia == pytest.approx(np.array([[0.03, 0.001, 0], [0.001, 0.04, 0],
                                                                 [0, 0, 0.05]]), abs=1e-15)
    # rotation: 90 degrees about z, so the pitch link sits at (0, 0.2, 0.1) with the yaw joint at 0
    m = mujoco.MjModel.from_xml_string(spec.to_mjcf())
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.xpos[m.body("pitch").id] == pytest.approx([0, 0.2, 0.1], abs=1e-12)
    assert m.dof_armature[m.joint("yaw").dofadr[0]] == pytest.approx(1.0)


HEADER = """\
format: ChoreonoidBody
format_version: 2.0
angle_unit: degree
root_link: base
links:
  - name: base
"""  # a format 2.0 file up to its root link
MATERIALS = HEADER + """\
    mass: 1.0
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
    elements:
      - {type: Shape, geometry: {type: Sphere, radius: 0.01}, appearance: {material: {diffuse: [1, 0, 0]}}}
      - {type: Shape, geometry: {type: Sphere, radius: 0.02},
         appearance: {material: {diffuseColor: [0, 1, 0], transparency: 0.25}}}
      - {type: Shape, geometry: {type: Sphere, radius: 0.03}, appearance: {material: {shininess: 0.5}}}
      - {type: Shape, geometry: {type: Sphere, radius: 0.04}, appearance: {}}
      - {type: Shape, geometry: {type: Sphere, radius: 0.05}}
"""


def test_materials_with_and_without_colours(tmp_path):
    from hmpc.robot.body_import import read_body

    body = tmp_path / "materials.body"
    body.write_text(MATERIALS)
    m = mujoco.MjModel.from_xml_string(read_body(body).spec.to_mjcf())
    by_radius = {round(float(m.geom_size[g][0]), 3): tuple(m.geom_rgba[g]) for g in range(m.ngeom)}
    grey = (0.7, 0.7, 0.75, 1.0)  # the importer's default colour
    assert by_radius == {0.01: pytest.approx((1, 0, 0, 1)), 0.02: pytest.approx((0, 1, 0, 0.75)),
                         0.03: pytest.approx(grey), 0.04: pytest.approx(grey), 0.05: pytest.approx(grey)}


MESHES = HEADER + """\
    mass: 5.0
    inertia: [0.05, 0, 0, 0, 0.05, 0, 0, 0, 0.05]
    elements:
      - {type: Visual, elements: {type: Resource, uri: cube.obj}}
      - {type: Transform, translation: [0, 0, 0.3], scale: [2, 2, 2], elements: {type: Resource, uri: cube.obj}}
      - {type: Collision, elements: {type: Shape, geometry: {type: Box, size: [0.2, 0.2, 0.2]}}}
      - type: Camera
        name: eye
        translation: [0.1, 0, 0.1]
        elements: {type: Shape, geometry: {type: Sphere, radius: 0.02}}
      - {type: AccelerationSensor, name: acc}
      - type: Shape
        translation: [0, 0, 0.5]
        rotation: [0, 0, 1, 90]
        geometry: {type: IndexedFaceSet, vertices: [0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0, 0, 0.1],
                   faces: [0, 2, 1, -1, 0, 1, 3, -1, 0, 3, 2, -1, 1, 2, 3, -1]}
  - name: lfoot
    parent: base
    translation: [0, 0.1, -0.5]
    joint_type: revolute
    joint_axis: Y
    mass: 1.0
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
    elements: {type: Collision, elements: {type: Resource, uri: foot.stl}}
  - name: rfoot
    parent: base
    translation: [0, -0.1, -0.5]
    joint_type: revolute
    joint_axis: Y
    mass: 1.0
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
    elements: {type: Resource, uri: missing.stl}
  - name: arm
    parent: base
    translation: [0, 0.2, 0.2]
    joint_type: revolute
    joint_axis: X
    mass: 1.0
    center_of_mass: [0, 0, -0.2]
    inertia: [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
    elements: {type: Resource, uri: arm.wrl}
"""


@pytest.fixture(scope="module")
def with_meshes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    box_obj(folder / "cube.obj", (-0.04, -0.03, -0.02), (0.06, 0.03, 0.02))
    box_stl(folder / "foot.stl", (-0.07, -0.05, -0.05), (0.13, 0.05, -0.03))
    (folder / "arm.wrl").write_text("#VRML V2.0 utf8\nShape { geometry Box { size 0.1 0.1 0.1 } }\n")
    body = folder / "meshes.body"
    body.write_text(MESHES)
    (folder / "out").mkdir()
    res = import_body(body, folder / "out" / "meshes.xml")  # the MJCF one folder below the meshes
    return res, Robot.load(res.out)


def _world_vertices(m, d, geom: int) -> np.ndarray:
    mesh = m.geom_dataid[geom]
    v = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
    return d.geom_xpos[geom] + v @ d.geom_xmat[geom].reshape(3, 3).T


def test_mesh_files_become_mjcf_meshes(with_meshes):
    res, robot = with_meshes
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    mujoco.mj_forward(m, d)  # the base at the origin, joints at 0
    meshes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    boxes = {}
    for g in meshes:
        v = _world_vertices(m, d, g)
        boxes[m.body(m.geom_bodyid[g]).name, m.geom_contype[g]] = boxes.get((m.body(m.geom_bodyid[g]).name,
                                                                            m.geom_contype[g]), []) + [v]
    base_visual = sorted(boxes["base", 0] + boxes["base", 1], key=lambda v: v[:, 2].max())
    assert len(boxes["base", 0]) == 1 and len(base_visual) == 3  # the Visual cube; the scaled cube and face set collide
    cube, scaled, face_set = base_visual
    assert cube.min(axis=0) == pytest.approx([-0.04, -0.03, -0.02], abs=1e-6)  # MuJoCo keeps vertices in float32
    assert cube.max(axis=0) == pytest.approx([0.06, 0.03, 0.02], abs=1e-6)
    assert scaled.min(axis=0) == pytest.approx([-0.08, -0.06, 0.26], abs=1e-6)  # x2 about the Transform's origin
    assert scaled.max(axis=0) == pytest.approx([0.12, 0.06, 0.34], abs=1e-6)
    # the tetrahedron turned 90 degrees about z: (0.1, 0, 0) -> (0, 0.1, 0), (0, 0.1, 0) -> (-0.1, 0, 0)
    assert sorted(map(tuple, np.round(face_set, 6))) == sorted([(0, 0, 0.5), (0, 0.1, 0.5), (-0.1, 0, 0.5),
                                                                (0, 0, 0.6)])
    meta = robot.meta
    # the foot's collision mesh: the sole is a box under it, the mesh stops colliding
    assert ("lfoot", 1) not in boxes and len(boxes["lfoot", 0]) == 1
    sole = m.geom("lfoot_sole_box")
    assert m.geom_size[sole.id] == pytest.approx([0.1, 0.05, 0.01])  # 0.2 x 0.1, thickness min(0.03, 0.02)
    assert m.site_pos[m.site("lfoot_sole").id] == pytest.approx([0.03, 0, -0.05])  # the mesh's bottom centre
    assert meta.feet["left"].sole == pytest.approx((-0.1, 0.1, -0.05, 0.05))
    assert any(n.startswith("foot link lfoot has no Box collision geometry: added a 0.2 x 0.1 x 0.02 m sole box")
               for n in res.notes)
    # a missing mesh: a note; the foot gets the sole box
    assert "skipped mesh resource missing.stl on link rfoot" in res.notes
    assert any(n.startswith("mesh file missing.stl not found") for n in res.notes)
    assert m.geom_size[m.geom("rfoot_sole_box").id] == pytest.approx([0.125, 0.05, 0.015])
    # VRML is not read: a note and a visual stand-in from the link origin to its CoM
    assert "skipped mesh resource arm.wrl on link arm" in res.notes
    assert any("arm.wrl: .wrl meshes are not read" in n for n in res.notes)
    stand_in = m.geom("arm_stand_in")
    assert m.geom_type[stand_in.id] == mujoco.mjtGeom.mjGEOM_CAPSULE and m.geom_contype[stand_in.id] == 0
    assert m.geom_size[stand_in.id][1] == pytest.approx(0.1)  # half of the 0.2 m to the CoM
    assert d.geom_xpos[stand_in.id] == pytest.approx([0, 0.2, 0.1])
    # devices are ignored with a note, the shapes under them kept
    assert ("sensors and devices are ignored (the shapes under them are kept): Camera eye (link base), "
            "AccelerationSensor acc (link base)") in res.notes
    spheres = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
    assert len(spheres) == 1 and d.geom_xpos[spheres[0]] == pytest.approx([0.1, 0, 0.1])
    # the MJCF names the mesh files relative to itself
    text = res.out.read_text()
    assert 'file="../cube.obj"' in text and 'scale="2 2 2"' in text


# ---------------------------------------------------------------- joint roles

def test_roles_of_humanoid32_are_its_joint_names():
    """Inferred from humanoid32's tree and axes alone, every joint's role is its own name (which
    was chosen as a role): an independent check of the inference on 32 joints."""
    from hmpc.robot.roles import infer_roles
    from robots.humanoid32 import build

    spec, meta = build()
    roles, _ = infer_roles(spec, meta.torso, meta.head, meta.arms, meta.legs)
    assert roles == {j.name: j.name for j in spec.joints}


def _joint_geometry(robot: Robot) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Origin [m] and axis (world) of every joint at the zero posture, the base at the origin, by pinocchio."""
    m = robot.pin_model
    d = m.createData()
    q = pin.neutral(m)
    pin.computeJointJacobians(m, d, q)
    return {m.names[j]: (d.oMi[j].translation.copy(), pin.getJointJacobian(m, d, j, pin.WORLD)[3:, m.joints[j].idx_v])
            for j in range(2, m.njoints)}


def test_roles_of_the_sample_robot_follow_humanoid32(sample):
    """humanoid32 takes its layout from the sample robot: the sample's joint of each role turns about
    the axis of humanoid32's joint of that name and sits within 5 cm of it (humanoid32 moved the
    elbows by 2 cm and the hands by 4 cm). The sample names its wrist roll WRIST_P."""
    res, robot = sample
    humanoid = Robot.load()
    assert set(robot.meta.roles) == set(humanoid.joint_names)
    ours, theirs = _joint_geometry(robot), _joint_geometry(humanoid)
    for role, joint in robot.meta.roles.items():
        assert ours[joint][1] == pytest.approx(theirs[role][1], abs=1e-12), role
        assert np.linalg.norm(ours[joint][0] - theirs[role][0]) < 0.05, role
    assert robot.meta.roles["l_wrist_roll"] == "L_WRIST_P" and robot.meta.roles["neck_pitch"] == "HEAD_P"


def test_role_vocabulary_is_documented():
    from hmpc.robot.roles import vocabulary

    text = (Path(__file__).resolve().parents[1] / "docs" / "robots.md").read_text()
    missing = [role for role in vocabulary() if f"`{role}`" not in text]
    assert not missing, f"docs/robots.md does not list the roles {missing}"


# ---------------------------------------------------------------- Choreonoid's SR1 (format 1.0, degrees)

@pytest.fixture(scope="module")
def sr1(tmp_path_factory):
    return imported_reference(tmp_path_factory, "SR1/SR1.body")


def test_sr1_body_figures(sr1):
    res, robot = sr1
    # figures read off SR1.body by hand: WAIST 27, WAIST_P 6, WAIST_R 30, CHEST 13, each arm
    # 3 + 0.6 + 1 + 0.6 + 0.4 + 0.4 + 0.4, each leg 2.5 + 2 + 5.1 + 7 + 2.5 + 1.9
    assert res.n_dof == robot.n_dof == 29
    assert res.mass == robot.mass == pytest.approx(27 + 6 + 30 + 13 + 2 * 6.4 + 2 * 21.0, abs=1e-12)
    assert robot.limb_mass == pytest.approx({"left_arm": 6.4, "right_arm": 6.4, "left_leg": 21.0,
                                             "right_leg": 21.0}, abs=1e-12)
    m = robot.mj_model
    for name in ("CHEST", "LARM_SHOULDER_Y", "RLEG_HIP_Y"):  # no joint_axis: z, as the URDF says
        assert m.jnt_axis[m.joint(name).id] == pytest.approx([0, 0, 1])
    lo, hi = robot.joint_limits
    assert (lo[robot.index["LLEG_KNEE"]], hi[robot.index["LLEG_KNEE"]]) == pytest.approx((0, 150 * DEG))
    assert (lo[robot.index["RARM_SHOULDER_R"]], hi[robot.index["RARM_SHOULDER_R"]]) == pytest.approx(
        (-180 * DEG, 45 * DEG))
    ids = robot.meta.choreonoid_ids
    assert (ids["RLEG_HIP_R"], ids["RARM_SHOULDER_P"], ids["LLEG_HIP_R"], ids["LARM_SHOULDER_P"], ids["CHEST"]) \
        == (0, 6, 13, 19, 28)
    # materials give `diffuse` colours; the cameras' shapes (cylinders of radius 0.02) are kept
    rgba = {tuple(round(float(x), 3) for x in c) for c in m.geom_rgba}
    assert (0.6, 1.0, 0.6, 1.0) in rgba and (1.0, 0.0, 0.0, 1.0) in rgba
    assert sum(1 for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
               and m.geom_size[g][0] == pytest.approx(0.02)) == 2
    assert any(n.startswith("sensors and devices are ignored") and "IMU WaistIMU (link WAIST)" in n
               for n in res.notes)


def test_sr1_metadata_inferred(sr1):
    """SR1's hips turn roll, pitch, yaw (humanoid32's yaw, roll, pitch), its arms have 7 joints and
    no head: the groups, feet and roles follow its tree and axes."""
    res, robot = sr1
    meta = robot.meta
    assert (meta.feet["left"].link, meta.feet["right"].link) == ("LLEG_ANKLE_R", "RLEG_ANKLE_R")
    assert meta.legs["right"] == ["RLEG_HIP_R", "RLEG_HIP_P", "RLEG_HIP_Y", "RLEG_KNEE", "RLEG_ANKLE_P",
                                  "RLEG_ANKLE_R"]
    assert meta.arms["left"] == ["LARM_SHOULDER_P", "LARM_SHOULDER_R", "LARM_SHOULDER_Y", "LARM_ELBOW",
                                 "LARM_WRIST_Y", "LARM_WRIST_P", "LARM_WRIST_R"]
    assert meta.torso == ["WAIST_P", "WAIST_R", "CHEST"] and meta.head == []
    roles = meta.roles
    assert (roles["l_hip_roll"], roles["l_hip_pitch"], roles["l_hip_yaw"], roles["l_knee"]) == \
        ("LLEG_HIP_R", "LLEG_HIP_P", "LLEG_HIP_Y", "LLEG_KNEE")
    assert (roles["r_ankle_pitch"], roles["r_ankle_roll"]) == ("RLEG_ANKLE_P", "RLEG_ANKLE_R")
    assert (roles["r_shoulder_yaw"], roles["r_elbow_pitch"], roles["r_wrist_yaw"], roles["r_wrist_roll"]) == \
        ("RARM_SHOULDER_Y", "RARM_ELBOW", "RARM_WRIST_Y", "RARM_WRIST_R")
    assert (roles["torso_pitch"], roles["torso_roll"], roles["torso_yaw"]) == ("WAIST_P", "WAIST_R", "CHEST")
    assert len(roles) == 29
    # foot_links sole_center [0.05, 0, -0.055] under the ankle, 0.3535 + 0.3 below the waist
    assert robot.mj_model.site_pos[robot.mj_model.site("LLEG_ANKLE_R_sole").id] == pytest.approx([0.05, 0, -0.055])
    assert meta.nominal_base_height == pytest.approx(0.3535 + 0.3 + 0.055, abs=1e-12)
    assert meta.feet["left"].sole == pytest.approx((-0.12, 0.13, -0.07, 0.07))  # the 0.25 x 0.14 plate at x 0.055
    for prefix in ("feet: left LLEG_ANKLE_R", "left leg from the base WAIST: 6 joints", "torso: 3 joints",
                   "Choreonoid joint ids for .pseq import: 29 of 29", "joint roles", "nominal base height 0.7085"):
        assert any(n.startswith(prefix) for n in res.notes), prefix


def test_sr1_defaults_scale_with_the_robot(sr1):
    """SR1.body gives no torque limits: each joint gets its weight at a quarter of its nominal CoM height (pinocchio's
    CoM; the lower sole at z = 0), rounded up to 10 N m; and its ankle-pitch links, which share the foot links'
    origins, carry visual shapes only (their cylinder hangs 5 mm above the sole)."""
    res, robot = sr1
    q, _ = robot.to_pinocchio(robot.nominal_state())
    com_height = float(pin.centerOfMass(robot.pin_model, robot.pin_model.createData(), q)[2])
    expected = 10.0 * np.ceil(130.8 * 9.81 * com_height / 4 / 10.0)
    assert expected == 250.0 and np.all(robot.torque_limit == expected)
    assert any(n.startswith("no torque limit in the file: every joint gets 250 N m") for n in res.notes)
    m = robot.mj_model
    for link, foot in (("LLEG_ANKLE_P", "LLEG_ANKLE_R"), ("RLEG_ANKLE_P", "RLEG_ANKLE_R")):
        ankle = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(link).id]
        assert ankle and all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in ankle)
        assert any(m.geom_contype[g] for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(foot).id)
        assert f"ankle links of {foot} ({link}): visual shapes only (a foot touches the ground with its sole)" \
            in res.notes


def test_sr1_passes_the_self_check(sr1):
    from hmpc.robot.check import check_robot

    report = check_robot(sr1[1], samples=4, seed=1)
    assert max(report["max_err"].values()) < 1e-8


def test_knee_bend_keeps_the_soles_flat_under_the_hips(tmp_path_factory):
    """--knee-bend: against the closed form of a planar leg with thigh l1 = 0.3535 m and shank
    l2 = 0.3 m (hip pitch to knee, knee to ankle pitch): the ankle stays under the hip when the hip
    pitch is atan2(-l2 sin b, l1 + l2 cos b), and the sole stays flat when the ankle pitch is minus
    hip plus knee."""
    bend = 20 * DEG
    _, robot = imported_reference(tmp_path_factory, "SR1/SR1.body", knee_bend=bend)
    l1, l2 = 0.3535, 0.3
    hip = np.arctan2(-l2 * np.sin(bend), l1 + l2 * np.cos(bend))
    nominal = robot.meta.nominal_joints
    for side in ("LLEG", "RLEG"):
        assert nominal[f"{side}_KNEE"] == pytest.approx(bend, abs=1e-12)
        assert nominal[f"{side}_HIP_P"] == pytest.approx(hip, abs=1e-9)
        assert nominal[f"{side}_ANKLE_P"] == pytest.approx(-(hip + bend), abs=1e-9)
    assert robot.meta.nominal_base_height == pytest.approx(l1 * np.cos(hip) + l2 * np.cos(hip + bend) + 0.055,
                                                           abs=1e-9)
    m, d = robot.mj_model, mujoco.MjData(robot.mj_model)
    d.qpos[:], _ = robot.to_mujoco(robot.nominal_state())
    mujoco.mj_forward(m, d)
    for side, y in (("LLEG", 0.09), ("RLEG", -0.09)):
        site = m.site(f"{side}_ANKLE_R_sole").id
        assert d.site_xmat[site].reshape(3, 3) == pytest.approx(np.eye(3), abs=1e-9)  # flat
        assert d.site_xpos[site] == pytest.approx([0.05, y, 0.0], abs=1e-9)  # on z = 0, the ankle under the hip
