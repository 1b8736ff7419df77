"""Choreonoid's pose-sequence semantics on sequences of our own (tests/data/pseq, written for these
tests in Choreonoid's format for humanoid32): per-item timelines, keys at equal times, near-orthonormal
rotations, degree units, format headers; composition files; the peak joint speed with the legs."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from cli import assert_bad_input, hmpc
from conftest import REFERENCE

from hmpc import choreography
from hmpc.choreography.files import FileReader, nearest_rotation
from hmpc.choreography.pseq import import_pseq
from hmpc.choreography.reference import ReferenceMotion
from hmpc.errors import InputError
from hmpc.rotations import matrix_to_quat, quat_to_matrix

DATA = Path(__file__).resolve().parent / "data"
PSEQ = DATA / "pseq"
YAW = math.atan2(0.1987, 0.9801)  # the waist's turn in near_orthonormal.pseq, rotation (0.9801, 0.1987) projected


def _joint(choreo, name: str) -> np.ndarray:
    return choreo.joints[:, choreo.joint_names.index(name)]


def _yaw(quat: np.ndarray) -> float:
    r = quat_to_matrix(quat)
    return math.atan2(r[1, 0], r[0, 0])


def _edited(tmp_path: Path, name: str, *replacements: tuple[str, str]) -> Path:
    """A copy of tests/data/pseq/`name` with text replaced (each replacement must apply)."""
    text = (PSEQ / name).read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


# ---- keys at the same time ----------------------------------------------------------------------
# equal_time.pseq: key 0 at 0 s; keys 1 (arms, maxTransitionTime 0.4 s), 2 (torso and waist, none) and
# 3 (right shoulder again, 0.2 s) at 1 s; key 4 at 2.5 s (0.5 s). By hand, per item (Choreonoid's
# hold-then-move per item; the right shoulder from key 3, the later one):
EQUAL_TIME = {  # t [s]: (l_shoulder_pitch, r_shoulder_pitch, torso_yaw [rad], base x [m])
    0.3: (0.2, 0.2, 0.09, 0.006),
    0.7: (0.3, 0.2, 0.21, 0.014),  # the left arm moves from 0.6 s, the right one holds until 0.8 s
    0.9: (0.5, -0.2, 0.27, 0.018),
    1.5: (0.6, -0.6, 0.3, 0.02),  # all hold until 2.0 s (key 4's 0.5 s)
    2.25: (0.4, -0.2, 0.15, 0.01),
}


def test_equal_time_keys_merge_each_item_keeping_its_transition(robot):
    choreo = import_pseq(PSEQ / "equal_time.pseq", robot)
    # one key frame at 1 s, and one where each later-starting part starts moving (1 - 0.4, 1 - 0.2 s)
    assert choreo.times.tolist() == pytest.approx([0.0, 0.6, 0.8, 1.0, 2.5], abs=1e-15)
    assert choreo.transition.tolist() == pytest.approx([0.0, 0.6, 0.2, 0.2, 0.5], abs=1e-15)
    assert _joint(choreo, "l_shoulder_pitch").tolist() == pytest.approx([0.2, 0.2, 0.4, 0.6, 0.2], abs=1e-15)
    assert _joint(choreo, "r_shoulder_pitch").tolist() == pytest.approx([0.2, 0.2, 0.2, -0.6, 0.2], abs=1e-15)
    assert _joint(choreo, "torso_yaw").tolist() == pytest.approx([0.0, 0.18, 0.24, 0.3, 0.0], abs=1e-15)
    ref = ReferenceMotion(choreo, robot)
    times = sorted(EQUAL_TIME)
    wb = ref.whole_body(times)
    for name, column in (("l_shoulder_pitch", 0), ("r_shoulder_pitch", 1), ("torso_yaw", 2)):
        expected = [EQUAL_TIME[t][column] for t in times]
        assert wb.theta[:, robot.index[name]] == pytest.approx(expected, abs=1e-12), name
    assert wb.base_pos[:, 0] == pytest.approx([EQUAL_TIME[t][3] for t in times], abs=1e-12)
    assert "key 1 (t = 1 s): joint r_shoulder_pitch (id 24) also keyed by a later key at that time, which is " \
           "used" in choreo.notes
    assert "keys 1, 2, 3 at t = 1 s merged into one key frame" in choreo.notes
    # the feet never move: no step, both in contact throughout
    assert choreo.lift_offs() == [] and choreo.contact.all()


def test_merged_keys_convert_to_our_yaml_and_back(robot, tmp_path):
    choreo = import_pseq(PSEQ / "equal_time.pseq", robot)
    res = hmpc("choreo", "import", PSEQ / "equal_time.pseq", "-o", tmp_path / "out.yaml", "--json")
    assert res.code == 0 and res.json["n_keyframes"] == 5, res.stderr
    again = choreography.load(tmp_path / "out.yaml", robot)
    for attr in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat"):
        assert np.abs(getattr(again, attr) - getattr(choreo, attr)).max() <= 1e-12, attr
    assert np.array_equal(again.contact, choreo.contact)


def test_equal_time_keys_with_one_transition_add_no_key_frame(robot, tmp_path):
    path = _edited(tmp_path, "equal_time.pseq", ("maxTransitionTime: 0.2", "maxTransitionTime: 0.4"),
                   ("    time: 1\n    refer:", "    time: 1\n    maxTransitionTime: 0.4\n    refer:"))
    choreo = import_pseq(path, robot)
    assert choreo.times.tolist() == [0.0, 1.0, 2.5] and choreo.transition.tolist() == [0.0, 0.4, 0.5]
    assert _joint(choreo, "r_shoulder_pitch").tolist() == pytest.approx([0.2, -0.6, 0.2])
    assert _joint(choreo, "torso_yaw").tolist() == pytest.approx([0.0, 0.3, 0.0])


def test_equal_time_ikLink_the_later_key_wins(robot, tmp_path):
    waist = ("          translation: [ 0.02, 0, 0.83 ]\n          rotation: [ 1, 0, 0, 0, 1, 0, 0, 0, 1 ]\n"
             "  -\n    time: 1\n    maxTransitionTime: 0.2\n    refer:\n      type: Pose\n      name: \"\"\n"
             "      joints: [ 24 ]\n      q: [ -0.6 ]\n")
    later = waist + ("      ikLinks:\n        -\n          name: pelvis\n          isBaseLink: true\n"
                     "          translation: [ 0.04, 0, 0.83 ]\n          rotation: [ 1, 0, 0, 0, 1, 0, 0, 0, 1 ]\n")
    choreo = import_pseq(_edited(tmp_path, "equal_time.pseq", (waist, later)), robot)
    k = int(np.flatnonzero(choreo.times == 1.0)[0])
    assert choreo.base_pos[k].tolist() == pytest.approx([0.04, 0.0, 0.83])
    # the waist now moves as key 3 says: holds until 0.8 s
    assert choreo.base_pos[k - 1, 0] == 0.0 and choreo.transition[k] == pytest.approx(0.2)
    assert any("ikLink pelvis also keyed by a later key" in n for n in choreo.notes)


def test_keys_that_go_back_in_time_or_share_one_time_are_refused(robot, tmp_path):
    with pytest.raises(InputError, match=r"key 4 \(t = 0.5 s\): time 0.5 s does not increase"):
        import_pseq(_edited(tmp_path, "equal_time.pseq", ("time: 2.5", "time: 0.5")), robot)
    with pytest.raises(InputError, match="the keys must span two times at least"):
        import_pseq(_edited(tmp_path, "equal_time.pseq", ("time: 2.5", "time: 1"), ("time: 0\n", "time: 1\n")), robot)


# ---- rotation matrices ---------------------------------------------------------------------------
def test_nearest_rotation_is_the_polar_factor():
    """Against the polar decomposition by an eigendecomposition, M (M^T M)^(-1/2)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        m = quat_to_matrix(q / np.linalg.norm(q)) + rng.uniform(-1e-3, 1e-3, (3, 3))
        w, v = np.linalg.eigh(m.T @ m)
        polar = m @ (v / np.sqrt(w)) @ v.T
        r = nearest_rotation(m)
        assert np.abs(r - polar).max() < 1e-12
        assert np.abs(r.T @ r - np.eye(3)).max() < 1e-14 and np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)


def test_near_orthonormal_rotations_are_projected(robot):
    choreo = import_pseq(PSEQ / "near_orthonormal.pseq", robot)
    # (0.9801, 0.1987) is 1.00004 times a turn by atan2(0.1987, 0.9801) about z: its nearest rotation
    assert _yaw(choreo.base_quat[1]) == pytest.approx(YAW, abs=1e-12)
    assert np.abs(choreo.base_quat[1][1:3]).max() < 1e-15
    assert any(n.startswith("1 rotation matrices off orthonormal by 1e-06 to 0.001 (largest error 7.77e-05)")
               for n in choreo.notes)
    # the foot's rotation, nine digits (off by 1e-16, not counted above): a pitch of 6.32455532e-05 rad
    raw = np.array([[0.999999998, 0, 6.32455532e-05], [0, 1, 0], [-6.32455532e-05, 0, 0.999999998]])
    assert choreo.foot_quat[1, 0] == pytest.approx(matrix_to_quat(raw), abs=1e-15)


def test_rotations_within_1e6_are_taken_as_written(robot):
    reader = FileReader(Path("x.pseq"), robot)
    c, s = round(math.cos(0.3), 7), round(math.sin(0.3), 7)  # off orthonormal by about 1e-7
    written = [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]
    assert np.array_equal(reader.rotation_matrix(written, "r"), np.reshape(written, (3, 3)))
    assert reader.projected == [] and reader.projection_note() == []


def test_rotations_beyond_1e3_are_refused(tmp_path):
    path = PSEQ / "not_orthonormal.pseq"
    res = hmpc("choreo", "info", path)
    assert_bad_input(res, str(path), "key 1 (t = 1 s): ikLink pelvis rotation is not a rotation matrix "
                                     "(error 0.0045, tolerance 0.001)")


def test_our_yaml_matrix_rotations_are_projected_too(robot, tmp_path):
    frames = [{"time": t, "base": {"pos": [0.0, 0.0, 0.84], "matrix": matrix},
               "left_foot": {"pos": [0.0, 0.08, 0.0], "rpy": [0, 0, 0], "contact": True},
               "right_foot": {"pos": [0.0, -0.08, 0.0], "rpy": [0, 0, 0], "contact": True}}
              for t, matrix in ((0.0, [1, 0, 0, 0, 1, 0, 0, 0, 1]),
                                (1.0, [0.9801, -0.1987, 0, 0.1987, 0.9801, 0, 0, 0, 1]))]
    path = tmp_path / "turn.yaml"
    path.write_text(yaml.safe_dump({"keyframes": frames}))
    choreo = choreography.load(path, robot)
    assert _yaw(choreo.base_quat[1]) == pytest.approx(YAW, abs=1e-12)
    assert len(choreo.notes) == 1 and "projected onto the nearest rotation" in choreo.notes[0]
    frames[1]["base"]["matrix"] = [0.98, -0.21, 0, 0.21, 0.98, 0, 0, 0, 1]
    path.write_text(yaml.safe_dump({"keyframes": frames}))
    with pytest.raises(InputError, match=r"key frame 1 \(t = 1 s\): base matrix is not a rotation matrix"):
        choreography.load(path, robot)


# ---- units and headers ------------------------------------------------------------------------------
def test_degree_units_read_as_radians(robot, tmp_path):
    choreo = import_pseq(PSEQ / "degrees.pseq", robot)
    degrees = {"l_shoulder_pitch": [10, -30, -30], "l_shoulder_roll": [9, 45, 45], "r_shoulder_roll": [-9, -45, -45],
               "torso_yaw": [0, 0, 20]}
    for name, values in degrees.items():
        assert _joint(choreo, name) == pytest.approx([math.radians(v) for v in values], rel=1e-15, abs=0), name
    # the same sequence in radians, converted here, reads alike
    raw = yaml.safe_load((PSEQ / "degrees.pseq").read_text())
    del raw["angle_unit"]
    for ref in raw["refs"]:
        ref["refer"]["q"] = [math.radians(v) for v in ref["refer"]["q"]]
    twin = tmp_path / "radians.pseq"
    twin.write_text(yaml.safe_dump(raw))
    again = import_pseq(twin, robot)
    assert np.abs(again.joints - choreo.joints).max() <= 1e-15
    assert np.array_equal(again.base_pos, choreo.base_pos) and np.array_equal(again.contact, choreo.contact)


@pytest.mark.parametrize("header, fragment", [
    ("formatVersion: 1.0\n", None),
    ("format_version: 2\nangleUnit: radian\n", None),
    ("formatVersion: 3.0\n", "formatVersion 3.0 is not supported (expected 1.0 or 2.0)"),
    ("format_version: '2.0'\n", "format_version '2.0' is not supported"),
    ("angleUnit: grad\n", "angleUnit must be radian or degree, got 'grad'"),
    ("angleUnit: [degree]\n", "angleUnit must be radian or degree, got ['degree']"),
    ("angleUnit: degree\nangle_unit: radian\n", "angleUnit must be radian or degree, got 'degree', 'radian'"),
])
def test_format_headers(robot, tmp_path, header, fragment):
    path = tmp_path / "h.pseq"
    path.write_text(header + (PSEQ / "equal_time.pseq").read_text())
    if fragment is None:
        assert import_pseq(path, robot).n_keyframes == 5
    else:
        with pytest.raises(InputError, match=re.escape(fragment)):
            import_pseq(path, robot)


def test_named_poses_pronun_symbols_and_zero_transitions(robot, tmp_path):
    """An older file's `refer: name` (a pose defined by an earlier key), a lip-sync key and a
    maxTransitionTime of 0 (none, as Choreonoid writes it) read as Choreonoid reads them."""
    path = _edited(tmp_path, "degrees.pseq", ('      name: ""\n      joints: [ 6, 16', '      name: "home"\n'
                                              '      joints: [ 6, 16'),
                   ("    maxTransitionTime: 0.5\n", "    maxTransitionTime: 0\n"))
    path.write_text(path.read_text() + "  -\n    time: 2.5\n    refer: { type: PronunSymbol, name: a }\n"
                                       "  -\n    time: 3\n    maxTransitionTime: 0.5\n    refer: home\n")
    choreo = import_pseq(path, robot)
    assert choreo.times.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert choreo.transition.tolist() == [0.0, 1.0, 1.0, 0.5]  # 0: the whole interval
    assert _joint(choreo, "l_shoulder_pitch")[[0, 3]] == pytest.approx([math.radians(10)] * 2)
    assert _joint(choreo, "torso_yaw").tolist() == pytest.approx([0.0, math.radians(10), math.radians(20), 0.0])
    assert "1 PronunSymbol keys (lip sync) ignored" in choreo.notes
    path.write_text(path.read_text().replace("refer: home", "refer: away"))
    with pytest.raises(InputError, match="'refer' names pose 'away', which no earlier key defines"):
        import_pseq(path, robot)


def test_an_ikLink_without_a_pose_is_ignored_as_Choreonoid_does(robot, tmp_path):
    path = _edited(tmp_path, "equal_time.pseq", ("          translation: [ 0.02, 0, 0.83 ]\n", ""))
    choreo = import_pseq(path, robot)
    assert choreo.base_pos[:, 0].tolist() == [0.0] * 5  # the waist's move at 1 s is gone
    assert any("ikLink pelvis without translation and rotation ignored" in n for n in choreo.notes)


# ---- composition --------------------------------------------------------------------------------------
def test_composition_places_parts_as_configured(robot):
    """tests/data/compose.yaml: equal_time.pseq (0 to 2.5 s), degrees.pseq at 4 s twice as fast,
    near_orthonormal.pseq from its t = 0.5 s, continuing 0.5 s after that. Times by hand."""
    choreo = choreography.load(DATA / "compose.yaml", robot)
    assert choreo.name == "composed"
    assert choreo.times.tolist() == pytest.approx([0, 0.6, 0.8, 1, 2.5, 4, 4.5, 5, 5.5, 6, 7], abs=1e-15)
    assert choreo.transition.tolist() == pytest.approx([0, 0.6, 0.2, 0.2, 0.5, 1.5, 0.5, 0.25, 0.5, 0.5, 1], abs=1e-15)
    # degrees.pseq keeps its angles and its own world poses
    assert _joint(choreo, "l_shoulder_roll")[5:8] == pytest.approx([math.radians(v) for v in (9, 45, 45)])
    assert _joint(choreo, "torso_yaw")[5:8] == pytest.approx([0.0, 0.0, math.radians(20)])
    # near_orthonormal.pseq from 0.5 s: halfway through its first interval, the left foot in the air...
    assert choreo.contact[8].tolist() == [False, True] and choreo.contact[10].tolist() == [True, True]
    # ... turned and shifted to stand where the dancer is: its heading 0 there (yaw / 2 before), the
    # waist's 0.015 m sideways step then turned by -yaw / 2
    assert _yaw(choreo.base_quat[8]) == pytest.approx(0.0, abs=1e-12)
    assert choreo.base_pos[8] == pytest.approx([0.0, 0.0, 0.835], abs=1e-12)
    assert _yaw(choreo.base_quat[9]) == pytest.approx(YAW / 2, abs=1e-12)
    assert choreo.base_pos[9] == pytest.approx([-0.015 * math.sin(YAW / 2), -0.015 * math.cos(YAW / 2), 0.83],
                                               abs=1e-12)
    res = hmpc("choreo", "info", DATA / "compose.yaml", "--json")
    assert res.code == 0, res.stderr
    assert res.json["n_keyframes"] == 11 and res.json["duration"] == pytest.approx(7.0)


def _parts_file(tmp_path: Path, parts, **extra) -> Path:
    for name in ("equal_time.pseq", "degrees.pseq"):
        shutil.copy(PSEQ / name, tmp_path / name)
    path = tmp_path / "parts.yaml"
    path.write_text(yaml.safe_dump({"name": "p", "parts": parts, **extra}))
    return path


def test_composition_a_part_starting_where_the_last_ends_replaces_its_last_key_frame(robot, tmp_path):
    path = _parts_file(tmp_path, ["equal_time.pseq", {"file": "degrees.pseq", "time_offset": 2.5,
                                                      "initial_phase": 1.0}])
    choreo = choreography.load(path, robot)
    assert choreo.times.tolist() == pytest.approx([0, 0.6, 0.8, 1, 2.5, 3.5])
    assert choreo.transition.tolist() == pytest.approx([0, 0.6, 0.2, 0.2, 0.5, 0.5])  # 0.5: its key's own
    assert _joint(choreo, "l_shoulder_pitch")[4] == pytest.approx(math.radians(-30))  # degrees.pseq at its 1 s
    assert any("starts where the parts before it end (2.5 s)" in n for n in choreo.notes)


def test_composition_of_plain_file_names_is_todays_parts(robot, tmp_path):
    """The built-in dance, part1 then part2 as concatenate plays them."""
    whole = choreography.load("dance", robot)
    parts = choreography.concatenate([choreography.load("part1", robot), choreography.load("part2", robot)], 1.0,
                                     name="dance")
    for attr in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat", "contact"):
        assert np.array_equal(getattr(whole, attr), getattr(parts, attr)), attr
    # a mapping that only names its file is the same as the file name
    mapped = choreography.load(_parts_file(tmp_path, ["equal_time.pseq", {"file": "degrees.pseq"}]), robot)
    named = choreography.load(_parts_file(tmp_path, ["equal_time.pseq", "degrees.pseq"]), robot)
    assert np.array_equal(mapped.times, named.times) and np.array_equal(mapped.foot_pos, named.foot_pos)


@pytest.mark.parametrize("parts, extra, fragment", [
    ([{"file": "degrees.pseq", "play_speed": 0}], {}, "part 0 (degrees.pseq): play_speed must be positive, got 0"),
    ([{"file": "degrees.pseq", "play_speed": "fast"}], {}, "play_speed must be a number, got 'fast'"),
    ([{"file": "degrees.pseq", "time_offset": float("nan")}], {}, "time_offset is nan (NaN or inf)"),
    ([{"file": "degrees.pseq", "initial_phase": 2.0}], {}, "initial_phase 2 s is outside its key frames (0 to 2 s"),
    ([{"file": "degrees.pseq", "time_ofset": 1.0}], {}, "part 0: unknown key 'time_ofset'"),
    ([{"time_offset": 1.0}], {}, "part 0: needs one file name ('file' or 'filename')"),
    ([{"file": "degrees.pseq", "filename": "equal_time.pseq"}], {}, "needs one file name"),
    ([3], {}, "part 0: must be a file name or a mapping with 'file'"),
    (["equal_time.pseq", {"file": "degrees.pseq", "time_offset": 2.0}], {},
     "part 1 (degrees.pseq): starts at 2 s, before the parts before it end (2.5 s)"),
    (["missing.pseq"], {}, "part 0 (missing.pseq): no such choreography file"),
    (["parts.yaml"], {}, "a part cannot be the file itself"),
    (["equal_time.pseq"], {"gap": 0}, "'gap' must be a positive number of seconds, got 0"),
    (["equal_time.pseq"], {"gap": 10 ** 400}, "'gap' is too large"),
])
def test_composition_errors_name_the_file_and_part(robot, tmp_path, parts, extra, fragment):
    path = _parts_file(tmp_path, parts, **extra)
    with pytest.raises(InputError) as info:
        choreography.load(path, robot)
    assert str(info.value).startswith(f"{path}: ") and fragment in str(info.value), str(info.value)


def test_a_cycle_of_parts_is_bad_input(robot, tmp_path):
    (tmp_path / "a.yaml").write_text("parts: [b.yaml]\n")
    (tmp_path / "b.yaml").write_text("parts: [a.yaml]\n")
    res = hmpc("choreo", "info", tmp_path / "a.yaml")
    assert_bad_input(res, str(tmp_path / "b.yaml"), "part 0 (a.yaml): it includes a file that includes it")


# ---- peak joint speed -------------------------------------------------------------------------------------
def _finite_difference_peak(choreo, robot, dt: float = 1e-4) -> tuple[float, str]:
    """Peak |d theta / dt| [rad/s] of the whole-body reference's joint angles (the legs by IK) by
    forward differences on a 0.1 ms grid: independent of the rates the reference computes."""
    ref = ReferenceMotion(choreo, robot)
    theta = ref.whole_body(ref.grid(dt, 0.0)).theta
    rates = np.abs(np.diff(theta, axis=0)) / dt
    j = int(np.argmax(rates.max(axis=0)))
    return float(rates[:, j].max()), robot.joint_names[j]


@pytest.mark.parametrize("path", [PSEQ / "near_orthonormal.pseq", REFERENCE / "choreonoid" / "motion" / "boxstep.pseq"],
                         ids=["near_orthonormal", "boxstep"])
def test_peak_joint_speed_counts_the_legs(robot, path):
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    choreo = import_pseq(path, robot)
    assert choreography.max_joint_speed(choreo)[0] < 0.5  # the key-framed joints alone barely move
    speed, joint = choreography.max_joint_speed(choreo, ReferenceMotion(choreo, robot))
    legs = robot.meta.legs["left"] + robot.meta.legs["right"]
    fd_speed, fd_joint = _finite_difference_peak(choreo, robot)
    assert joint in legs and joint == fd_joint
    assert speed == pytest.approx(fd_speed, rel=0.01)  # 1 kHz samples vs 0.1 ms differences


def test_choreo_info_peak_speed_of_a_key_framed_joint_by_hand():
    """equal_time.pseq: the right shoulder moves 0.8 rad in 0.2 s, faster than anything else."""
    res = hmpc("choreo", "info", PSEQ / "equal_time.pseq", "--json")
    assert res.code == 0, res.stderr
    assert res.json["max_joint_speed"] == pytest.approx(4.0, rel=1e-12)
    assert res.json["max_joint_speed_joint"] == "r_shoulder_pitch"
