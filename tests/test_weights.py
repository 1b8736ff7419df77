"""The MPC weights: one complete table per MPC (hmpc.mpc.weights) beside the paper's, the models' validation of a
weight mapping, the weight profile of `hmpc dance --weights` and its one-line errors, and docs/weights.md."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import REPO

from formulations import centroidal as cdm
from formulations.common import complete_weights
from hmpc.cli import main
from hmpc.loop.hybrid import HybridOptions
from hmpc.mpc.cd import CDMPCOptions
from hmpc.mpc.wb import WBMPCOptions
from hmpc.mpc.weights import (
    PAPER_WEIGHTS,
    TABLES,
    WB_WEIGHTS,
    default_weights,
    effective_weights,
    load_weight_profile,
    with_weights,
)

# The departures from the paper, written out by hand from Table I(b) / I(c) and the tuning notes (status.md):
# (ours, the paper's).
DEPARTURES = {
    "cd": {"base_rotation": (5.0, 10.0)},
    "wb": {"com_position": (1000.0, 5.0), "com_velocity": (200.0, 5.0), "angular_momentum": (1000.0, 5.0),
           "base_rotation": (100.0, 5.0), "base_angular_velocity": (20.0, 5.0), "foot_position": (300.0, 5.0),
           "foot_velocity": (20.0, 5.0), "foot_rotation": (100.0, 5.0), "joint_acceleration": (1.0, 100.0),
           "leg_joint_angle": (10.0, 0.0), "joint_limit": (2000.0, 0.0), "foot_force": (60.0, 200.0),
           "foot_moment": (60.0, 200.0)},
}


@pytest.mark.parametrize("mpc", ["cd", "wb"])
def test_tables_are_complete_and_every_departure_says_why(mpc):
    table, paper = TABLES[mpc], PAPER_WEIGHTS[mpc]
    assert list(table) == list(paper)  # every weight of the formulation, in its order
    departed = {name: (w.value, paper[name]) for name, w in table.items() if w.value != paper[name]}
    assert departed == DEPARTURES[mpc]
    for name, w in table.items():
        if name in departed:  # one line of reason, none where the value is the paper's
            assert w.why and "\n" not in w.why and len(w.why) < 200, name
        else:
            assert w.why == "", name
    assert default_weights(mpc) == {name: w.value for name, w in table.items()}
    assert default_weights(mpc) is not default_weights(mpc)  # a new dict each time


def test_options_carry_the_effective_weights():
    assert CDMPCOptions().weights == default_weights("cd") and WBMPCOptions().weights == default_weights("wb")
    opt = HybridOptions()
    opt.cd.weights["time"] = 7.0  # one options' dict is its own
    assert HybridOptions().cd.weights["time"] == 1.0
    weights = effective_weights(HybridOptions.debug())
    assert weights == {"cd": default_weights("cd"), "wb": default_weights("wb")}
    assert json.loads(json.dumps(weights)) == weights  # as summary.json writes and reads them, exactly


def test_models_are_weighted_by_the_complete_mapping(robot):
    """The CD-MPC stage weights by output entry (x then u), against the layout written out by hand."""
    models = cdm.cd_mpc_models(robot.mass, n_substeps=2, weights=default_weights("cd"))
    w = models.stage((True, True)).weights
    x = [10.0] * 9 + [1.0] + [5.0] * 3 + ([10.0] * 3 + [1.0] * 3) * 2  # p v L, t, base rotation, feet
    u = [1.0] + ([1.0] + [100.0] * 5 + [1.0] * 6) * 2  # tau, then per foot lambda, r eta, vel omega
    assert w.tolist() == x + u and models.terminal.weights.tolist() == x
    paper = cdm.cd_mpc_models(robot.mass, n_substeps=2).stage((True, True)).weights  # default: Table I(b)
    assert paper[cdm.X["base_rot"]].tolist() == [10.0] * 3


@pytest.mark.parametrize("change, error", [
    (lambda w: w.pop("time"), r"missing \['time'\]"),
    (lambda w: w.update(com_pos=1.0), r"unknown \['com_pos'\]"),
    (lambda w: w.update(time=-1.0), "not finite numbers ≥ 0: {'time': -1.0}"),
    (lambda w: w.update(time=float("nan")), "not finite numbers"),
    (lambda w: w.update(time=True), "not finite numbers"),
    (lambda w: w.update(time="1"), "not finite numbers"),
])
def test_the_models_refuse_an_incomplete_or_bad_mapping(robot, change, error):
    weights = default_weights("cd")
    change(weights)
    with pytest.raises(ValueError, match=error):
        cdm.cd_mpc_models(robot.mass, n_substeps=2, weights=weights)


def test_complete_weights_keeps_the_tables_order_and_values():
    table = {"a": 1.0, "b": 2.0}
    assert complete_weights(None, table, "X") == table and complete_weights(None, table, "X") is not table
    out = complete_weights({"b": np.float64(0.1), "a": 3}, table, "X")
    assert list(out) == ["a", "b"] and out == {"a": 3.0, "b": 0.1} and type(out["a"]) is float


def test_a_profile_overrides_by_name(tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text("# a profile\ncd:\n  base_rotation: 10\nwb:\n  com_position: 1.5e+3\n  joint_limit: 0\n")
    profile = load_weight_profile(path)
    assert profile == {"cd": {"base_rotation": 10.0}, "wb": {"com_position": 1500.0, "joint_limit": 0.0}}
    opt = with_weights(HybridOptions.debug(), profile)
    assert opt.n_threads == 1 and opt.delay == 0.0 and opt.cd.iterations == CDMPCOptions().iterations
    weights = effective_weights(opt)
    assert weights["cd"] == default_weights("cd") | {"base_rotation": 10.0}
    assert weights["wb"] == default_weights("wb") | {"com_position": 1500.0, "joint_limit": 0.0}
    assert list(weights["wb"]) == list(WB_WEIGHTS)  # the order of the table
    path.write_text("wb:\n  foot_force: 100\n")  # one section only
    assert effective_weights(with_weights(HybridOptions(), load_weight_profile(path)))["cd"] == default_weights("cd")


@pytest.mark.parametrize("text, problem", [
    ("cd:\n  base_rotaton: 1\n", "cd.base_rotaton: unknown CD-MPC weight (did you mean base_rotation?); known: "
                                 "com_position, com_velocity"),
    ("wb:\n  foot_force: abc\n", "wb.foot_force must be a number, got 'abc'"),
    ("wb:\n  foot_force: 1e3\n", "wb.foot_force must be a number, got '1e3'"),  # YAML 1.1: text
    ("wb:\n  foot_force: true\n", "wb.foot_force must be a number, got True"),
    ("wb:\n  foot_force: .nan\n", "wb.foot_force is nan (NaN or inf)"),
    ("wb:\n  foot_force: -2\n", "wb.foot_force is -2: a weight must be >= 0"),
    ("wb: [1, 2]\n", "wb must be a mapping of weight names to numbers, got list"),
    ("mpc:\n  time: 1\n", "unknown section(s) mpc: a weight profile is a mapping {cd: {name: value}, wb:"),
    ("- 1\n", "a weight profile is a mapping {cd: {name: value}, wb: {name: value}}, got list"),
    ("cd: {time: 1\n", "YAML syntax error"),
    ("", "the file is empty"),
])
def test_a_bad_profile_is_one_line_naming_the_file(tmp_path, capsys, text, problem):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    out = tmp_path / "run"
    assert main(["dance", "--weights", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hmpc: error: {path}: ") and err.count("\n") == 1, err
    assert problem in err, err
    assert not out.exists()  # refused before any work


def test_a_missing_profile_is_bad_input(tmp_path, capsys):
    assert main(["dance", "--weights", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == f"hmpc: error: {tmp_path / 'none.yaml'}: no such weight profile file\n"


def _markdown_rows(text: str, heading: str) -> dict[str, list[str]]:
    """The rows of the first table after `heading`, by their first cell."""
    section = text.split(heading, 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and not ln.startswith("| weight")]
    return {cells[0]: cells[1:] for cells in ([c.strip() for c in ln.strip("|").split("|")] for ln in rows)}


@pytest.mark.parametrize("mpc, heading", [("cd", "## CD-MPC"), ("wb", "## WB-MPC")])
def test_docs_list_every_weight_with_its_value_the_papers_and_why(mpc, heading):
    rows = _markdown_rows((REPO / "docs" / "weights.md").read_text(), heading)
    assert list(rows) == list(TABLES[mpc])
    for name, (meaning, ours, paper, why) in rows.items():
        assert meaning and float(ours) == TABLES[mpc][name].value, name
        assert float(re.match(r"[\d.]+", paper).group(0)) == PAPER_WEIGHTS[mpc][name], name
        assert why == TABLES[mpc][name].why, name


def test_the_docs_example_profile_loads(tmp_path):
    text = (REPO / "docs" / "weights.md").read_text()
    path = tmp_path / "example.yaml"
    path.write_text(text.split("```yaml\n", 1)[1].split("```", 1)[0])
    assert load_weight_profile(path) == {"cd": {"base_rotation": 10.0},
                                         "wb": {"com_position": 2000.0, "joint_acceleration": 2.0}}
