"""The URDF importer: a synthetic biped against figures computed by hand, bad inputs, and Choreonoid's
SR1 imported from SR1.urdf against its import from SR1.body."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from mesh_files import box_stl

from hmpc.cli import main
from hmpc.errors import InputError
from hmpc.robot.model import Robot
from hmpc.robot.urdf_import import import_urdf

SR1 = Path(__file__).resolve().parents[2] / "shared" / "reference" / "choreonoid" / "SR1"
INERTIA = '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'


def _leg(side: str, y: float) -> str:
    return f"""
  <link name="{side}_thigh"><inertial><mass value="1.5"/><origin xyz="0 0 -0.2"/>{INERTIA}</inertial></link>
  <link name="{side}_shank"><inertial><mass value="1.2"/><origin xyz="0 0 -0.2"/>{INERTIA}</inertial></link>
  <link name="{side}_foot">
    <inertial><mass value="0.6"/>{INERTIA}</inertial>
    <visual><geometry><mesh filename="meshes/foot.stl"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0.03 0 -0.05"/><geometry><box size="0.2 0.1 0.02"/></geometry></collision>
  </link>
  <joint name="{side}_hip" type="revolute">
    <parent link="pelvis"/><child link="{side}_thigh"/><origin xyz="0 {y} -0.05"/><axis xyz="0 -1 0"/>
    <limit lower="-1" upper="1" effort="80" velocity="6"/><dynamics damping="0.5"/>
  </joint>
  <joint name="{side}_knee" type="continuous">
    <parent link="{side}_thigh"/><child link="{side}_shank"/><origin xyz="0 0 -0.4"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="{side}_ankle" type="revolute">
    <parent link="{side}_shank"/><child link="{side}_foot"/><origin xyz="0 0 -0.4"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="0" velocity="0"/>
  </joint>"""


BIPED = f"""<?xml version="1.0"?>
<robot name="biped">
  <material name="blue"><color rgba="0 0 1 1"/></material>
  <link name="pelvis">
    <inertial><origin xyz="0 0 0.05"/><mass value="4"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.03"/></inertial>
    <visual><geometry><box size="0.2 0.3 0.1"/></geometry><material name="blue"/></visual>
    <collision><geometry><box size="0.2 0.3 0.1"/></geometry></collision>
  </link>
  <link name="imu"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/>{INERTIA}</inertial></link>
  <joint name="imu_mount" type="fixed">
    <parent link="pelvis"/><child link="imu"/><origin xyz="0 0 0.1" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="arm"><inertial><mass value="0.7"/>{INERTIA}</inertial>
    <visual><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="red"><color rgba="1 0 0 1"/></material></visual></link>
  <joint name="arm_roll" type="revolute">
    <parent link="pelvis"/><child link="arm"/><origin xyz="0 0.2 0.3" rpy="0.1 0.2 0.3"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="3"/>
  </joint>{_leg("l", 0.1)}{_leg("r", -0.1)}
</robot>
"""


@pytest.fixture(scope="module")
def biped(tmp_path_factory):
    folder = tmp_path_factory.mktemp("biped")
    (folder / "meshes").mkdir()
    box_stl(folder / "meshes" / "foot.stl", (-0.07, -0.05, -0.06), (0.13, 0.05, -0.04))
    urdf = folder / "biped.urdf"
    urdf.write_text(BIPED)
    res = import_urdf(urdf, folder / "biped.xml")
    return res, Robot.load(res.out)


def test_biped_kinematics_and_inertias(biped):
    res, robot = biped
    assert res.n_dof == robot.n_dof == 7
    assert res.mass == robot.mass == pytest.approx(4 + 0.5 + 0.7 + 2 * (1.5 + 1.2 + 0.6), abs=1e-12)
    pm = robot.pin_model
    # the imu (fixed) merges into the pelvis: its CoM (0.1, 0, 0), turned 90 deg about z, 0.1 up: (0, 0.1, 0.1)
    pelvis = pm.inertias[1]
    assert pelvis.mass == pytest.approx(4.5, abs=1e-12)
    assert pelvis.lever == pytest.approx((4 * np.array([0, 0, 0.05]) + 0.5 * np.array([0, 0.1, 0.1])) / 4.5, abs=1e-12)
    m = robot.mj_model
    assert m.jnt_axis[m.joint("l_hip").id] == pytest.approx([0, -1, 0])
    assert m.dof_damping[m.joint("l_hip").dofadr[0]] == pytest.approx(0.5)
    lo, hi = robot.joint_limits
    assert (lo[robot.index["l_hip"]], hi[robot.index["l_hip"]]) == (-1.0, 1.0)
    assert np.isinf(hi[robot.index["l_knee"]])  # continuous
    torque = dict(zip(robot.joint_names, robot.torque_limit))
    # effort 0: the default, the weight at a quarter of the nominal CoM height (pinocchio's; the lower sole at z = 0)
    q, _ = robot.to_pinocchio(robot.nominal_state())
    com_height = float(pin.centerOfMass(robot.pin_model, robot.pin_model.createData(), q)[2])
    default = 10.0 * np.ceil(robot.mass * 9.81 * com_height / 4 / 10.0)
    assert (torque["l_hip"], torque["arm_roll"], torque["l_ankle"]) == (80.0, 30.0, default)
    assert robot.meta.velocity_limits == {"l_hip": 6.0, "r_hip": 6.0, "arm_roll": 3.0}
    # the arm's frame: origin rpy (0.1, 0.2, 0.3), against pinocchio's own rpy convention
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    arm = m.body("arm").id
    assert d.xmat[arm].reshape(3, 3) == pytest.approx(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), abs=1e-12)
    assert d.xpos[arm] == pytest.approx([0, 0.2, 0.3], abs=1e-12)


def test_biped_geometry_feet_and_notes(biped):
    res, robot = biped
    m, meta = robot.mj_model, robot.meta
    assert (meta.feet["left"].link, meta.feet["right"].link) == ("l_foot", "r_foot")
    assert m.site_pos[m.site("l_foot_sole").id] == pytest.approx([0.03, 0, -0.06])  # bottom centre of the box
    assert meta.feet["left"].sole == pytest.approx((-0.1, 0.1, -0.05, 0.05))
    assert meta.legs["left"] == ["l_hip", "l_knee", "l_ankle"] and meta.arms["left"] == ["arm_roll"]
    assert meta.choreonoid_ids == {}
    assert meta.roles == {"l_hip_pitch": "l_hip", "l_knee": "l_knee", "l_ankle_pitch": "l_ankle",
                          "r_hip_pitch": "r_hip", "r_knee": "r_knee", "r_ankle_pitch": "r_ankle"}
    # the arm's axis, x turned by rpy (0.1, 0.2, 0.3), is 20.6 deg off the base x axis: no role
    assert "joints without a role: arm_roll (axis not within 20 deg of x, y or z)" in res.notes
    pelvis = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("pelvis").id]
    colours = sorted((int(m.geom_contype[g]), tuple(round(float(c), 6) for c in m.geom_rgba[g])) for g in pelvis)
    assert colours == [(0, (0.0, 0.0, 1.0, 1.0)), (1, (0.7, 0.7, 0.75, 0.0))]  # visual blue; its collision unseen
    arm = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("arm").id]
    assert [tuple(round(float(c), 6) for c in m.geom_rgba[g]) for g in arm] == [(1.0, 0.0, 0.0, 1.0)]
    meshes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(meshes) == 2 and 'file="meshes/foot.stl"' in res.out.read_text()
    for text in ("merged the links of fixed joints into their parents: imu_mount",
                 "no torque limit in the file: l_ankle, r_ankle gets",
                 "joints without damping get 0 N m s/rad: l_knee, l_ankle, arm_roll, r_knee, r_ankle",
                 "URDF gives no armature: every joint gets 0 kg m^2"):
        assert text in res.notes or any(n.startswith(text.split(":")[0]) for n in res.notes), text
    assert any(n.startswith("joints without a joint range (continuous, or lower >= upper) are unlimited: ")
               and "l_knee" in n for n in res.notes)
    assert any(n.startswith("joints turning about the negative base axis") and "l_hip (l_hip_pitch)" in n
               for n in res.notes)


@pytest.mark.parametrize("change, fragments", [
    (lambda t: t.replace("</robot>", ""), ("XML syntax error", "line")),
    (lambda t: t.replace("<robot ", "<robut ").replace("</robot>", "</robut>"), ("not a URDF file", "<robut>")),
    (lambda t: t.replace('name="l_knee" type="continuous"', 'name="l_knee" type="prismatic"')
     .replace('<axis xyz="0 1 0"/>\n  </joint>', '<axis xyz="0 1 0"/><limit lower="0" upper="1" effort="1" '
              'velocity="1"/>\n  </joint>', 1), ("joint l_knee", "prismatic joints are not supported")),
    (lambda t: t.replace('<parent link="l_thigh"/>', '<mimic joint="l_hip"/><parent link="l_thigh"/>'),
     ("joint l_knee", "mimic joints are not supported")),
    (lambda t: t.replace('<link name="arm"><inertial><mass value="0.7"/>' + INERTIA + "</inertial>",
                         '<link name="arm">'), ("link 'arm'", "mass must be positive")),
    (lambda t: t.replace('<box size="0.2 0.3 0.1"/></geometry><material', '<box size="0.2 0.3"/></geometry><material'),
     ("link pelvis: box size", "3 numbers")),
    (lambda t: t.replace('<limit lower="-2" upper="2" effort="30" velocity="3"/>', ""),
     ("pinocchio cannot read it",)),
])
def test_bad_urdf(tmp_path, change, fragments):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(change(BIPED))
    with pytest.raises(InputError) as info:
        import_urdf(urdf, tmp_path / "out.xml")
    text = str(info.value)
    assert text.startswith(str(urdf)) and "\n" not in text
    for fragment in fragments:
        assert fragment in text, text
    assert not (tmp_path / "out.xml").exists()


def test_missing_urdf_and_bad_output(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        import_urdf(tmp_path / "absent.urdf", tmp_path / "out.xml")
    with pytest.raises(InputError, match=r"\.xml"):
        import_urdf(tmp_path / "absent.urdf", tmp_path / "out.mjcf")


# ---------------------------------------------------------------- SR1: the URDF against the body file

@pytest.fixture(scope="module")
def sr1_pair(tmp_path_factory):
    """SR1 imported from SR1.body and from SR1.urdf (skipped where ../shared is absent)."""
    from hmpc.robot.body_import import import_body

    body, urdf = SR1 / "SR1.body", SR1 / "SR1.urdf"
    if not (body.is_file() and urdf.is_file()):
        pytest.skip(f"reference files {body} and {urdf} are absent")
    folder = tmp_path_factory.mktemp("sr1")
    from_body, from_urdf = import_body(body, folder / "body.xml"), import_urdf(urdf, folder / "urdf.xml")
    return Robot.load(from_body.out), Robot.load(from_urdf.out), from_urdf


def test_sr1_urdf_agrees_with_the_body_file(sr1_pair):
    body, urdf, res = sr1_pair
    assert urdf.n_dof == body.n_dof == res.n_dof == 29
    assert urdf.mass == pytest.approx(body.mass, abs=1e-12) and res.mass == pytest.approx(130.8, abs=1e-12)
    assert sorted(urdf.joint_names) == sorted(body.joint_names)
    assert urdf.limb_mass == pytest.approx(body.limb_mass, abs=1e-12)
    ub, mb = urdf.meta, body.meta
    assert (ub.groups, ub.roles, ub.base_link) == (mb.groups, mb.roles, mb.base_link)
    assert [ub.feet[s].link for s in ("left", "right")] == [mb.feet[s].link for s in ("left", "right")]
    # the URDF writes 90 and 180 degrees as 1.57 and 3.14 rad: its limits differ by up to pi - 3.14
    order = [urdf.index[n] for n in body.joint_names]
    for a, b in zip(body.joint_limits, urdf.joint_limits):
        assert np.max(np.abs(a - b[order])) <= np.pi - 3.14 + 1e-12


def _frames(robot: Robot, theta_by_name: dict[str, float]) -> dict[str, pin.SE3]:
    """World placements of the foot links and sole frames, and the CoM, with the base at the identity."""
    m = robot.pin_model
    d = m.createData()
    q = np.concatenate([[0, 0, 0, 0, 0, 0, 1], [theta_by_name[n] for n in robot.joint_names]])
    pin.framesForwardKinematics(m, d, q)
    out = {"com": pin.SE3(np.eye(3), pin.centerOfMass(m, d, q))}
    for side in ("left", "right"):
        foot = robot.meta.feet[side]
        out[foot.link] = d.oMf[m.getFrameId(foot.link, pin.FrameType.BODY)].copy()
        out[side + " sole"] = d.oMf[m.getFrameId(foot.frame)].copy()
    return out


def test_sr1_kinematics_agree(sr1_pair):
    """Foot links and the CoM agree to 1e-12 m at the nominal posture and at 20 random joint configurations
    (joints mapped by name): both files give the same decimal offsets, axes and inertias, so what is left
    is round-off, about 1e-16 m per operation over chains of 7 joints of 1 m; 1e-12 is far below the
    smallest offset in the files (1 mm). The sole frames differ by a known 5 mm along the foot's x: the
    body file's foot_links sole_center is x = 0.05 m, the URDF's sole is the bottom centre of the 0.25 m
    sole plate at x = 0.055 m."""
    body, urdf, _ = sr1_pair
    lo = np.maximum(body.joint_limits[0], urdf.joint_limits[0][[urdf.index[n] for n in body.joint_names]])
    hi = np.minimum(body.joint_limits[1], urdf.joint_limits[1][[urdf.index[n] for n in body.joint_names]])
    rng = np.random.default_rng(7)
    postures = [dict(zip(body.joint_names, body.nominal_theta()))]
    postures += [dict(zip(body.joint_names, rng.uniform(lo, hi))) for _ in range(20)]
    for theta in postures:
        fb, fu = _frames(body, theta), _frames(urdf, theta)
        for key in ("com", "LLEG_ANKLE_R", "RLEG_ANKLE_R"):
            assert fb[key].translation == pytest.approx(fu[key].translation, abs=1e-12), key
            assert fb[key].rotation == pytest.approx(fu[key].rotation, abs=1e-12), key
        for side in ("left", "right"):
            shift = fb[side + " sole"].rotation @ np.array([0.005, 0.0, 0.0])
            assert fb[side + " sole"].translation + shift == pytest.approx(fu[side + " sole"].translation, abs=1e-12)
            assert fb[side + " sole"].rotation == pytest.approx(fu[side + " sole"].rotation, abs=1e-12)


def test_sr1_urdf_passes_the_self_check(sr1_pair):
    from hmpc.robot.check import check_robot

    report = check_robot(sr1_pair[1], samples=4, seed=2)
    assert max(report["max_err"].values()) < 1e-8


def test_import_urdf_command(sr1_pair, tmp_path, capsys):
    code = main(["robot", "import-urdf", str(SR1 / "SR1.urdf"), "-o", str(tmp_path / "sr1.xml"), "--json",
                 "--knee-bend", "20"])
    info = json.loads(capsys.readouterr().out)
    assert code == 0
    assert info["out"] == str(tmp_path / "sr1.xml") and info["n_dof"] == 29
    assert info["mass"] == pytest.approx(130.8, abs=1e-12)
    nominal = Robot.load(tmp_path / "sr1.xml").meta.nominal_joints
    assert nominal["LLEG_KNEE"] == pytest.approx(np.radians(20), abs=1e-12)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    assert main(["robot", "import-urdf", str(bad), "-o", str(tmp_path / "x.xml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "XML syntax error" in err[0]
    assert main(["robot", "import-urdf", str(bad), "-o", str(tmp_path / "x.xml"), "--knee-bend", "95"]) == 2
    assert "--knee-bend" in capsys.readouterr().err
