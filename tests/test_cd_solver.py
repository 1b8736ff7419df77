"""The CD-MPC builds one DDP for a whole dance: its contact modes share their model Functions."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import centroidal as cdm
from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC
from hmpc.solvers import make_solver


@pytest.mark.parametrize("solver", ["cddp", "ddp"])
def test_one_solver_serves_windows_of_different_contact_sequences(robot, solver):
    reference = ReferenceMotion(choreography.load("part1", robot), robot)
    cd = CentroidalMPC(reference, CDMPCOptions(solver=solver))
    keys = range(6)
    plans = [cd.solve(k) for k in keys]
    assert len({tuple(map(tuple, p.contact)) for p in plans}) > 1  # the windows' contact sequences differ
    assert len(cd._solvers) == 1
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
