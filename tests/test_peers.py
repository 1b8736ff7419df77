"""`hmpc bench peers`: both statements of each problem have the same cost (Crocoddyl's own calc against our OCP at
random trajectories), and our C DDP and Crocoddyl's solvers reach the same optimum (skipped without the peers
extra)."""

from __future__ import annotations

import numpy as np
import pytest
from cli import hmpc

from hmpc.study import peers

croc = pytest.importorskip("crocoddyl", reason="the peers extra: pip install -e '.[peers]'")


@pytest.mark.parametrize("problem", [peers.unicycle(20), peers.dense_lq(8, 4, 5)], ids=["unicycle", "dense-lq"])
def test_both_statements_have_the_same_cost(problem):
    """At random trajectories (off the dynamics: Crocoddyl's calc sums the running and terminal costs alone)."""
    shooting = problem.crocoddyl(croc)
    ocp = problem.ocp
    rng = np.random.default_rng(3)
    for _ in range(3):
        xs = rng.normal(size=(ocp.N + 1, ocp.stages[0].nx))
        us = rng.normal(size=(ocp.N, ocp.stages[0].nu))
        theirs = shooting.calc(list(xs), list(us))
        assert ocp.cost(xs, us) - problem.cost_offset == pytest.approx(theirs, rel=1e-12)


def test_hmpc_and_crocoddyl_reach_the_same_optimum():
    result = peers.bench_peers(repeat=2, only=[peers.unicycle(20), peers.dense_lq(8, 4, 5)])
    assert result["same_optimum"]
    for row in result["problems"]:
        assert row["hmpc"]["converged"] and row["SolverDDP"]["converged"] and row["SolverFDDP"]["converged"]
        assert row["SolverDDP"]["ratio"] > 0 and row["hmpc"]["median_ms"] > 0
    lq = result["problems"][1]
    assert lq["hmpc"]["iterations"] == 1  # Gauss-Newton on a linear-quadratic problem is Newton: one step
    assert lq["flops_per_pass"] == peers.riccati_flops(8, 4, 12, 5) and lq["flop_bound_ms"] > 0
    assert "same optimum" in peers.peers_text(result)


def test_riccati_flops_count():
    """One stage of nx 2, nu 1, ny 3 by hand: LᵀL 2·3·9, V A and Aᵀ(VA) 4·8, Bᵀ(VA) 2·4, VB and Bᵀ(VB) 2·4 + 2·2,
    Cholesky 1/3, K 2·2, V 2·4."""
    assert peers.riccati_flops(2, 1, 3, 1) == pytest.approx(54 + 32 + 8 + 8 + 4 + 1 / 3 + 4 + 8)


def test_repeat_must_be_positive():
    res = hmpc("bench", "peers", "--repeat", 0)
    assert res.code == 2 and "--repeat must be at least 1" in res.stderr
