"""The WB-MPC problem's stage columns: the C gather (codegen/gather.c) against their numpy definition, bit for bit, on
the plans of whole sequences (the built-in part 1 and our toe and heel sequences, whose rolling feet read the key
frame's rows), at stage times inside, before and beyond each plan's window and the table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.cd import CentroidalMPC
from hmpc.mpc.gather import StageGather, problem_columns
from hmpc.mpc.wb import TARGET_IN, WholeBodyMPC, problem_inputs
from hmpc.rotations import rpy_to_matrix

DATA = Path(__file__).parent / "data" / "choreo"


@pytest.mark.parametrize("name", ["part1", DATA / "toe_step.yaml", DATA / "heel_touch.yaml"])
def test_the_c_gather_is_the_numpy_columns_bit_for_bit(robot, name):
    reference = ReferenceMotion(choreography.load(name, robot), robot)
    cd = CentroidalMPC(reference)
    table, slots = reference.table(), problem_inputs(robot.n_dof)
    gather = StageGather(table, cd.key_times, slots, TARGET_IN)
    rng = np.random.default_rng(0)
    dt, n, compared, rolling = 0.02, 11, 0, 0
    for k in range(cd.n_keyframes - 1):
        plan = cd.solve(k)
        start, end = plan.times[0], plan.times[-1]
        for t0 in [start - 0.1, start, *rng.uniform(start, end, 4), end - 0.05, end + 0.3, table.wb.t[-1] + 0.5]:
            r_bar = rpy_to_matrix(rng.uniform(-0.3, 0.3, 3))
            t = t0 + dt * np.arange(n)
            expected = problem_columns(cd, plan, table, t, r_bar, slots, TARGET_IN)
            got = gather(plan, float(t0), dt, n, r_bar)
            assert got.shape == expected.shape and np.array_equal(got, expected), (k, t0)
            compared += 1
            rolling += bool(np.isin(plan.kinds, ("toe", "heel")).any())
    assert compared >= 8 * (cd.n_keyframes - 1)
    if name != "part1":
        assert rolling > 0  # the key frame's rows are read by a rolling foot


def test_a_problem_reads_the_gathered_columns(robot):
    """`WholeBodyMPC.problem` builds its stages from the gather's columns: its contact flags are the plan's."""
    reference = ReferenceMotion(choreography.load("part1", robot), robot)
    cd = CentroidalMPC(reference)
    wb = WholeBodyMPC(reference, cd)
    plan = cd.solve(0)
    t0 = float(plan.times[0]) + 0.013
    problem = wb.problem(t0, robot.nominal_state(), plan)
    k = plan.interval(wb.stage_times(t0))
    assert np.array_equal(problem.contact, plan.contact[k].astype(bool))
