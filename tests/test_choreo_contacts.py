"""Contact kinds (free, flat, toe, heel) and contact surfaces: our YAML (tests/data/choreo, written by
make_contacts.py there), the .pseq reading of pitched and off-floor touching feet, the reference motion
rolling a sole about its toe or heel line, and `hmpc choreo info / check`."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from cli import assert_bad_input, hmpc

from hmpc import choreography
from hmpc.choreography.model import ContactSurface, contact_lines, robot_soles
from hmpc.choreography.reference import ReferenceMotion
from hmpc.errors import InputError
from hmpc.robot.frames import frame_id
from hmpc.rotations import quat_to_matrix, rpy_to_matrix

DATA = Path(__file__).resolve().parent / "data" / "choreo"
NAMES = ("toe_step", "heel_touch", "moonwalk", "inclined_step")
ARRAYS = ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat", "contact", "kind",
          "surface_point", "surface_normal", "friction")


def _load(name: str, robot):
    return choreography.load(DATA / f"{name}.yaml", robot)


def _write(tmp_path: Path, doc: dict, name: str = "c.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _doc(name: str) -> dict:
    return yaml.safe_load((DATA / f"{name}.yaml").read_text())


def test_sequences_match_their_script(tmp_path):
    spec = importlib.util.spec_from_file_location("make_contacts", DATA / "make_contacts.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for path in module.write(tmp_path):
        assert path.read_text() == (DATA / path.name).read_text(), f"{path.name}: run make_contacts.py"


# What each sequence is, per foot: its intervals' kinds in order (runs of one kind merged).
KINDS = {
    "toe_step": {"left": ["flat", "free", "toe", "flat"], "right": ["flat", "toe", "flat"]},
    "heel_touch": {"left": ["flat", "free", "heel", "free", "flat"], "right": ["flat"]},
    "moonwalk": {"left": ["flat", "toe", "free", "toe", "flat", "toe", "free", "toe", "flat"],
                 "right": ["flat", "toe", "free", "toe", "flat", "toe", "flat"]},
    "inclined_step": {"left": ["flat", "free", "flat", "free", "flat"], "right": ["flat"]},
}


@pytest.mark.parametrize("name", NAMES)
def test_our_sequences_report_their_kinds_and_surfaces(robot, name):
    result = hmpc("choreo", "info", DATA / f"{name}.yaml", "--json")
    assert result.code == 0, result
    info = result.json
    assert {side: [r["kind"] for r in runs] for side, runs in info["contacts"].items()} == KINDS[name]
    for runs in info["contacts"].values():  # the runs tile the sequence
        assert runs[0]["start"] == 0.0 and runs[-1]["end"] == pytest.approx(info["duration"])
        assert all(a["end"] == b["start"] for a, b in zip(runs, runs[1:]))
    assert 4.0 <= info["duration"] <= 8.0
    floor = {"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "friction": 2.0}
    assert info["surfaces"][0] == floor
    if name != "inclined_step":
        assert len(info["surfaces"]) == 1
    else:  # the foothold: 0.04 m high, inclined 12 degrees (rising forward)
        (step,) = info["surfaces"][1:]
        assert step["point"][2] == pytest.approx(0.04)
        assert math.degrees(math.acos(step["normal"][2])) == pytest.approx(12.0)
    assert hmpc("choreo", "check", DATA / f"{name}.yaml").code == 0


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_is_exact(robot, tmp_path, name):
    choreo = _load(name, robot)
    path = tmp_path / "again.yaml"
    choreo.save(path)
    again = choreography.load(path, robot)
    for a in ARRAYS:
        assert np.array_equal(getattr(again, a), getattr(choreo, a)), a


def _line_ends(wb, choreo, i: int, kind: str) -> np.ndarray:
    return contact_lines(wb.foot_pos[:, i], wb.foot_quat[:, i], choreo.soles[i])[kind]


@pytest.mark.parametrize("name", ["toe_step", "moonwalk"])
def test_a_rolling_sole_keeps_its_line_in_place(robot, name):
    """Over every toe or heel interval the line's ends stay where the key frame has them (< 1e-9 m), the
    sole turns (the roll is not a hold), the pose at both ends is the keys' and the sole's velocity is
    the derivative of its interpolated position (central differences, step 1e-6 s: error O(h^2))."""
    choreo = _load(name, robot)
    ref = ReferenceMotion(choreo, robot)
    rolling, _, residual = choreo.rolls()
    assert rolling.any() and np.abs(residual).max() < 1e-11
    for k, i in zip(*np.nonzero(rolling)):
        kind = str(choreo.interval_kinds()[k, i])
        t0, t1 = choreo.times[k], choreo.times[k + 1]
        t = np.linspace(t0, t1, 41)
        wb = ref.whole_body(t)
        key = contact_lines(choreo.foot_pos[k, i], choreo.foot_quat[k, i], choreo.soles[i])[kind]
        assert np.abs(_line_ends(wb, choreo, i, kind) - key).max() < 1e-9
        for end, j in ((0, k), (-1, k + 1)):
            assert np.abs(wb.foot_pos[end, i] - choreo.foot_pos[j, i]).max() < 1e-12
            assert abs(abs(wb.foot_quat[end, i] @ choreo.foot_quat[j, i]) - 1.0) < 1e-12
        assert np.abs(wb.foot_pos[20, i] - (choreo.foot_pos[k, i] + choreo.foot_pos[k + 1, i]) / 2).max() > 1e-3
        inner, h = t[1:-1], 1e-6
        fd = (ref.whole_body(inner + h).foot_pos[:, i] - ref.whole_body(inner - h).foot_pos[:, i]) / (2 * h)
        assert np.abs(fd - ref.whole_body(inner).foot_vel[:, i]).max() < 1e-6
        # the line's points have no velocity: v + omega x (point - sole origin) = 0
        mid = ref.whole_body(inner)
        arm = _line_ends(mid, choreo, i, kind) - mid.foot_pos[:, i, None]
        moving = mid.foot_vel[:, i, None] + np.cross(mid.foot_omega[:, i, None], arm)
        assert np.abs(moving).max() < 1e-9


def test_flat_and_swing_intervals_interpolate_linearly(robot):
    """No roll in a flat choreography: every sole position is the key's plus s times the step, exactly."""
    choreo = _load("inclined_step", robot)
    ref = ReferenceMotion(choreo, robot)
    t = np.linspace(choreo.times[0], choreo.times[-1], 301)
    seg = ref.segments(t)
    step = np.diff(choreo.foot_pos, axis=0)[seg.k]
    assert np.array_equal(ref.whole_body(t).foot_pos, choreo.foot_pos[seg.k] + seg.s[:, None, None] * step)


def test_kinds_default_from_contact(robot):
    """A Choreography made with `contact` only (as every caller before kinds) is flat on the floor."""
    c = _load("toe_step", robot)
    plain = choreography.Choreography(c.name, c.times, c.transition, c.base_pos, c.base_quat, c.joint_names,
                                      c.joints, c.foot_pos, c.foot_quat, c.contact)
    assert np.array_equal(plain.kind == "flat", c.contact) and plain.surfaces()[0].is_floor()
    assert np.array_equal(plain.surface_point[..., 2], np.zeros(c.contact.shape))


def test_surfaces_merge_where_they_agree():
    floor = ContactSurface(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    tilted = ContactSurface(np.array([1.0, 0.0, 0.002]), np.array([math.sin(0.04), 0.0, math.cos(0.04)]))
    assert floor.is_floor() and not tilted.is_floor()
    angle, distance = floor.disagreement(tilted)
    assert angle == pytest.approx(0.04) and distance == pytest.approx(abs(tilted.point @ tilted.normal))
    assert not floor.agrees(tilted)  # the planes are 0.04 m apart where the tilted surface's point is not
    assert floor.agrees(ContactSurface(np.array([0.3, 0.0, 0.004]), np.array([0.0, math.sin(0.03), math.cos(0.03)])))


# ---- bad input --------------------------------------------------------------------------------------------
def _foot(doc: dict, k: int, side: str = "left_foot") -> dict:
    return doc["keyframes"][k][side]


@pytest.mark.parametrize("edit, fragment", [
    (lambda f: f.update(contact="tiptoe"), "contact must be one of free, flat, toe, heel"),
    (lambda f: f.update(contact=3), "contact must be one of"),
    (lambda f: f["surface"].update(normal=[0, 0, 0]), "normal [0, 0, 0] has no direction"),
    (lambda f: f["surface"].update(normal=[1e308, 1e308, 0]), "has no direction"),
    (lambda f: f["surface"].update(normal=[0, float("nan"), 1]), "NaN or inf"),
    (lambda f: f["surface"].update(normal=[0, 0]), "has 2 numbers, expected 3"),
    (lambda f: f["surface"].update(friction=0.0), "friction must be positive"),
    (lambda f: f["surface"].update(friction="high"), "friction must be a number"),
    (lambda f: f["surface"].update(colour="grey"), "unknown key 'colour'"),
    (lambda f: f.update(surface=[0, 0, 1]), "surface must be a mapping with point and normal"),
    (lambda f: f["surface"]["point"].__setitem__(2, 0.05), "flat contact is not on its surface: sole"),
    (lambda f: f["surface"].update(normal=[0, 0, 1]), "flat contact is not on its surface"),
    (lambda f: f.update(contact="free"), "free (contact 'free') but gives a surface"),
])
def test_bad_contact_fields_name_the_file_and_key_frame(robot, tmp_path, edit, fragment):
    doc = _doc("inclined_step")
    edit(_foot(doc, 3))
    path = _write(tmp_path, doc)
    with pytest.raises(InputError) as info:
        choreography.load(path, robot)
    text = str(info.value)
    assert fragment in text and str(path) in text and "key frame 3 (t = 1.8 s)" in text and "\n" not in text


def test_a_toe_line_off_its_surface_is_bad_input(robot, tmp_path):
    doc = _doc("toe_step")
    foot = _foot(doc, 3)
    assert foot["contact"] == "toe"
    foot["surface"] = {"point": [0.0, 0.0, 0.01], "normal": [0, 0, 1]}  # the floor raised by 1 cm
    path = _write(tmp_path, doc)
    assert_bad_input(hmpc("choreo", "check", path), str(path), "key frame 3", "toe contact is not on its surface",
                     "toe line")
    foot["surface"] = {"point": [0.0, 0.0, 0.0], "normal": [0, 0, 1], "friction": 0.7}  # the floor, explicitly
    again = choreography.load(_write(tmp_path, doc), robot)
    assert again.friction[3, 0] == 0.7 and again.surface(3, 0).is_floor()


def test_a_true_contact_off_the_floor_is_still_refused_and_flat_defines_a_surface(robot, tmp_path):
    doc = _doc("toe_step")
    for k in (0, 1):
        _foot(doc, k, "right_foot")["pos"][2] = 0.02
    _foot(doc, 0, "right_foot")["contact"] = True
    with pytest.raises(InputError, match="key frame 0 .* in contact but not on the ground"):
        choreography.load(_write(tmp_path, doc), robot)
    _foot(doc, 0, "right_foot")["contact"] = "flat"  # a raised foothold from the pose, with a note
    c = choreography.load(_write(tmp_path, doc), robot)
    assert c.surface_point[0, 1, 2] == pytest.approx(0.02) and "off the floor" in c.notes[0]
    assert c.surface(0, 1).agrees(c.surface(1, 1)) and not c.surface(1, 1).is_floor()
    # where the foot stands on the floor later, in the same place: a surface overlapping another
    assert "right foot's contact surface overlaps the one of the right foot at key frame 0" in c.surface_conflict()


def test_check_finds_touching_keys_of_one_surface_that_disagree(tmp_path):
    doc = _doc("inclined_step")
    foot = _foot(doc, 4)  # in stance on the foothold since key frame 3
    slope = -math.radians(12.0)
    normal = rpy_to_matrix([slope, 0.04, 0.0])[:, 2]  # within 0.05 rad of the sole: it fits
    foot["surface"]["normal"] = [float(v) for v in normal]
    _foot(doc, 3)["surface"]["normal"] = [float(v) for v in rpy_to_matrix([slope, -0.04, 0.0])[:, 2]]
    path = _write(tmp_path, doc)
    assert_bad_input(hmpc("choreo", "check", path), str(path), "key frame 4 (t = 2.6 s)",
                     "left foot stays in flat contact from key frame 3 but on another surface")
    doc = _doc("heel_touch")
    _foot(doc, 6)["pos"][2] = 0.03  # lands 3 cm up, where it stood on the floor before
    _foot(doc, 7)["pos"][2] = 0.03
    path = _write(tmp_path, doc)
    assert_bad_input(hmpc("choreo", "check", path), str(path), "key frame 6", "overlaps the one of the left foot "
                     "at key frame 0")


# ---- .pseq ------------------------------------------------------------------------------------------------
def _link_offsets(robot) -> dict[str, pin.SE3]:
    """Each sole frame's pose in its foot link (pinocchio's frames), and the links' names."""
    pm, out = robot.pin_model, {}
    for side in ("left", "right"):
        foot = robot.meta.feet[side]
        sole, link = pm.frames[frame_id(pm, foot.frame, None)], pm.frames[frame_id(pm, foot.link)]
        out[side] = (foot.link, link.placement.inverse() * sole.placement)
    return out


def _as_pseq(choreo, robot, parting=None, touching=None) -> dict:
    """A Choreonoid pose sequence of a choreography: per key, the base and both foot links' world poses
    (the sole pose through the link-to-sole offset), touching where in contact (or `touching` (K, 2))."""
    offsets = _link_offsets(robot)
    touching = choreo.contact if touching is None else touching
    refs = []
    for k in range(choreo.n_keyframes):
        links = [{"name": robot.meta.base_link, "translation": [float(v) for v in choreo.base_pos[k]],
                  "rotation": [float(v) for v in quat_to_matrix(choreo.base_quat[k]).ravel()], "isBaseLink": True}]
        for i, side in enumerate(("left", "right")):
            name, offset = offsets[side]
            pose = pin.SE3(quat_to_matrix(choreo.foot_quat[k, i]), choreo.foot_pos[k, i]) * offset.inverse()
            link = {"name": name, "translation": [float(v) for v in pose.translation],
                    "rotation": [float(v) for v in np.asarray(pose.rotation).ravel()],
                    "isTouching": bool(touching[k, i])}
            if parting is not None:
                link["partingDirection"] = parting
            links.append(link)
        refs.append({"time": float(choreo.times[k]), "refer": {"type": "Pose", "joints": [], "q": [],
                                                                "ikLinks": links}})
    return {"type": "PoseSeq", "name": choreo.name, "refs": refs}


@pytest.mark.parametrize("name", NAMES)
def test_pseq_reads_our_kinds_and_surfaces(robot, tmp_path, name):
    choreo = _load(name, robot)
    path = _write(tmp_path, _as_pseq(choreo, robot), f"{name}.pseq")
    read = choreography.load(path, robot)
    assert np.array_equal(read.kind, choreo.kind)
    assert np.abs(read.foot_pos - choreo.foot_pos).max() < 1e-9
    assert np.abs(read.surface_normal - choreo.surface_normal).max() < 1e-9
    assert np.array_equal(read.interval_kinds(), choreo.interval_kinds())
    counts = {kind: int(np.sum(choreo.kind[:, 0] == kind)) for kind in ("flat", "toe", "heel")}
    if counts["toe"] or counts["heel"] or name == "inclined_step":
        assert any(f"left foot: touching keys read as {counts['flat']} flat, {counts['toe']} toe, "
                   f"{counts['heel']} heel" in n for n in read.notes), read.notes


def test_pseq_pitched_feet_on_the_floor_are_toe_and_heel_contacts_not_flattened(robot, tmp_path):
    """A touching foot pitched 0.02 rad (beyond 0.01 rad, within the 0.05 rad that snapping flattens) is a
    toe contact, put with its line on the floor and its pitch kept; -0.02 rad a heel contact; 0.005 rad
    flat (snapped level)."""
    choreo = _load("toe_step", robot)
    doc = _as_pseq(choreo, robot)
    soles = robot_soles(robot)
    expected = {}
    for k, pitch in ((1, 0.02), (2, -0.02), (4, 0.005)):
        link = doc["refs"][k]["refer"]["ikLinks"][2]  # the right foot, flat on the floor there
        rot = rpy_to_matrix([0.0, pitch, 0.0])
        link["rotation"] = [float(v) for v in rot.ravel()]
        expected[k] = pitch
    read = choreography.load(_write(tmp_path, doc, "pitched.pseq"), robot)
    assert read.kind[1:5, 1].tolist() == ["toe", "heel", "flat", "flat"]
    for k, kind in ((1, "toe"), (2, "heel")):
        r = quat_to_matrix(read.foot_quat[k, 1])
        assert -math.asin(r[2, 0]) == pytest.approx(expected[k], abs=1e-12)
        line = contact_lines(read.foot_pos[k, 1], read.foot_quat[k, 1], soles[1])[kind]
        assert np.abs(line[:, 2]).max() < 1e-12
    assert np.array_equal(read.foot_quat[4, 1], [1.0, 0.0, 0.0, 0.0])
    assert any(n.startswith("right foot: touching keys read as") and "3 toe, 1 heel" in n for n in read.notes), \
        read.notes


def test_pseq_contact_normal_is_the_foot_rotation_times_parting_direction(robot, tmp_path):
    choreo = _load("inclined_step", robot)
    read = choreography.load(_write(tmp_path, _as_pseq(choreo, robot, parting=[0, 0, 2.0]), "p.pseq"), robot)
    sole_z = quat_to_matrix(choreo.foot_quat[3, 0])[:, 2]
    assert np.abs(read.surface_normal[3, 0] - sole_z).max() < 1e-12 and not read.surface(3, 0).is_floor()
    tipped = _as_pseq(choreo, robot, parting=[1.0, 0.0, 0.0])
    with pytest.raises(InputError, match=r"key 3 \(t = 1.8 s\): left foot is touching flat off the floor .* "
                                         "partingDirection is not its sole's normal"):
        choreography.load(_write(tmp_path, tipped, "tipped.pseq"), robot)
    zero = _as_pseq(choreo, robot, parting=[0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="partingDirection has no direction"):
        choreography.load(_write(tmp_path, zero, "zero.pseq"), robot)


def test_pseq_toe_off_every_surface_is_refused(robot, tmp_path):
    choreo = _load("toe_step", robot)
    doc = _as_pseq(choreo, robot)
    link = doc["refs"][3]["refer"]["ikLinks"][1]  # the left foot on its toe
    link["translation"][2] += 0.02
    path = _write(tmp_path, doc, "lifted.pseq")
    assert_bad_input(hmpc("choreo", "check", path), str(path), "key 3 (t = 1.8 s)", "left foot is touching on its "
                     "toe", "toe line is on no surface")


def test_pseq_contacts_shorter_than_50_ms_are_free(robot, tmp_path):
    choreo = _load("heel_touch", robot)
    touching = choreo.contact.copy()
    touching[2:5, 0] = [True, False, False]  # touching in mid-swing only, not at the heel touch after
    doc = _as_pseq(choreo, robot, touching=touching)
    doc["refs"][2]["refer"]["ikLinks"][1]["translation"][2] -= 0.05  # the swing key put on the floor
    read = choreography.load(_write(tmp_path, doc, "short.pseq"), robot)
    assert read.kind[2:5, 0].tolist() == ["free", "free", "free"]
    assert any("left foot: 1 contacts shorter than 0.05 s read as free (at t = 1.3 s)" in n for n in read.notes)
