"""Choreographies: our YAML format, Choreonoid .pseq import, contact schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from cli import assert_bad_input, hmpc
from conftest import REFERENCE

from hmpc import choreography
from hmpc.choreography.pseq import import_pseq
from hmpc.errors import InputError

MOTION = REFERENCE / "choreonoid" / "motion"
SHARED_PSEQ = {  # key frames and duration as the files say (counted by hand)
    "mikumiku_intro.pseq": (27, 12.05),
    "mikumiku_1a.pseq": (81, 23.812),
    "boxstep.pseq": (26, 7.0),
}


def _shared(name: str):
    path = MOTION / name
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path


def _frame(t, left_contact=True, right_contact=True, left_x=0.0, joints=None):
    return {
        "time": t,
        "base": {"pos": [0.0, 0.0, 0.85], "rpy": [0.0, 0.0, 0.0]},
        "joints": joints or {"torso_yaw": 0.1 * t, "l_shoulder_pitch": -0.2 * t},
        "left_foot": {"pos": [left_x, 0.08, 0.0 if left_contact else 0.05], "rpy": [0, 0, 0], "contact": left_contact},
        "right_foot": {"pos": [0.0, -0.08, 0.0], "quat": [1, 0, 0, 0], "contact": right_contact},
    }


def _step_doc():
    return {"format": "hmpc-choreography", "version": 1, "name": "step",
            "keyframes": [_frame(0.0), _frame(0.5), _frame(0.8, left_contact=False, left_x=0.05),
                          _frame(1.1, left_x=0.1), _frame(2.0, left_x=0.1)]}


def _write(tmp_path, doc, name="c.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_yaml_load_and_round_trip(tmp_path, robot):
    choreo = choreography.load(_write(tmp_path, _step_doc()), robot)
    assert choreo.n_keyframes == 5 and choreo.duration == 2.0
    assert choreo.contact[:, 0].tolist() == [True, True, False, True, True]
    j = choreo.joint_names.index("torso_yaw")
    assert choreo.joints[:, j] == pytest.approx([0.0, 0.05, 0.08, 0.11, 0.2])
    # a joint no key frame lists keeps the robot's nominal angle
    k = choreo.joint_names.index("l_elbow_pitch")
    assert np.all(choreo.joints[:, k] == robot.nominal_theta()[robot.index["l_elbow_pitch"]])
    out = tmp_path / "again.yaml"
    choreo.save(out)
    again = choreography.load(out, robot)
    for attr in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat", "contact"):
        assert np.array_equal(getattr(again, attr), getattr(choreo, attr)), attr


def test_contact_schedule_and_lift_offs(tmp_path, robot):
    choreo = choreography.load(_write(tmp_path, _step_doc()), robot)
    assert choreo.lift_offs() == [("left", 0.5)]
    phases = choreo.contact_phases()
    assert phases["left"] == [{"start": 0.0, "end": 0.5, "stance": True}, {"start": 0.5, "end": 1.1, "stance": False},
                              {"start": 1.1, "end": 2.0, "stance": True}]
    assert phases["right"] == [{"start": 0.0, "end": 2.0, "stance": True}]


def test_parts_play_in_turn(tmp_path, robot):
    _write(tmp_path, _step_doc(), "a.yaml")
    _write(tmp_path, _step_doc(), "b.yaml")
    whole = choreography.load(_write(tmp_path, {"name": "both", "parts": ["a.yaml", "b.yaml"], "gap": 0.5}), robot)
    assert whole.n_keyframes == 10 and whole.duration == pytest.approx(4.5)
    assert whole.times[5] == pytest.approx(2.5) and whole.transition[5] == pytest.approx(0.5)
    # one step in each part, and one in the gap: part b starts with the left foot back at x = 0
    assert whole.lift_offs() == [("left", 0.5), ("left", 2.0), ("left", 3.0)]


def _damaged(key, value, frame=2):
    def damage(doc):
        target = doc["keyframes"][frame]
        for part in key[:-1]:
            target = target[part]
        target[key[-1]] = value
        return doc
    return damage


@pytest.mark.parametrize("damage, fragment", [
    (_damaged(("time",), 0.4), "does not increase"),
    (_damaged(("joints",), {"no_such_joint": 0.1}), "unknown joint 'no_such_joint'"),
    (_damaged(("joints",), {"l_knee": 0.1}), "is a leg joint"),
    (_damaged(("base", "pos"), [0.0, 0.85]), "has 2 numbers, expected 3"),
    (_damaged(("joints",), {"torso_yaw": float("nan")}), "NaN or inf"),
    (_damaged(("base", "pos"), [0.0, float("inf"), 0.85]), "NaN or inf"),
    (_damaged(("right_foot", "quat"), [1.0, 0.01, 0.0, 0.0]), "not a rotation"),
    (_damaged(("base",), {"pos": [0, 0, 0.85], "matrix": [1, 0, 0, 0, 1, 0, 0, 0, 1.001]}), "not a rotation"),
    (_damaged(("right_foot", "pos"), [0.0, -0.08, 0.01]), "in contact but not on the ground"),
    (_damaged(("right_foot", "rpy"), [0.1, 0.0, 0.0]), "needs exactly one of rpy, quat or matrix"),
    (_damaged(("time",), "soon"), "time must be a number"),
])
def test_bad_yaml_is_reported_with_file_and_key_frame(tmp_path, robot, damage, fragment):
    path = _write(tmp_path, damage(_step_doc()))
    with pytest.raises(InputError) as info:
        choreography.load(path, robot)
    text = str(info.value)
    assert fragment in text and str(path) in text and "key frame 2" in text and "\n" not in text


def test_a_foot_the_leg_cannot_reach_is_bad_input(tmp_path):
    doc = _step_doc()
    doc["keyframes"][3]["left_foot"]["pos"] = [0.5, 0.08, 0.0]  # half a metre ahead of the hip
    path = _write(tmp_path, doc)
    assert_bad_input(hmpc("choreo", "check", path), str(path), "key frame 3", "left leg cannot reach")


def test_bad_yaml_via_cli(tmp_path):
    path = _write(tmp_path, _damaged(("time",), 0.4)(_step_doc()))
    assert_bad_input(hmpc("choreo", "check", path), str(path), "key frame 2", "does not increase")
    path.write_text("keyframes: [ {time: 0")
    assert_bad_input(hmpc("choreo", "info", path), str(path), "YAML syntax error")


# ---- Choreonoid .pseq ------------------------------------------------------------------
def _independent_lift_offs(path) -> int:
    """Count lift-offs from the raw file: per foot link (ikLinks marked isTouching
    somewhere), a touching listing followed by a non-touching one, or by a touching one
    more than 5 mm / 0.02 rad away (a step with no key in the air); a touching listing that
    a step reaches and that the foot leaves at once (before 0.05 s, the minimum contact
    duration: the next listing's maxTransitionTime fills the whole interval) is no contact."""
    refs = yaml.safe_load(path.read_text())["refs"]
    listings: dict[str, list] = {}
    for ref in refs:
        for link in ref["refer"].get("ikLinks", []):
            listings.setdefault(link["name"], []).append(
                (bool(link.get("isTouching")), np.array(link["translation"]), np.array(link["rotation"]).reshape(3, 3),
                 float(ref["time"]), float(ref.get("maxTransitionTime") or 0.0)))

    def moved(a, b) -> bool:
        angle = math.acos(min(1.0, (np.trace(a[2].T @ b[2]) - 1.0) / 2.0))
        return np.linalg.norm(b[1] - a[1]) >= 0.005 or angle >= 0.02

    count = 0
    for seq in listings.values():
        if not any(listing[0] for listing in seq):
            continue
        touching = [listing[0] for listing in seq]
        for j in range(1, len(seq) - 1):
            a, b, c = seq[j - 1], seq[j], seq[j + 1]
            leaves = c[3] - (c[4] if 0.0 < c[4] < c[3] - b[3] else c[3] - b[3])
            if b[0] and (not a[0] or moved(a, b)) and (not c[0] or moved(b, c)) and leaves - b[3] < 0.05:
                touching[j] = False
        for j, (a, b) in enumerate(zip(seq, seq[1:])):
            count += touching[j] and (not touching[j + 1] or moved(a, b))
    return count


@pytest.mark.parametrize("name", sorted(SHARED_PSEQ))
def test_shared_pseq_imports(tmp_path, robot, name):
    path = _shared(name)
    choreo = import_pseq(path, robot)
    n_keys, duration = SHARED_PSEQ[name]
    assert choreo.n_keyframes == n_keys
    assert choreo.duration == pytest.approx(duration, abs=1e-12)
    assert len(choreo.lift_offs()) == _independent_lift_offs(path)
    # every touching key puts its sole flat on the ground
    assert np.all(np.abs(choreo.foot_pos[..., 2][choreo.contact]) == 0.0)
    # the round trip .pseq -> YAML -> load keeps every key frame
    res = hmpc("choreo", "import", path, "-o", tmp_path / "out.yaml", "--json")
    assert res.code == 0, res.stderr
    assert res.json["n_keyframes"] == n_keys
    again = choreography.load(tmp_path / "out.yaml", robot)
    for attr in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat"):
        assert np.max(np.abs(getattr(again, attr) - getattr(choreo, attr))) <= 1e-9, attr
    assert np.array_equal(again.contact, choreo.contact)


@pytest.mark.parametrize("name", sorted(SHARED_PSEQ))
def test_shared_pseq_need_no_merging_or_projection(robot, name):
    """Their keys have distinct times and their rotations are within 1e-6 of orthonormal: the
    rules for equal times and near-orthonormal rotations leave them as they read before, one key
    frame per key (checked against the raw file)."""
    path = _shared(name)
    refs = yaml.safe_load(path.read_text())["refs"]
    choreo = import_pseq(path, robot)
    assert choreo.times.tolist() == [float(r["time"]) for r in refs]
    assert not any("merged" in n or "projected" in n for n in choreo.notes), choreo.notes


def test_mikumiku_1a_figures(robot):
    choreo = import_pseq(_shared("mikumiku_1a.pseq"), robot)
    # the independent count above, written down: 21 touching keys left, one of them (the right foot at 4.291 s)
    # reached by a slide and left at once, no contact (the minimum contact duration 0.05 s)
    assert len(choreo.lift_offs()) == 20
    # the file's key at 2.2 s has maxTransitionTime 0.2 s after a key at 2.0 s: the whole interval;
    # the key at 2.94 s has 0.34 s after a key at 2.6 s: the whole interval too
    k = int(np.flatnonzero(np.isclose(choreo.times, 2.2))[0])
    assert choreo.transition[k] == pytest.approx(0.2) and choreo.transition[k + 2] == pytest.approx(0.34)
    # a key whose maxTransitionTime is shorter than its interval holds, then moves
    short = choreo.transition[1:] < np.diff(choreo.times) - 1e-9
    assert short.any()


SMALL_PSEQ = """\
type: PoseSeq
name: ""
targetBody: "test"
refs:
  -
    time: 0
    refer:
      type: Pose
      joints: [ 6, 16 ]
      q: [ 0.0, 0.2 ]
      ikLinks:
        - {name: BASE, index: 0, isBaseLink: true, translation: [0, 0, 0.85], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
        - {name: LF, index: 1, translation: [0, 0.08, 0.104], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1], isTouching: true}
        - {name: RF, index: 2, translation: [0, -0.08, 0.104], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1], isTouching: true}
  -
    time: 1.0
    maxTransitionTime: 0.25
    refer:
      type: Pose
      joints: [ 6 ]
      q: [ 0.4 ]
      ikLinks:
        - {name: LF, index: 1, translation: [0.1, 0.08, 0.15], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
  -
    time: 2.0
    refer:
      type: Pose
      joints: [ 16 ]
      q: [ 0.6 ]
      ikLinks:
        - {name: BASE, index: 0, isBaseLink: true, translation: [0.1, 0, 0.85], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
        - {name: LF, index: 1, translation: [0.2, 0.08, 0.104], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1], isTouching: true}
"""


def test_sparse_pseq_semantics(tmp_path, robot):
    path = tmp_path / "small.pseq"
    path.write_text(SMALL_PSEQ)
    choreo = import_pseq(path, robot)
    ty, sp = choreo.joint_names.index("torso_yaw"), choreo.joint_names.index("l_shoulder_pitch")
    assert choreo.joints[:, ty] == pytest.approx([0.0, 0.4, 0.4])  # held after its last key
    assert choreo.joints[:, sp] == pytest.approx([0.2, 0.4, 0.6])  # interpolated through the key not listing it
    assert choreo.transition[1] == 0.25 and choreo.transition[2] == 1.0
    assert choreo.contact.tolist() == [[True, True], [False, True], [True, True]]
    # the foot link pose becomes the sole pose (0.104 m below the ankle on this robot)
    assert choreo.foot_pos[1, 0] == pytest.approx([0.1, 0.08, 0.046])
    assert choreo.base_pos[1] == pytest.approx([0.05, 0.0, 0.85])
    assert choreo.lift_offs() == [("left", 0.75)]  # held until maxTransitionTime before the key


@pytest.mark.parametrize("damage, fragment", [
    (lambda t: t[: len(t) // 2], "YAML"),
    (lambda t: "", "empty"),
    (lambda t: None, "binary"),
    (lambda t: t.replace("time: 2.0", "time: 0.5"), "does not increase"),
    (lambda t: t.replace("q: [ 0.0, 0.2 ]", "q: [ 0.0 ]"), "'q' has 1 values for 2 joints"),
    (lambda t: t.replace("joints: [ 6, 16 ]", "joints: [ 6, 99 ]"), "joint id 99"),
    (lambda t: t.replace("q: [ 0.4 ]", "q: [ .nan ]"), "NaN or inf"),
    (lambda t: t.replace("translation: [0.1, 0, 0.85], rotation: [1, 0, 0", "translation: [0.1, 0, 0.85], "
                         "rotation: [2, 0, 0"), "not a rotation matrix"),
    (lambda t: t.replace("type: PoseSeq", "type: Motion"), "not a Choreonoid pose sequence"),
])
def test_bad_pseq(tmp_path, damage, fragment):
    path = tmp_path / "bad.pseq"
    text = damage(SMALL_PSEQ)
    if text is None:
        path.write_bytes(bytes(range(256)) * 4)
    else:
        path.write_text(text)
    res = hmpc("choreo", "import", path, "-o", tmp_path / "out.yaml")
    assert_bad_input(res, str(path))
    assert fragment in res.stderr


def test_unknown_choreography_name():
    assert_bad_input(hmpc("choreo", "info", "no_such_dance"), "unknown choreography")


def test_a_folder_named_like_a_builtin_does_not_shadow_it(tmp_path, monkeypatch):
    (tmp_path / "dance").mkdir()  # e.g. the output folder of an earlier run
    (tmp_path / "steps").mkdir()
    monkeypatch.chdir(tmp_path)
    builtin = choreography.choreography_dir() / "dance.yaml"
    assert choreography.resolve_choreography("dance") == builtin == choreography.resolve_choreography(None)
    with pytest.raises(InputError, match="a folder, not a choreography file"):
        choreography.resolve_choreography("steps")


def test_documented_example_loads(tmp_path, robot):
    from conftest import REPO

    text = (REPO / "docs" / "choreography.md").read_text()
    example = text.split("```yaml\n")[1].split("```")[0]
    path = tmp_path / "hello.yaml"
    path.write_text(example)
    choreo = choreography.load(path, robot)
    assert choreo.n_keyframes == 4 and choreo.transition[2] == 0.3
    assert choreo.lift_offs() == [("left", pytest.approx(1.2))]


def test_tempo_divides_key_times_and_transitions(robot):
    from cli import assert_bad_input, hmpc

    from hmpc import choreography as ch

    c = ch.load("dance", robot)
    assert c.at_tempo(1.0) is c
    half = c.at_tempo(0.5)  # half speed: every interval twice as long, the first key frame in place
    assert half.tempo == 0.5 and half.times[0] == c.times[0]
    assert np.diff(half.times) == pytest.approx(2.0 * np.diff(c.times), rel=1e-15)
    assert half.transition == pytest.approx(2.0 * c.transition, rel=1e-15)
    assert np.array_equal(half.joints, c.joints) and np.array_equal(half.foot_pos, c.foot_pos)
    assert half.at_tempo(2.0).times == pytest.approx(c.times, rel=1e-15) and half.at_tempo(2.0).tempo == 1.0
    with pytest.raises(ValueError, match="tempo must be a positive number"):
        c.at_tempo(0.0)
    info = hmpc("choreo", "info", "dance", "--tempo", "2", "--json").json
    assert info["tempo"] == 2.0 and info["duration"] == pytest.approx(c.duration / 2.0, rel=1e-12)
    for bad in ("0", "-1", "x", "nan"):
        assert_bad_input(hmpc("choreo", "check", "dance", "--tempo", bad), "--tempo must be a positive number")
