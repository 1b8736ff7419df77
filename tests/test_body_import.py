"""The Choreonoid body importer: the shared sample robot, a synthetic robot, bad inputs."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hmpc.errors import InputError
from hmpc.robot.body_import import import_body
from hmpc.robot.meta import RobotMeta
from hmpc.robot.model import Robot

CHOREONOID = Path(__file__).resolve().parents[2] / "shared" / "reference" / "choreonoid"
DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    body = CHOREONOID / "sample_robot1.body"
    if not body.is_file():
        pytest.skip(f"reference file {body} is absent")
    res = import_body(body, tmp_path_factory.mktemp("sample") / "sample_robot1.xml")
    return res, Robot.load(res.out)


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
    (MINI.replace("    joint_axis: Y\n", ""), ("link thigh", "without joint_axis")),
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
    (MINI.replace("root_link: base\n", ""), ("root_link is missing",)),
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
