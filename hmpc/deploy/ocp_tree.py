"""The C tree of any `hmpc.ocp.OCP` (a user's own problem): the generated C of its models, the DDP's functions of
them and our DDP in C, with a Makefile whose `make test` checks it all without Python.

`write_ocp_tree(ocp, out, name="unicycle")` solves `ocp` with the Python `DDP` and writes, with the writer of
the robot tree (`hmpc.deploy.tree.write_families`; same files, header, Makefile and content-hash cache), the
functions NAME_dynamics, NAME_output, NAME_terminal_output, NAME_linearization, NAME_rollout,
NAME_terminal_linearization and NAME_terminal_cost. Its reference.txt checks every function at `CASES` points
of that solution (the state, input and parameters of stages spread over the horizon), a short DDP solve near
them (as for a robot's models) and the whole OCP solved in C from the same initial guess: `make test` passes
when the C DDP reaches the Python DDP's status and iterations, and its trajectories, gains and cost within
codegen/test_main.c's tolerances.

The tree holds one stage model: every stage must share its dynamics and output Functions and its constraint
(`model_key`; stages may differ in their data). Box bounds are not part of the tree (the DDP ignores them).

An OCP with constraints (`hmpc.ocp.Constraint`) is solved by the DDP's augmented Lagrangian: then the tree's
model and DDP functions are those of its inner models (`hmpc.solvers.ddp.augmented`: parameters (p, lambda, rho),
outputs (y, r_c)), sampled at the solution's multipliers and penalty, beside NAME_constraint and
NAME_terminal_constraint (the h of the stage and terminal constraints, on the model's own parameters), and the
whole OCP is solved again in C by `hmpc_ddp_solve_al` (a `ddp_al` check: the same status, inner and outer
iterations, trajectories, cost and multipliers as the Python DDP).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmpc.deploy.tree import (
    CASES,
    DeployResult,
    Family,
    Sample,
    TreeInfo,
    constrained_ddp_block,
    ddp_block,
    tree_stamp,
    write_families,
)
from hmpc.ocp import OCP
from hmpc.solvers.ddp import DDP, AugmentedLagrangian, DDPOptions, model_key


def ocp_family(ocp: OCP, name: str, xs: np.ndarray, us: np.ndarray, cases: int = CASES) -> Family:
    """The models of `ocp` as the tree family `name`, sampled at `cases` stages spread over the horizon of the
    trajectories (xs (N+1, nx), us (N, nu)) with those stages' parameters (the terminal's: its own)."""
    stage, terminal, n = ocp.stages[0], ocp.terminal, ocp.N
    stages = sorted({int(k) for k in np.linspace(0, n - 1, min(cases, n)).round()})
    samples = [Sample(np.asarray(xs[k], float), np.asarray(us[k], float), np.asarray(ocp.params[k], float),
                      np.asarray(ocp.params[n], float)) for k in stages]
    sizes = {"N": n, "NX": stage.nx, "NU": stage.nu, "NP": stage.npar, "NY": stage.ny, "NP_N": terminal.npar,
             "NY_N": terminal.ny}
    return Family(name, stage, terminal, samples, sizes)


def write_ocp_tree(ocp: OCP, out: Path | str, *, name: str = "ocp", options: DDPOptions | None = None,
                   xs_init: np.ndarray | None = None, us_init: np.ndarray | None = None, compile_check: bool = True,
                   jobs: int | None = None) -> DeployResult:
    """Write (or keep, when unchanged) the C tree of `ocp` in `out`; see the module docstring.

    name: the C prefix of its functions (an identifier). options: of the DDP solve that `make test` repeats in
    C (default `DDPOptions()`), from (xs_init, us_init) (default: x0 at every stage, zero inputs).
    compile_check: run `make -j<jobs> test` (RuntimeError if it fails). ValueError for an OCP of several stage
    models or a name that is no C identifier; InputError for an `out` that holds something else.
    """
    if not (name.isidentifier() and name.isascii()):
        raise ValueError(f"write_ocp_tree: the name {name!r} is not a C identifier")
    if ocp.N == 0 or any(model_key(s) != model_key(ocp.stages[0]) for s in ocp.stages):
        raise ValueError("write_ocp_tree: the stages must share one stage model's dynamics and output Functions")
    tree_stamp(out)  # a bad `out` fails before the solve
    options = options or DDPOptions()
    n, nx, nu = ocp.N, ocp.nx, ocp.stages[0].nu
    xs0 = np.tile(np.asarray(ocp.x0, float), (n + 1, 1)) if xs_init is None else np.reshape(xs_init, (n + 1, nx))
    us0 = np.zeros((n, nu)) if us_init is None else np.reshape(us_init, (n, nu))
    sol = DDP(ocp, options).solve(xs0, us0)
    family = ocp_family(ocp, name, sol.xs, sol.us)
    if ocp.has_constraints:  # the inner problem's functions, with the constraints' beside them
        al = AugmentedLagrangian(ocp)
        lam0, rho0 = al.start(None, None, options.rho0)
        block = constrained_ddp_block(name, ocp, al.inner_ocp(ocp, lam0, rho0), options, rho0, xs0, us0, sol)
        family = ocp_family(al.inner_ocp(ocp, sol.info["multipliers"], sol.info["rho"]), name, sol.xs, sol.us)
        family.extras = {kind: m.constraint.function for kind, m in
                         (("constraint", ocp.stages[0]), ("terminal_constraint", ocp.terminal)) if m.constraint}
        family.sizes |= {"NC": ocp.stages[0].nc, "NC_N": ocp.terminal.nc}
    else:
        block = ddp_block(name, ocp, options, xs0, us0, sol)
    info = TreeInfo(name, f"OCP {name}", "the model functions of its stage and terminal", (
        f"Generated C of the functions a DDP needs for the OCP {name} ({n} stages of one stage model;",
        f"{name}_*), and hmpc's DDP solver in C, written by hmpc.deploy.ocp_tree.write_ocp_tree. Building and",
        "testing need GNU make and a C99 compiler only: no Python. Besides the checks below, `make test`",
        "solves the whole OCP in C from the initial guess Python solved it from (the last ddp check).",
    ))
    key = Path(__file__).read_bytes() + "\n".join(block).encode()  # the samples are rows of the solution
    return write_families(out, [family], info, compile_check=compile_check, jobs=jobs, extra_reference=block,
                          key=key)
