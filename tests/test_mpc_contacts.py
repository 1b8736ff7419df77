"""Contact kinds in the MPCs: the CD-MPC's CMP regions and rolling feet, the WB-MPC's contact parameters and the
roll of its foot targets about a toe line (tests/data/choreo/toe_step.yaml, our own sequence)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from formulations import contact as wc
from formulations.centroidal import U, X, stage_tail
from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.cd import CentroidalMPC
from hmpc.mpc.wb import WholeBodyMPC
from hmpc.robot.meta import SIDES

TOE_STEP = Path(__file__).parent / "data" / "choreo" / "toe_step.yaml"


@pytest.fixture(scope="module")
def toe_step(robot):
    choreo = choreography.load(TOE_STEP, robot)
    reference = ReferenceMotion(choreo, robot)
    cd = CentroidalMPC(reference)
    return choreo, reference, cd


def _toe_interval(choreo) -> tuple[int, int]:
    """(key frame k, foot i) of the first toe interval that rolls (the foot's pose changes)."""
    kinds = choreo.interval_kinds()
    for k, i in zip(*np.nonzero(kinds == "toe")):
        if not choreo.stance()[k, i]:
            return int(k), int(i)
    raise AssertionError("toe_step has no rolling toe interval")


def test_cd_mpc_rolls_the_foot_and_keeps_its_cmp_on_the_toe_line(robot, toe_step):
    choreo, _, cd = toe_step
    k, i = _toe_interval(choreo)
    side = SIDES[i]
    assert cd.rolling[k, i] and cd.stance[k, i]
    k0 = max(k - 2, 0)
    for j in range(k0 + 1):
        plan = cd.solve(j)
    s = k - plan.k0
    x_max = robot.meta.feet[side].sole[1]
    r = plan.us[s, U[f"{side}_r"]]
    ref = cd.window_reference(plan.k0)
    tail = np.asarray(stage_tail(ref.params[s])[0]).reshape(2, 5)[i]  # this stage's region and heading for the foot
    pitch = ref.x_ref[s, X[f"{side}_rpy"]][1]
    w = wc.LINE_HALF_WIDTH
    np.testing.assert_allclose(tail[:2], [(x_max - w) * np.cos(pitch), (x_max + w) * np.cos(pitch)], atol=1e-12)
    assert tail[4] == pytest.approx(ref.x_ref[s, X[f"{side}_rpy"]][2], abs=0)
    c, sn = np.cos(tail[4]), np.sin(tail[4])
    heading_x = c * r[0] + sn * r[1]
    slack = plan.violation * wc.MOMENT_LENGTH + 1e-12  # the reported violation bounds how far it may be outside
    assert tail[0] - slack <= heading_x <= tail[1] + slack  # the CMP on the toe line's strip
    assert plan.violation < 1e-3
    # the rolling foot moves (pinned feet do not): its planned pose at the next key follows the reference's
    assert np.abs(plan.xs[s + 1, X[f"{side}_rpy"]] - plan.xs[s, X[f"{side}_rpy"]]).max() > 0.05


def test_wb_mpc_targets_roll_about_the_toe_line(robot, toe_step):
    """Over a rolling toe interval the WB-MPC's foot targets turn about the toe line, which stays still in the
    world, and each stage's contact parameters are those of a toe contact at the target pose."""
    choreo, reference, cd = toe_step
    k, i = _toe_interval(choreo)
    side = SIDES[i]
    plan = cd.solve(k)
    wb = WholeBodyMPC(reference, cd)
    t0 = plan.key_time(k) + 0.05
    state = robot.nominal_state()
    problem = wb.problem(t0, state, plan)
    lay = wb.layout
    x_min, x_max, y_min, y_max = robot.meta.feet[side].sole
    lines, pitches = [], []
    for p, ref in zip(problem.ocp.params[:-1], problem.ocp.refs[:-1]):
        if plan.interval(np.array([t0]))[0] != 0:
            break
        rot = p[lay.p[f"R_ref_{side}"]].reshape(3, 3)
        pos = ref[lay.y[f"foot_position_{side}"]] * lay.y_scale[lay.y[f"foot_position_{side}"]]
        lines.append(pos + rot @ np.array([x_max, 0.0, 0.0]))
        pitches.append(np.arcsin(-rot[2, 0]))
        expected = wc.contact_parameters("toe", [0.0, 0.0, 1.0], rot, (x_min, x_max, y_min, y_max),
                                         wc.MIN_FORCE_FRACTION * lay.weight, wb.options.max_friction)
        np.testing.assert_allclose(p[lay.p[f"surface_{side}"]], expected, atol=1e-12)
        assert p[lay.p["contact"]][i] == 1.0
    lines = np.array(lines)
    assert np.ptp(pitches) > 0.01  # the targets turn
    assert np.abs(lines - lines[0]).max() < 1e-6  # about a line that stays still


@pytest.mark.parametrize("surface_mu", [0.5, 2.0])
def test_wb_mpc_friction_is_the_surfaces_within_its_margin(robot, toe_step, surface_mu):
    """The friction pyramids' μ is each contact surface's, at most `WBMPCOptions.max_friction` (below the ground's
    1.0: a force on the edge of the true cone slips)."""
    from dataclasses import replace

    choreo = replace(toe_step[0], friction=np.full_like(toe_step[0].friction, surface_mu))
    reference = ReferenceMotion(choreo, robot)
    cd = CentroidalMPC(reference)
    wb = WholeBodyMPC(reference, cd)
    plan = cd.solve(0)
    problem = wb.problem(plan.key_time(0) + 0.01, robot.nominal_state(), plan)
    mu = np.array([p[wb.layout.p[f"surface_{side}"]][wc.PARAM["friction"]] for p in problem.ocp.params[:-1]
                   for side in SIDES])
    assert wb.options.max_friction == 0.8 and np.all(mu == min(surface_mu, wb.options.max_friction))
