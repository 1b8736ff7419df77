"""The CD-MPC builds one solver for a whole dance: its contact modes share their model Functions."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import centroidal as cdm
from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC
from hmpc.mpc.wb import WBMPCOptions, WholeBodyMPC
from hmpc.robot.state import RobotState
from hmpc.solvers import make_solver


@pytest.mark.parametrize("solver", ["cddp", "ddp"])
def test_one_solver_serves_windows_of_different_contact_sequences(robot, solver):
    reference = ReferenceMotion(choreography.load("part1", robot), robot)
    cd = CentroidalMPC(reference, CDMPCOptions(solver=solver))
    keys = range(6)
    assert cd.solver is None
    plans, solvers = [], set()
    for k in keys:
        plans.append(cd.solve(k))
        solvers.add(id(cd.solver))
    assert len({tuple(map(tuple, p.contact)) for p in plans}) > 1  # the windows' contact sequences differ
    assert len(solvers) == 1 and cd.solver.name == solver  # one solver, given each window by set_problem
    # the last window again, by a solver built for its own stage models, from the same guess and data
    k = keys[-1]
    ref = cd.window_reference(k)
    x0 = plans[-2].xs[1]
    ocp = cdm.cd_mpc_ocp(cd.models, ref, x0)
    assert len({id(s) for s in ocp.stages}) > 1  # the models of several contact modes
    xs_init = np.concatenate([plans[-2].xs[1:], ref.x_ref[-1:]])
    us_init = np.concatenate([plans[-2].us[1:], ref.u_ref[-1:]])
    own = make_solver(ocp, solver).solve(xs_init, us_init, max_iter=cd.options.iterations, tol=cd.options.tol)
    assert own.iterations == plans[-1].iterations  # the same functions and arithmetic: the same numbers
    assert np.array_equal(own.xs, plans[-1].xs) and np.array_equal(own.us, plans[-1].us)



def test_wb_mpc_takes_its_tolerance_from_its_options_and_twins_its_solver_per_thread(robot):
    """WBMPCOptions.tol (default 1e-10, far below what 2 iterations reach) is the tolerance of every solve: a
    tolerance the initial guess meets already stops the solve at 0 iterations. The threads' solvers are for_thread
    twins of the first: the same compiled C library."""
    reference = ReferenceMotion(choreography.load("part1", robot), robot)
    cd = CentroidalMPC(reference)
    plan = cd.solve(0)
    pose = reference.whole_body(np.array([0.3]))
    state = RobotState(pose.base_pos[0], pose.base_quat[0], pose.theta[0])  # the reference pose at rest
    wb = WholeBodyMPC(reference, cd)
    assert WBMPCOptions().tol == 1e-10
    assert wb.solve(0.3, state, plan).iterations == wb.options.iterations == 2
    loose = WholeBodyMPC(reference, cd, WBMPCOptions(tol=1e12)).solve(0.3, state, plan)
    assert loose.iterations == 0 and loose.ok
    wb.prepare_threads(range(3), wb.problem(0.3, state, plan).ocp)
    solvers = [wb.solver(i) for i in range(3)]
    assert len({id(s) for s in solvers}) == 3 and solvers[0] is wb.solver()
    assert all(s.name == "cddp" and s.library == solvers[0].library for s in solvers)
