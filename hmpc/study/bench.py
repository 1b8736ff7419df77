"""`hmpc bench`: the solvers on CD-MPC and WB-MPC instances of a dance, and the MPC timing along it.

`bench_solvers` takes instances from the dance and solves each with every back-end to tolerance:

* CD: the CD-MPC's own windows (`CentroidalMPC.window_reference`) at key frames spread over the
  dance, from the reference guess (x_ref, u_ref). The initial state is, by default (`cd_start="mpc"`),
  the one the CD-MPC meets in the dance: the state its previous plan predicted for the key frame (the
  CD-MPC is run along the dance up to the last instance). `cd_start="reference"` starts from the
  reference state x_ref[0] instead; that state does not follow the closed-form centroidal dynamics
  (L = 0, the interpolated CoM velocity), and in some windows the optimum then squeezes the first
  intervals to the least-duration rows (tau >= `CDMPCOptions.min_duration_ratio` of the key interval):
  Ipopt and FATROP stop there, while the DDP, whose augmented Lagrangian has no bounds, can fail to
  converge and go on to tau < 0 (time running backwards) and a lower cost: a gap that is a property of
  those instances (tests/test_bench.py, key frame 53), not of the MPC's own starts (`cd_start="mpc"`).
* WB: WB-MPC problems (`WholeBodyMPC.problem`) in the middle of the same key-frame intervals, from
  the CD-MPC's plan of that window and the reference state at that time, perturbed by a seeded random
  offset so that the problems are not solved by the guess; the guess is the state held with the
  reference wrenches (`WholeBodyMPC.initial_guess` without a warm start). The WB models have no bounds.

Each instance comes in two variants (`VARIANTS`, `problem_name`): the MPC's own OCP with its constraints (problems
`cd`: each stance foot's CMP offset in the CoP region of its contact kind; `wb`: the contact wrenches unilateral, in
the friction pyramid, with their CoP in the sole or on the toe / heel line, zero when free), and the same instance
(initial state, references, guess) with the models built without them (`cd-unconstrained`, `wb-unconstrained`).
Active constraints need the right instances: along the built-in dance (flat feet) the CMP rows never bind at the
CD-MPC's optimum, the wrench rows do in some WB-MPC problems; a choreography with toe or heel contacts
(tests/data/choreo/toe_step.yaml, `keys`) makes the CMP rows of the toe line bind (`active_rows`).

Every (instance, back-end) pair is solved twice from the same guess (the first run pays for loading and
first-touch work; a first run over `RETIME_S` is timed itself), the second is timed, to convergence: the DDPs'
augmented Lagrangian with up to `MAX_OUTER` outer iterations of `MAX_ITER` inner ones each, constraint_tol 1e-8
(not the MPCs' real-time few); FATROP from mu 1e-3 to tol 1e-6 (`FATROP_MU_INIT`, `BACKEND_TOL`: why). Cost,
defects and constraint violation are evaluated by the OCP itself (`OCP.cost`, `OCP.defects`,
`OCP.constraint_violation`: the max over the rows of their distance outside the bounds, in the rows' normalized
units), so every back-end is judged the same way; the cost gap is relative to the lowest cost of the instance
(same problem) among the feasible solutions (defects and violation within tolerance). Ipopt and FATROP enforce
the models' input bounds; the DDP does not, but the CD dynamics mask the pinned inputs (their optimum is the
reference, 0), so where no other bound is active the optima agree; every record carries its bound
violation and the number of active (not pinned) bounds.

`bench_mpc` runs the MPCs on the hybrid controller's schedule (`run_mpcs`, `HybridSchedule`), without
the simulator: the CD-MPC at every key frame switch (warm-started from its previous plan, its stance feet where
that plan put them) and the WB-MPC
every 20 ms (its step, the delay of the staggered threads) from the perturbed reference state,
warm-started from the previous solution. It reports the solve times, where the time goes, and the two-thread speed-up of
the C DDP; all of it for the MPCs with their constraints (the defaults, their real-time augmented Lagrangian:
`CDMPCOptions.outer_iterations`, `WBMPCOptions.outer_iterations`) and, along the same schedule and states, the solve
times without them (`cmp_constraints=False`, `duration_constraints=False`, `wrench_constraints=False`), the ratio
constrained / unconstrained
(issue 12's target: at most 1.5) and the violations of the constrained solves.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import casadi as ca
import numpy as np

from formulations import centroidal as cdm
from hmpc.choreography.model import Choreography
from hmpc.choreography.reference import ReferenceMotion, ReferenceTable
from hmpc.mpc.cd import CDMPCOptions, CDPlan, CentroidalMPC
from hmpc.mpc.schedule import HybridSchedule, SolveRecord, WBStart
from hmpc.mpc.wb import WBMPCOptions, WBSolution, WholeBodyMPC
from hmpc.native.build import BoundCall
from hmpc.ocp import OCP, Solution
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_exp, quat_multiply
from hmpc.solvers import SOLVERS, DDPOptions, NLPOptions, make_solver
from hmpc.solvers.ddp import AugmentedLagrangian
from hmpc.timing import threads_speedup

GAP_TOL = 1e-4  # accepted relative cost gap between back-ends
DEFECT_TOL = 1e-6  # accepted max |defect|
SOLVE_TOL = 1e-8  # every back-end's tolerance
MAX_ITER = 500  # per inner solve (with constraints: per outer iteration of the DDPs' augmented Lagrangian)
MAX_OUTER = 50  # the DDPs' outer iterations (a solver comparison: to convergence, not the MPCs' real-time few)
VIOLATION_TOL = 1e-6  # accepted max constraint violation (normalized rows: 1e-6 of the weight, 0.1 um of CoP)
# an inequality row within this of a bound (normalized units) is active: the interior-point back-ends stop with their
# active rows 1e-7 to 1e-6 inside the bound (their final barrier), the augmented Lagrangian on it
ACTIVE_TOL = 1e-5
# FATROP on the constrained instances: from its default barrier start it takes hundreds of iterations or fails (on a
# CD-MPC window with a toe contact, 500 iterations and a cost 14 % above Ipopt's), and near the optimum it stalls at
# a dual infeasibility of ~1e-7 (its bounds are relaxed by ~1e-8, tests/test_constraints.py), so tol 1e-8 is out of
# its reach: it starts at mu 1e-3 and stops at 1e-6, where its cost agrees with Ipopt's to ~1e-10 (measured)
FATROP_MU_INIT = 1e-3
BACKEND_TOL = {"fatrop": 1e-6}  # the back-ends' tolerances where not SOLVE_TOL
VARIANTS = ("constrained", "unconstrained")  # the instance sets of each problem: the MPC's OCP with, without
SEED = 0
# a first solve longer than this [s] is the one timed, not solved again: loading and first touch take up to about a
# second (measured, Ipopt on a WB-MPC problem at key frame 74: 6.0 s first, 4.7 s second; without its constraints, and
# FATROP, equal), a few % of such a solve (FATROP's 500 iterations on the constrained one: 60 s, doubled by a second)
RETIME_S = 10.0
PERTURBATION = {"pos": 0.005, "rot": 0.01, "theta": 0.01, "vel": 0.02, "omega": 0.05, "dtheta": 0.05}  # SI


# ---------------------------------------------------------------- helpers


def machine_info() -> dict:
    """CPU model, cores, Python and library versions."""
    model = ""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        model = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), "")
    except OSError:
        pass
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model or platform.processor(), "cores": os.cpu_count(), "usable_cores": affinity,
            "machine": platform.machine(), "python": platform.python_version(), "casadi": ca.__version__,
            "numpy": np.__version__, "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def key_frames(choreo: Choreography, n: int) -> list[int]:
    """n key frames spread over the dance (the middle of n equal parts of its key-frame intervals)."""
    n_intervals = choreo.n_keyframes - 1
    return sorted({int((i + 0.5) * n_intervals / n) for i in range(n)})


def perturbed_state(table: ReferenceTable, t: float, rng: np.random.Generator, scale: float = 1.0) -> RobotState:
    """The reference state at time t with a seeded random offset of `PERTURBATION` (times scale)."""
    wb, _ = table.at(t)
    p = {k: scale * v for k, v in PERTURBATION.items()}
    n = wb.theta.shape[1]
    quat = quat_multiply(quat_exp(p["rot"] * rng.standard_normal(3)), wb.base_quat[0])
    return RobotState(wb.base_pos[0] + p["pos"] * rng.standard_normal(3), quat,
                      wb.theta[0] + p["theta"] * rng.standard_normal(n),
                      wb.base_vel[0] + p["vel"] * rng.standard_normal(3),
                      wb.base_omega[0] + p["omega"] * rng.standard_normal(3),
                      wb.dtheta[0] + p["dtheta"] * rng.standard_normal(n))


def cd_chain(cd: CentroidalMPC, keys: list[int]) -> dict[int, tuple[np.ndarray, CDPlan]]:
    """Run the CD-MPC from key frame 0 to max(keys) as in the dance; for each key k of `keys`, the
    initial state of its window (the previous plan's prediction; x_ref[0] at k = 0) and its plan."""
    out, prev = {}, None
    for k in range(max(keys) + 1):
        x0 = cd.window_reference(k).x_ref[0].copy() if prev is None else prev.xs[1].copy()
        prev = cd.solve(k)
        if k in keys:
            out[k] = (x0, prev)
    return out


def active_bounds(ocp: OCP, us: np.ndarray, tol: float = 1e-6) -> int:
    """How many input bounds that are not pins (lower < upper) hold with equality (within tol) in us."""
    count = 0
    for k, s in enumerate(ocp.stages):
        if s.u_bounds is not None:
            lo, hi = s.u_bounds
            free = lo < hi
            count += int(np.sum(free & ((np.abs(us[k] - lo) <= tol) | (np.abs(us[k] - hi) <= tol))))
    return count


def bound_violation(ocp: OCP, xs: np.ndarray, us: np.ndarray) -> float:
    """Largest violation of the models' box bounds by (xs, us) (0 inside or without bounds)."""
    worst = 0.0
    pairs = [(s.u_bounds, us[k]) for k, s in enumerate(ocp.stages)] + \
            [(s.x_bounds, xs[k]) for k, s in enumerate(ocp.stages)] + [(ocp.terminal.x_bounds, xs[-1])]
    for bounds, v in pairs:
        if bounds is not None:
            worst = max(worst, float(np.max(bounds[0] - v, initial=0.0)), float(np.max(v - bounds[1], initial=0.0)))
    return worst


_JACOBIANS: dict[int, tuple[ca.Function, ca.Function]] = {}  # id(constraint Function) -> (it, dh/d(x, u))


def _constraint_jacobian(f: ca.Function) -> ca.Function:
    """dh/dx and (stage) dh/du of a constraint Function h(x, u, p) or h(x, p), built once per Function."""
    if id(f) not in _JACOBIANS or _JACOBIANS[id(f)][0] is not f:
        out = f.name_out(0)
        wrt = [f"jac:{out}:{f.name_in(i)}" for i in range(f.n_in() - 1)]
        _JACOBIANS[id(f)] = (f, f.factory(f"{f.name()}_jac_xu", f.name_in(), wrt))
    return _JACOBIANS[id(f)][1]


def active_rows(ocp: OCP, xs: np.ndarray, us: np.ndarray, tol: float = ACTIVE_TOL) -> int:
    """How many inequality rows of the constraints (lower < upper) lie within tol of a finite bound at (xs, us)
    and depend on (x, u) there (a nonzero row of dh/d(x, u)): the rows of a contact flag 0 (identically 0, and on
    their bound 0) do not count, nor do the equality rows (lower = upper, active by definition)."""
    count = 0
    models = [*ocp.stages, ocp.terminal]
    for k, (m, h) in enumerate(zip(models, ocp.constraint_values(xs, us))):
        if h is None:
            continue
        c = m.constraint
        at = (c.lower < c.upper) & ((np.abs(h - c.lower) <= tol) | (np.abs(h - c.upper) <= tol))
        if not at.any():
            continue
        args = (xs[k], us[k], ocp.params[k]) if k < ocp.N else (xs[k], ocp.params[k])
        jac = _constraint_jacobian(c.function)(*args)  # one block (terminal: dh/dx) or (dh/dx, dh/du)
        jac = np.hstack([np.asarray(j) for j in (jac if isinstance(jac, tuple) else (jac,))])
        count += int(np.sum(at & (np.abs(jac).max(axis=1) > 0.0)))
    return count


def _stats(ms: list[float]) -> dict:
    a = np.asarray(ms, dtype=float)
    return {"mean_ms": float(a.mean()), "max_ms": float(a.max()), "median_ms": float(np.median(a))}


# ---------------------------------------------------------------- solver comparison


@dataclass
class Instance:
    """One OCP of the benchmark with its initial guess; `structure` groups instances one solver can serve."""

    problem: str  # "cd" | "cd-unconstrained" | "wb" | "wb-unconstrained" (`problem_name`)
    index: int
    label: str
    ocp: OCP
    xs: np.ndarray
    us: np.ndarray
    structure: tuple


def problem_name(kind: str, variant: str) -> str:
    """The name of an instance set: the MPC kind ("cd" | "wb") for its own, constrained OCPs, and
    "<kind>-unconstrained" for the same instances without constraints (variant, one of VARIANTS)."""
    return kind if variant == "constrained" else f"{kind}-{variant}"


def cd_instances(cd: CentroidalMPC, keys: list[int], chain: dict | None = None) -> list[Instance]:
    """The CD-MPC windows of `cd` (its models: with or without the CMP constraints) at key frames `keys` from
    their reference guess; the initial state from `chain` (`cd_chain`: the CD-MPC's own) or, without one, the
    reference state x_ref[0]."""
    name = problem_name("cd", "constrained" if cd.options.cmp_constraints else "unconstrained")
    out = []
    for i, k in enumerate(keys):
        ref = cd.window_reference(k)
        ocp = cdm.cd_mpc_ocp(cd.models, ref, None if chain is None else chain[k][0])
        out.append(Instance(name, i, f"key frame {k} (t = {cd.key_times[k]:.2f} s)", ocp, ref.x_ref.copy(),
                            ref.u_ref.copy(), tuple(id(s) for s in ocp.stages)))
    return out


def wb_instances(wb: WholeBodyMPC, table: ReferenceTable, keys: list[int], chain: dict,
                 seed: int = SEED) -> list[Instance]:
    """WB-MPC problems of `wb` (with or without its wrench constraints) in the middle of the intervals after key
    frames `keys`, from the CD-MPC plans of `chain` (see the module docstring)."""
    name = problem_name("wb", "constrained" if wb.options.wrench_constraints else "unconstrained")
    times = wb.reference.choreo.times
    out = []
    for i, k in enumerate(keys):
        t = float(0.5 * (times[k] + times[k + 1]))
        state = perturbed_state(table, t, np.random.default_rng([seed, i]))
        problem = wb.problem(t, state, chain[k][1])
        xs, us = wb.initial_guess(problem, t, None)
        out.append(Instance(name, i, f"t = {t:.3f} s (key frame {k})", problem.ocp, xs, us,
                            tuple(id(s) for s in problem.ocp.stages)))
    return out


def bench_options(name: str) -> DDPOptions | NLPOptions | None:
    """The back-end's options in the comparison: the DDPs' augmented Lagrangian with MAX_OUTER outer iterations
    (solved to convergence); Ipopt's defaults; FATROP from the barrier parameter FATROP_MU_INIT, at its tolerance
    `BACKEND_TOL` (see there)."""
    if name in ("ddp", "cddp"):
        return DDPOptions(max_outer=MAX_OUTER)
    if name == "fatrop":
        return NLPOptions(tol=BACKEND_TOL["fatrop"], plugin_options={"mu_init": FATROP_MU_INIT})
    return None


def solve_instances(instances: list[Instance], solvers: tuple[str, ...], tol: float = SOLVE_TOL,
                    max_iter: int = MAX_ITER) -> list[dict]:
    """Solve every instance with every back-end (one solver per back-end and structure); one record each."""
    built: dict[tuple, object] = {}
    records = []
    for inst in instances:
        for name in solvers:
            start = time.perf_counter()
            key = (name, inst.structure)
            new = key not in built
            if new:  # one built solver per back-end at a time: an NLP of the WB-MPC holds about 1.5 GB
                for old in [k for k in built if k[0] == name]:
                    del built[old]
                built[key] = make_solver(inst.ocp, name, bench_options(name))
            solver = built[key]
            solver.set_problem(inst.ocp)
            own_tol = BACKEND_TOL.get(name, tol)
            sol: Solution = solver.solve(inst.xs, inst.us, max_iter=max_iter, tol=own_tol)  # loading, first touch
            setup_s = time.perf_counter() - start
            if sol.time_s < RETIME_S:
                sol = solver.solve(inst.xs, inst.us, max_iter=max_iter, tol=own_tol)  # timed warm
            else:
                setup_s -= sol.time_s
            records.append({
                "problem": inst.problem, "instance": inst.index, "label": inst.label, "solver": name, "tol": own_tol,
                "constrained": inst.ocp.has_constraints,
                "time_ms": 1e3 * sol.time_s, "iterations": int(sol.iterations),
                "outer_iterations": int(sol.info.get("outer_iterations", 1)),
                "cost": inst.ocp.cost(sol.xs, sol.us),
                "max_defect": float(np.abs(inst.ocp.defects(sol.xs, sol.us)).max()),
                "constraint_violation": inst.ocp.constraint_violation(sol.xs, sol.us) + 0.0,  # (no -0.0)
                "active_rows": active_rows(inst.ocp, sol.xs, sol.us),
                "bound_violation": bound_violation(inst.ocp, sol.xs, sol.us),
                "active_bounds": active_bounds(inst.ocp, sol.us),
                "converged": bool(sol.converged),
                "status": str(sol.info.get("status", sol.info.get("return_status"))),
                "setup_s": setup_s if new else 0.0,
            })
    for problem, index in {(r["problem"], r["instance"]) for r in records}:
        group = [r for r in records if (r["problem"], r["instance"]) == (problem, index)]
        feasible = [r["cost"] for r in group if r["max_defect"] <= DEFECT_TOL
                    and r["constraint_violation"] <= VIOLATION_TOL] or [r["cost"] for r in group]
        best = min(feasible)
        for r in group:
            r["cost_rel_gap"] = max(0.0, (r["cost"] - best) / max(abs(best), 1e-300))
    return records


def summarize(records: list[dict]) -> list[dict]:
    """One row per (problem, solver): the fields of DESIGN §10 and, beside them, whether the instances carry
    constraints, their max violation and the median count of active inequality rows at the solutions, the
    setup time, bound violation and active bounds."""
    rows = []
    for problem in dict.fromkeys(r["problem"] for r in records):
        for solver in dict.fromkeys(r["solver"] for r in records if r["problem"] == problem):
            rs = [r for r in records if (r["problem"], r["solver"]) == (problem, solver)]
            times = [r["time_ms"] for r in rs]
            rows.append({
                "problem": problem, "solver": solver, "instances": len(rs),
                "time_ms_median": float(np.median(times)), "time_ms_max": float(np.max(times)),
                "iterations_median": float(np.median([r["iterations"] for r in rs])),
                "cost_rel_gap": max(r["cost_rel_gap"] for r in rs),
                "max_defect": max(r["max_defect"] for r in rs),
                "converged": all(r["converged"] for r in rs),
                "constrained": all(r["constrained"] for r in rs),
                "constraint_violation": max(r["constraint_violation"] for r in rs),
                "active_rows_median": float(np.median([r["active_rows"] for r in rs])),
                "outer_iterations_median": float(np.median([r["outer_iterations"] for r in rs])),
                "bound_violation": max(r["bound_violation"] for r in rs),
                "active_bounds": max(r["active_bounds"] for r in rs),
                "setup_s": sum(r["setup_s"] for r in rs),
            })
    return rows


def row_passed(row: dict) -> bool:
    """A row's solutions converged, closed their defects and constraints, and agree with the best cost."""
    return (row["converged"] and row["cost_rel_gap"] <= GAP_TOL and row["max_defect"] <= DEFECT_TOL
            and row["constraint_violation"] <= VIOLATION_TOL)


def bench_solvers(robot: Robot, choreo: Choreography, problems: tuple[str, ...] = ("cd", "wb"),
                  solvers: tuple[str, ...] = SOLVERS, instances: int = 5, out: Path | None = None,
                  seed: int = SEED, keys: list[int] | None = None, cd_start: str = "mpc",
                  variants: tuple[str, ...] = VARIANTS) -> dict:
    """Solve `instances` CD and/or WB problems of the dance (at `key_frames`, or at the key frames `keys`)
    with each back-end to tolerance, each in the `variants` (the MPC's own OCP, with its constraints, and the same
    instance without: `problem_name`); rows per (problem, solver), the per-instance records, the machine;
    with `out`, write solvers.json, solvers.md and solvers.png there. See the module docstring."""
    unknown = (set(problems) - {"cd", "wb"}) | (set(solvers) - set(SOLVERS)) | (set(variants) - set(VARIANTS))
    if unknown or not variants:
        raise ValueError(f"bench_solvers: unknown problem, solver or variant {sorted(unknown)}")
    if cd_start not in ("mpc", "reference"):
        raise ValueError(f"bench_solvers: cd_start must be 'mpc' or 'reference', not {cd_start!r}")
    if keys is None and instances < 1:
        raise ValueError("bench_solvers: need at least one instance")
    start = time.perf_counter()
    reference = ReferenceMotion(choreo, robot)
    cd = CentroidalMPC(reference, CDMPCOptions())
    keys = key_frames(choreo, instances) if keys is None else sorted(set(int(k) for k in keys))
    if not keys or keys[0] < 0 or keys[-1] > choreo.n_keyframes - 2:
        raise ValueError(f"bench_solvers: key frames must lie in 0 .. {choreo.n_keyframes - 2}")
    chain = cd_chain(cd, keys) if ("wb" in problems or cd_start == "mpc") else None
    todo: list[Instance] = []
    for variant in variants:
        on = variant == "constrained"
        cd_v = cd if on else CentroidalMPC(reference, CDMPCOptions(cmp_constraints=False, duration_constraints=False))
        if "cd" in problems:
            todo += cd_instances(cd_v, keys, chain if cd_start == "mpc" else None)
        if "wb" in problems:
            todo += wb_instances(WholeBodyMPC(reference, cd, WBMPCOptions(wrench_constraints=on)), reference.table(),
                                 keys, chain, seed)
    todo.sort(key=lambda inst: (("cd", "wb").index(inst.problem[:2]), inst.problem))  # cd, cd-..., wb, wb-...
    chain_s = time.perf_counter() - start
    records = solve_instances(todo, tuple(solvers))
    rows = summarize(records)
    result = {
        "rows": rows, "instances": records, "key_frames": keys, "cd_start": cd_start, "choreography": choreo.name,
        "tolerances": {"solver_tol": SOLVE_TOL, "backend_tol": BACKEND_TOL, "max_iter": MAX_ITER,
                       "max_outer": MAX_OUTER, "cost_rel_gap": GAP_TOL, "max_defect": DEFECT_TOL,
                       "constraint_violation": VIOLATION_TOL, "active": ACTIVE_TOL},
        "passed": all(row_passed(r) for r in rows),
        "machine": machine_info(), "setup_s": chain_s, "wall_s": time.perf_counter() - start,
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "solvers.json").write_text(json.dumps(result, indent=2))
        (out / "solvers.md").write_text(solvers_markdown(result))
        solvers_figure(records, out / "solvers.png")
        result["files"] = [str(out / n) for n in ("solvers.json", "solvers.md", "solvers.png")]
    return result


def solvers_markdown(result: dict) -> str:
    """The rows and the per-instance records as Markdown tables."""
    m, tol = result["machine"], result["tolerances"]
    load = m.get("load_average")
    lines = [
        "# Solver benchmark", "",
        f"{m['cpu']}, {m['cores']} cores (load {', '.join(f'{v:.2f}' for v in load) if load else 'unknown'}); "
        f"Python {m['python']}, CasADi {m['casadi']}. Choreography {result.get('choreography', '?')}, key frames "
        f"{', '.join(map(str, result['key_frames']))}. Every back-end at tol {tol['solver_tol']:g}"
        f"{''.join(f' ({k}: {v:g})' for k, v in tol.get('backend_tol', {}).items())}, max_iter "
        f"{tol['max_iter']} (the DDPs: per outer iteration, at most {tol.get('max_outer', 1)}); accepted: cost gap "
        f"≤ {tol['cost_rel_gap']:g}, defects ≤ {tol['max_defect']:g}, constraint violation ≤ "
        f"{tol.get('constraint_violation', 0.0):g} (normalized rows). {'PASSED' if result['passed'] else 'FAILED'}.",
        "", "Problems: `cd`, `wb` the MPCs' own OCPs with their constraints (CMP offsets in their CoP regions; "
        "contact wrenches: unilateral, friction pyramid, CoP region, zero when free); `-unconstrained` the same "
        "instances without. Active rows: inequality rows within "
        f"{tol.get('active', ACTIVE_TOL):g} of a bound at the solution (median over the instances).", "",
        "| problem | solver | instances | time median [ms] | time max [ms] | iterations median | outer median | "
        "cost gap | max defect | constraint violation | active rows median | bound violation | active bounds | "
        "converged | setup [s] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for r in result["rows"]:
        lines.append(f"| {r['problem']} | {r['solver']} | {r['instances']} | {r['time_ms_median']:.2f} | "
                     f"{r['time_ms_max']:.2f} | {r['iterations_median']:g} | {r['outer_iterations_median']:g} | "
                     f"{r['cost_rel_gap']:.1e} | {r['max_defect']:.1e} | {r['constraint_violation']:.1e} | "
                     f"{r['active_rows_median']:g} | {r['bound_violation']:.1e} | {r['active_bounds']} | "
                     f"{'yes' if r['converged'] else 'NO'} | {r['setup_s']:.1f} |")
    lines += ["", f"## Instances (CD-MPC initial state: {result['cd_start']})", "",
              "| problem | instance | solver | time [ms] | iterations | outer | cost | cost gap | max defect | "
              "constraint violation | active rows | bound violation | status |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in result["instances"]:
        lines.append(f"| {r['problem']} | {r['label']} | {r['solver']} | {r['time_ms']:.2f} | {r['iterations']} | "
                     f"{r['outer_iterations']} | {r['cost']:.10g} | {r['cost_rel_gap']:.1e} | {r['max_defect']:.1e} | "
                     f"{r['constraint_violation']:.1e} | {r['active_rows']} | {r['bound_violation']:.1e} | "
                     f"{r['status']} |")
    return "\n".join(lines) + "\n"


def solvers_figure(records: list[dict], path: Path) -> None:
    """Solve time, cost and cost gap per instance and solver, one row of panels per problem (Agg, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    problems = list(dict.fromkeys(r["problem"] for r in records))
    fig = Figure(figsize=(14, 3.6 * len(problems)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(problems), 3, squeeze=False)
    for row, problem in zip(axes, problems):
        rs = [r for r in records if r["problem"] == problem]
        instances = sorted({r["instance"] for r in rs})
        names = list(dict.fromkeys(r["solver"] for r in rs))
        width = 0.8 / len(names)
        by = {(r["instance"], r["solver"]): r for r in rs}
        for j, name in enumerate(names):
            x = np.arange(len(instances)) + (j - (len(names) - 1) / 2) * width
            got = [by[(i, name)] for i in instances]
            row[0].bar(x, [r["time_ms"] for r in got], width, label=name)
            row[1].bar(x, [r["cost"] for r in got], width, label=name)
            row[2].bar(x, [max(r["cost_rel_gap"], 1e-17) for r in got], width, label=name)
        row[2].axhline(GAP_TOL, color="k", ls="--", lw=0.8, label=f"accepted {GAP_TOL:g}")
        titles = ("solve time [ms]", "cost", "relative cost gap to the best (0 drawn at 1e-17)")
        for ax, title in zip(row, titles):
            ax.set_title(f"{problem}: {title}")
            ax.set_yscale("log")
            ax.set_xticks(np.arange(len(instances)), [str(i) for i in instances])
            ax.set_xlabel("instance")
        row[0].legend(fontsize=8)
        row[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


# ---------------------------------------------------------------- MPC timing


def _best_ms(fn, repeat: int = 20) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return 1e3 * best


def _c_call(library: Path, name: str, args: tuple) -> Callable[[], int]:
    """A call of the generated function `name` of `library` on fixed inputs, with its buffers bound once
    (so a timing sees the C function and a ctypes call, about a microsecond, not the set-up of CFunction)."""
    f = ca.external(name, str(library))
    inputs = [np.ascontiguousarray(a, dtype=float).ravel() for a in args]
    return BoundCall(library, name, inputs, [np.empty(f.nnz_out(i)) for i in range(f.n_out())], release_gil=True)


def solver_parts_ms(ocp: OCP, xs: np.ndarray, us: np.ndarray, tol: float = 1e-10) -> dict:
    """Where a C DDP iteration goes, per horizon [ms] (best of several runs): the generated model functions
    (one linearization, dynamics and output Jacobians of all N stages, and one rollout of all N stages, with
    the first stage's data) and the dense linear algebra of an iteration (Gauss-Newton products and the
    Riccati pass: a solve with max_iter 0, one linearization and one backward pass, minus the linearization).
    With constraints the generated functions are those of the augmented Lagrangian's inner models, called with the
    inner data (multipliers 0, the first penalty), and the solve makes one outer iteration."""
    solver = make_solver(ocp, "cddp", DDPOptions(max_outer=1))
    nx, nu = ocp.nx, ocp.stages[0].nu
    if ocp.has_constraints:
        al = AugmentedLagrangian(ocp)
        inner = al.inner_ocp(ocp, [None if n == 0 else np.zeros(n) for n in al.nc], DDPOptions().rho0)
    else:
        inner = ocp
    p, r, w = inner.params[0], inner.refs[0], inner.weights[0]
    lin = _c_call(solver.library, "cddp_lin_0", (xs[0], us[0], p, r, w))
    roll = _c_call(solver.library, "cddp_roll_0", (xs[0], xs[0], us[0], np.zeros(nu), np.zeros(nu * nx),
                                                   np.zeros(nx), p, r, w, np.ones(1)))

    def horizon(f):
        return lambda: [f() for _ in range(ocp.N)]

    out = {"linearization_ms": _best_ms(horizon(lin)), "rollout_ms": _best_ms(horizon(roll))}
    first = _best_ms(lambda: solver.solve(xs, us, max_iter=0, tol=tol))
    out["algebra_ms"] = max(first - out["linearization_ms"], 0.0)
    return out


@dataclass
class MPCRun:
    """`run_mpcs`' measurements: the schedule (its `records`: every solve, in order; `applied`: the last
    WB-MPC solution that succeeded), and per CD-MPC solve its wall time [ms] (window, OCP, solver) and shortest
    planned interval [s], the contact sequences planned, per WB-MPC solve the times [ms] its problem and its
    initial guess take to build (timed apart from the solve, and from each other), and the last WB-MPC solve's (t,
    state, plan, problem, xs, us)."""

    schedule: HybridSchedule
    cd_wall_ms: list[float] = field(default_factory=list)
    cd_tau_min: list[float] = field(default_factory=list)
    contact_sequences: set[tuple] = field(default_factory=set)
    wb_problem_ms: list[float] = field(default_factory=list)
    wb_guess_ms: list[float] = field(default_factory=list)
    last: tuple | None = None


def run_mpcs(wb: WholeBodyMPC, table: ReferenceTable, end: float, wb_period: float = 0.02,
             seed: int = SEED) -> MPCRun:
    """The CD-MPC and WB-MPC of `wb` (`wb.cd`) from the dance's start to `end` [s] on the hybrid schedule
    (`HybridSchedule`: the CD-MPC at every key frame switch, one WB-MPC thread every `wb_period`, each solution
    applied at once and warm-starting the next) without the simulator: each WB-MPC solve starts from the reference
    state of `table` perturbed (`perturbed_state`, seeded), drawn on the grid start + i wb_period. The CD-MPC plans
    from its previous plan with the stance feet where that plan put them (`CentroidalMPC.solve` without measured
    soles), as in the closed loop, where a foot in stance stays put and the soles it measures at a switch are the
    previous plan's footsteps within about a millimetre (median 1.0 mm, max 5.6 mm over the first 12 s of the
    built-in dance). Reading the soles of the perturbed state instead (a perturbation drawn anew for every solve)
    moved the stance soles by about a centimetre at every CD-MPC solve (converged fraction 0.13), and those of the
    unperturbed reference state by up to 7 cm where the plans' footsteps leave the reference's (0.58)."""
    cd = wb.cd
    t_start = float(cd.key_times[0])
    run = MPCRun(HybridSchedule(cd, n_threads=1, update_period=wb_period, delay=0.0))
    schedule, rng = run.schedule, np.random.default_rng(seed)

    def solve_cd(k: int) -> CDPlan:
        t0 = time.perf_counter()
        plan = cd.solve(k)  # the stance soles where the previous plan put them
        run.cd_wall_ms.append(1e3 * (time.perf_counter() - t0))
        run.cd_tau_min.append(float(np.min(np.diff(plan.times))))
        run.contact_sequences.add(tuple(map(tuple, plan.contact)))
        return plan

    def solve_wb(state: RobotState, job: WBStart) -> WBSolution:
        t, plan, warm = job.start, schedule.plan, schedule.applied
        t0 = time.perf_counter()  # the Python part of a WB-MPC solve, timed apart
        problem = wb.problem(t, state, plan)
        t1 = time.perf_counter()
        xs, us = wb.initial_guess(problem, t, warm)
        run.wb_problem_ms.append(1e3 * (t1 - t0))
        run.wb_guess_ms.append(1e3 * (time.perf_counter() - t1))
        run.last = (t, state, plan, problem, xs, us)
        return wb.solve(t, state, plan, warm)

    for t in t_start + wb_period * np.arange(int(np.floor((end - t_start) / wb_period + 1e-9)) + 1):
        state = perturbed_state(table, float(t), rng)
        schedule.advance(float(t), solve_cd, partial(solve_wb, state))
    return run


def _solves(records: list[SolveRecord], kind: str) -> tuple[list[float], list[int], list[bool], list[float]]:
    """Solve times [ms], iterations, successes and constraint violations of the records of `kind` ("cd" | "wb"),
    in order."""
    rs = [r for r in records if r.kind == kind]
    return [r.solve_ms for r in rs], [r.iterations for r in rs], [r.ok for r in rs], [r.violation for r in rs]


def unconverged(iterations: list[int], ok: list[bool], violation: list[float], limits: list[int],
                constraint_tol: float) -> dict:
    """Why the solves that did not converge stopped, as counts: `iteration_limit` (they ran their limit, `limits`
    per solve: the CD-MPC's first solve has `first_iterations`),
    `constraints_unmet` (stopped before it with a constraint violation above `constraint_tol`, in the normalized
    rows: the inner solve converged, the multipliers were not), `stalled` (stopped before it otherwise: the line
    search or the regularization gave up)."""
    out = {"iteration_limit": 0, "constraints_unmet": 0, "stalled": 0}
    for it, good, v, limit in zip(iterations, ok, violation, limits):
        if not good:
            out["iteration_limit" if it >= limit else "constraints_unmet" if v > constraint_tol else "stalled"] += 1
    return out


def mpc_options(constrained: bool = True) -> tuple[CDMPCOptions, WBMPCOptions]:
    """The MPCs `bench_mpc` times: CD-MPC of 15 intervals and 20 iterations, WB-MPC of 10 steps and 2 iterations,
    with their constraints (the defaults: CMP offsets, contact wrenches) or without."""
    return (CDMPCOptions(horizon=15, iterations=20, cmp_constraints=constrained,
                         duration_constraints=constrained),
            WBMPCOptions(horizon=10, iterations=2, wrench_constraints=constrained))


def run_figures(run: MPCRun, cd_opt: CDMPCOptions, wb_opt: WBMPCOptions, wb_period: float) -> tuple[dict, dict]:
    """The CD-MPC's and the WB-MPC's figures of `run` (`run_mpcs`): solves, iterations, times [ms] (mean, max,
    median), the CD-MPC's converged fraction, the WB-MPC's first solve (which builds its solver, apart) and
    problem building (means: `build_ms`, the problem and its initial guess; `problem_ms` and `guess_ms` apart),
    and the violation of their constraints at the solutions (normalized rows:
    median, 95th percentile, max; 0 without constraints); why the CD-MPC's unconverged solves stopped
    (`unconverged`)."""
    (cd_ms, cd_its, cd_ok, cd_v), (wb_ms, wb_its, wb_ok, wb_v) = (_solves(run.schedule.records, kind)
                                                                  for kind in ("cd", "wb"))
    if len(wb_ms) < 2:
        raise ValueError("bench_mpc: too short a run for two WB-MPC solves")

    def violation(v: list[float]) -> dict:
        return {"violation_median": float(np.median(v)), "violation_p95": float(np.percentile(v, 95)),
                "violation_max": float(np.max(v))}

    cd = {"horizon": cd_opt.horizon, "iterations": cd_opt.iterations, "constrained": cd_opt.cmp_constraints,
          "outer_iterations": cd_opt.outer_iterations, "solves": len(cd_ms),
          "iterations_mean": float(np.mean(cd_its)), "converged_fraction": float(np.mean(cd_ok)),
          "unconverged": unconverged(cd_its, cd_ok, cd_v, [cd_opt.iteration_limit(i == 0) for i in range(len(cd_its))],
                                     cd_opt.constraint_tol),
          **_stats(cd_ms),
          "tau_min": float(np.min(run.cd_tau_min)), **violation(cd_v)}
    wb = {"horizon": wb_opt.horizon, "iterations": wb_opt.iterations, "constrained": wb_opt.wrench_constraints,
          "outer_iterations": wb_opt.outer_iterations, "solves": len(wb_ms) - 1, "period_s": wb_period,
          "ok_share": float(np.mean(wb_ok[1:])), **_stats(wb_ms[1:]), "first_ms": wb_ms[0],
          "problem_ms": float(np.mean(run.wb_problem_ms[1:])),  # the problem (reference, re-timing, scaling)
          "guess_ms": float(np.mean(run.wb_guess_ms[1:])),  # its initial guess (the warm start)
          "build_ms": float(np.mean(np.add(run.wb_problem_ms[1:], run.wb_guess_ms[1:]))),
          **violation(wb_v[1:])}
    return cd, wb


def constraint_cost(with_: dict, without: dict, target: float = 1.5) -> dict:
    """An MPC's solve time with its constraints over its time without (`run_figures` of both): the ratios of the
    means, medians and maxima, and whether the mean's meets `target` (issue 12: at most 1.5)."""
    ratio = {f"ratio_{s}": with_[f"{s}_ms"] / without[f"{s}_ms"] for s in ("mean", "median", "max")}
    return {**ratio, "target": target, "met": bool(ratio["ratio_mean"] <= target)}


def bench_mpc(robot: Robot, choreo: Choreography, seconds: float | None = None, out: Path | None = None,
              wb_period: float = 0.02, seed: int = SEED, thread_solves: int = 40) -> dict:
    """CD-MPC (15 intervals, 20 iterations) at every key frame and WB-MPC (10 steps, 2 iterations) every
    `wb_period` over the first `seconds` of the dance (default: all), warm-started along it; see the module
    docstring. Times as the controller records them (`CDPlan.solve_ms`: the solver; `WBSolution.solve_ms`:
    problem building and solver); the first WB-MPC solve, which builds its solver, is reported apart.
    With `out`, write mpc.json there."""
    start_wall = time.perf_counter()
    reference = ReferenceMotion(choreo, robot)
    cd_opt, wb_opt = mpc_options(constrained=True)
    cd = CentroidalMPC(reference, cd_opt)
    wb = WholeBodyMPC(reference, cd, wb_opt)
    times = choreo.times
    end = times[-1] if seconds is None else min(times[0] + seconds, times[-1])
    if not end > times[0]:
        raise ValueError("bench_mpc: need a positive number of seconds")
    run = run_mpcs(wb, reference.table(), end, wb_period, seed)
    cd_fig, wb_fig = run_figures(run, cd_opt, wb_opt, wb_period)
    free_cd_opt, free_wb_opt = mpc_options(constrained=False)
    free_cd = CentroidalMPC(reference, free_cd_opt)
    free_run = run_mpcs(WholeBodyMPC(reference, free_cd, free_wb_opt), reference.table(), end, wb_period, seed)
    free_cd_fig, free_wb_fig = run_figures(free_run, free_cd_opt, free_wb_opt, wb_period)
    cd_ms = _solves(run.schedule.records, "cd")[0]
    wb_its = _solves(run.schedule.records, "wb")[1][1:]
    cd_wall, warm = run.cd_wall_ms, run.schedule.applied

    # where the time goes
    t, state, plan, problem, xs, us = run.last
    wb_parts = solver_parts_ms(problem.ocp, xs, us)
    cd_ref = cd.window_reference(plan.k0)
    cd_ocp = cdm.cd_mpc_ocp(cd.models, cd_ref, plan.xs[0])
    cd_parts = solver_parts_ms(cd_ocp, plan.xs, plan.us)
    window_ms = _best_ms(lambda: cdm.cd_mpc_ocp(cd.models, cd.window_reference(plan.k0)), repeat=5)

    def make_wb_solve():
        s = make_solver(problem.ocp, "cddp", DDPOptions(final_expansion=wb_opt.final_expansion,
                                                        max_outer=wb_opt.outer_iterations))
        return lambda: s.solve(xs, us, max_iter=wb_opt.iterations, tol=wb_opt.tol)

    def make_wb_mpc_solve():
        m = WholeBodyMPC(reference, cd, wb_opt)
        m.prepare_threads([0], m.problem(t, state, plan).ocp)  # built here: CasADi's symbolic work is not thread-safe
        return lambda: m.solve(t, state, plan, warm)

    speed = threads_speedup(make_wb_solve, thread_solves)
    speed_mpc = threads_speedup(make_wb_mpc_solve, thread_solves)

    def parts(solver_ms: float, expansions: float, p: dict) -> dict:
        """The solver's time split; `expansions`: linearizations and backward passes a solve (one per iteration,
        and one at the last iterate unless DDPOptions.final_expansion is off)."""
        lin, algebra = expansions * p["linearization_ms"], expansions * p["algebra_ms"]
        return {"linearization_ms": p["linearization_ms"], "algebra_ms": p["algebra_ms"],
                "rollout_ms": p["rollout_ms"], "linearizations_ms_est": lin, "algebra_ms_est": algebra,
                "line_search_and_rest_ms_est": solver_ms - lin - algebra}

    cd_solver_ms, cd_its_mean = cd_fig["mean_ms"], cd_fig["iterations_mean"]
    wb_total, wb_prob = wb_fig["mean_ms"], wb_fig["build_ms"]
    breakdown = {
        "cd": {
            "solver_ms_mean": cd_solver_ms, "iterations_mean": cd_its_mean,
            "ms_per_iteration": cd_solver_ms / max(cd_its_mean, 1.0), **parts(cd_solver_ms, cd_its_mean + 1, cd_parts),
            "window_and_ocp_ms": window_ms, "wall_ms_mean": float(np.mean(cd_wall)),
            "wall_ms_max": float(np.max(cd_wall)), "contact_sequences": len(run.contact_sequences),
            "solver_builds": int(cd.solver is not None),
            "outside_solver_ms_total": float(np.sum(cd_wall) - np.sum(cd_ms)),
            "note": "solve_ms times the solver only; CentroidalMPC.solve also builds the window's references and "
                    "OCP, and builds its solver (CDDP: generated C source, hash, load) once (wall_ms)",
        },
        "wb": {
            "solve_ms_mean": wb_total, "problem_ms_mean": wb_prob, "solver_ms_est": wb_total - wb_prob,
            **parts(wb_total - wb_prob, float(np.mean(wb_its)) + wb_opt.final_expansion, wb_parts),
            "note": "solve_ms (as the controller records it) = problem building in Python (problem_ms) + the C DDP",
        },
    }
    breakdown["summary"] = _dominant(breakdown)
    result = {
        "cd": cd_fig,
        "wb": wb_fig,
        "unconstrained": {"cd": free_cd_fig, "wb": free_wb_fig},
        "constraints": {"cd": constraint_cost(cd_fig, free_cd_fig), "wb": constraint_cost(wb_fig, free_wb_fig)},
        "threads_speedup": speed["speedup"],
        "threads": {"wb_cddp": speed, "wb_mpc_solve": speed_mpc},
        # issue 14's: the WB-MPC's mean with its problem building, the problem alone, the CD-MPC's mean
        "targets": {"cd_mean_ms": 3.0, "wb_mean_ms": 2.0, "wb_problem_ms": 0.1, "threads_speedup": 1.6,
                    "cd_converged_fraction": 0.95},
        "seconds": float(end - times[0]),
        "breakdown": breakdown,
        "machine": machine_info(),
        "wall_s": time.perf_counter() - start_wall,
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "mpc.json").write_text(json.dumps(result, indent=2))
        result["files"] = [str(out / "mpc.json")]
    return result


def _dominant(b: dict) -> str:
    """One sentence per MPC on what its solve time is made of."""
    cd, wb = b["cd"], b["wb"]

    def solver(d: dict) -> str:
        rest = d["line_search_and_rest_ms_est"]  # what the separately timed parts leave: can come out below 0
        rest_text = f"~{rest:.1f} ms" if rest >= 0.05 else "within the estimates' error"
        return (f"model Jacobians ~{d['linearizations_ms_est']:.1f} ms ({d['linearization_ms']:.2f} ms a horizon), "
                f"dense algebra (Gauss-Newton products, Riccati) ~{d['algebra_ms_est']:.1f} ms "
                f"({d['algebra_ms']:.2f} ms an iteration), line search (rollout {d['rollout_ms']:.2f} ms) and the "
                f"rest {rest_text}")

    return (f"CD-MPC: {cd['solver_ms_mean']:.1f} ms a solve = {cd['iterations_mean']:.1f} iterations x "
            f"{cd['ms_per_iteration']:.2f} ms: {solver(cd)}; besides, {cd['solver_builds']} solver build(s) for "
            f"{cd['contact_sequences']} contact sequences (wall up to {cd['wall_ms_max']:.0f} ms a solve). "
            f"WB-MPC: {wb['solve_ms_mean']:.1f} ms a solve = {wb['problem_ms_mean']:.1f} ms problem building "
            f"(Python) + ~{wb['solver_ms_est']:.1f} ms C DDP: {solver(wb)}.")


def solvers_text(result: dict) -> str:
    """Readable summary of `bench_solvers`."""
    lines = [f"{'problem':<18}{'solver':<8}{'n':>3}{'median ms':>11}{'max ms':>10}{'iter':>6}{'cost gap':>10}"
             f"{'defect':>10}{'violation':>11}{'active':>8}  converged"]
    for r in result["rows"]:
        lines.append(f"{r['problem']:<18}{r['solver']:<8}{r['instances']:>3}{r['time_ms_median']:>11.2f}"
                     f"{r['time_ms_max']:>10.2f}{r['iterations_median']:>6g}{r['cost_rel_gap']:>10.1e}"
                     f"{r['max_defect']:>10.1e}{r['constraint_violation']:>11.1e}{r['active_rows_median']:>8g}  "
                     f"{'yes' if r['converged'] else 'NO'}")
    lines.append("passed: same optimum" if result["passed"] else
                 f"FAILED: a gap above {GAP_TOL:g}, a defect above {DEFECT_TOL:g}, a violation above "
                 f"{VIOLATION_TOL:g} or no convergence")
    lines += [f"wrote {f}" for f in result.get("files", [])]
    return "\n".join(lines)


def constraint_line(name: str, on: dict, off: dict, ratio: dict) -> str:
    """One line of `mpc_text`: an MPC's times with and without its constraints, their ratio, the violations."""
    return (f"{name} constrained / unconstrained: mean {on['mean_ms']:.2f} / {off['mean_ms']:.2f} ms = "
            f"{ratio['ratio_mean']:.2f}x, median {ratio['ratio_median']:.2f}x, max {ratio['ratio_max']:.2f}x "
            f"(target <= {ratio['target']:g}: {'met' if ratio['met'] else 'NOT met'}); violation median "
            f"{on['violation_median']:.1e}, p95 {on['violation_p95']:.1e}, max {on['violation_max']:.1e} (normalized "
            f"rows)")


def converged_line(cd: dict, target: float) -> str:
    """One line of `mpc_text`: the CD-MPC's converged share and why the others stopped."""
    why = cd["unconverged"]
    return (f"CD-MPC converged in {100 * cd['converged_fraction']:.1f} % of its solves (target >= {100 * target:g} "
            f"%), {cd['iterations_mean']:.1f} iterations on average; the others: {why['iteration_limit']} stopped by "
            f"the iteration limit ({cd['iterations']}), {why['stalled']} stalled, {why['constraints_unmet']} with "
            f"their constraints unmet")


def _target(value: float, target: float, what: str) -> str:
    """'target mean <= T ms: met' (or NOT met)."""
    return f"target {what} <= {target:g} ms: {'met' if value <= target else 'NOT met'}"


def mpc_text(result: dict) -> str:
    """Readable summary of `bench_mpc`."""
    cd, wb, tg = result["cd"], result["wb"], result["targets"]
    lines = [
        f"CD-MPC ({cd['horizon']} intervals, {cd['iterations']} iterations): mean {cd['mean_ms']:.1f} ms, max "
        f"{cd['max_ms']:.1f} ms over {cd['solves']} solves ({_target(cd['mean_ms'], tg['cd_mean_ms'], 'mean')})",
        converged_line(cd, tg["cd_converged_fraction"]),
        f"WB-MPC ({wb['horizon']} steps, {wb['iterations']} iterations): mean {wb['mean_ms']:.1f} ms, max "
        f"{wb['max_ms']:.1f} ms over {wb['solves']} solves, problem building included "
        f"({_target(wb['mean_ms'], tg['wb_mean_ms'], 'mean')}); its problem {wb['problem_ms']:.2f} ms "
        f"({_target(wb['problem_ms'], tg['wb_problem_ms'], 'mean')}), its initial guess {wb['guess_ms']:.2f} ms",
        f"two threads: {result['threads_speedup']:.2f}x (C DDP), {result['threads']['wb_mpc_solve']['speedup']:.2f}x "
        f"(whole WB-MPC solve) (target >= {tg['threads_speedup']:g})",
        *(constraint_line(name, result[kind], result["unconstrained"][kind], result["constraints"][kind])
          for kind, name in (("cd", "CD-MPC"), ("wb", "WB-MPC"))),
        result["breakdown"]["summary"],
    ]
    lines += [f"wrote {f}" for f in result.get("files", [])]
    return "\n".join(lines)


# ---------------------------------------------------------------- reference motion


def bench_reference(robot: Robot, choreo: Choreography, dt: float = 0.001, repeat: int = 5) -> dict:
    """Time the reference table of a choreography (`ReferenceMotion.table(dt)`: its grid over the
    choreography and 1 s of hold) `repeat` times, warm (after a first call that builds or loads
    the compiled kinematics): the whole-body part (interpolation, leg IK and joint rates) and the
    centroidal part (CoM, momenta, inertia). Times in ms, median and max."""
    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, not {repeat}")
    ref = ReferenceMotion(choreo, robot)
    t = ref.grid(dt)
    ref.centroidal(ref.whole_body(t))  # first call: builds (or loads) the generated C
    whole, cen = [], []
    for _ in range(repeat):
        start = time.perf_counter()
        wb = ref.whole_body(t)
        mid = time.perf_counter()
        ref.centroidal(wb)
        whole.append(1e3 * (mid - start))
        cen.append(1e3 * (time.perf_counter() - mid))

    def stats(ms: list[float]) -> dict:
        return {"median": float(np.median(ms)), "max": float(np.max(ms))}

    return {"samples": len(t), "duration_s": float(t[-1] - t[0]), "dt": dt, "repeat": repeat,
            "whole_body_ms": stats(whole), "centroidal_ms": stats(cen),
            "total_ms": stats([a + b for a, b in zip(whole, cen)]), "machine": machine_info()}


# ---------------------------------------------------------------- the control loop

LOOP_PARTS = ("mujoco_state", "cycle", "record", "mujoco_step", "fall_check")


def bench_loop(robot: Robot, choreo: Choreography, seconds: float = 2.0) -> dict:
    """Time the 1 kHz control cycle over the first `seconds` of the dance in closed loop (simulation mode, real
    WB-MPC solutions applied; the solves themselves and the schedule's bookkeeping are not timed). Parts, per cycle
    [ms]: `mujoco_state` (MuJoCo's qpos/qvel to a RobotState), `cycle` (the one native call: state conversion,
    feedback law and inverse dynamics), `record` (the log row, with MuJoCo's contact wrenches), `mujoco_step` (the
    torques clipped and MuJoCo's 4 substeps) and `fall_check` (the fall verdict). `cycle_ms`: their sum per cycle
    (wall time: on a shared machine it includes the time the process was preempted). `cpu_ms_per_cycle`: the loop's
    CPU time per cycle (this thread's, the solves' left out; with the benchmark's own bookkeeping, a few µs), which
    preemption does not inflate."""
    from hmpc.loop.dance import record_cycle
    from hmpc.loop.hybrid import HybridController, HybridOptions
    from hmpc.loop.run_log import RunRecorder
    from hmpc.loop.sim import Simulation
    from hmpc.loop.terrain import choreography_surfaces

    if not seconds > 0:
        raise ValueError("bench_loop: seconds must be positive")
    ctrl = HybridController(ReferenceMotion(choreo, robot), HybridOptions(solve_on_worker=False))  # the cycle alone
    sim = Simulation(robot, terrain=choreography_surfaces(choreo))
    sim.reset(ctrl.initial_state())
    n = int(round(min(seconds, choreo.times[-1] - choreo.times[0]) / sim.config.control_period))
    rec = RunRecorder(n)
    ms = np.zeros((n, len(LOOP_PARTS)))
    clock, cpu = time.perf_counter, time.thread_time
    cpu_update, cpu_start = 0.0, cpu()
    for i in range(n):
        t = choreo.times[0] + sim.config.control_period * i
        c0 = clock()
        state = sim.state()
        c1 = clock()
        u0 = cpu()
        ctrl.update(t, state)  # the solves due now (not part of the cycle)
        cpu_update += cpu() - u0
        c2 = clock()
        cmd = ctrl.command(t, state)
        c3 = clock()
        record_cycle(rec, t, state, cmd, ctrl, sim)
        c4 = clock()
        sim.step(cmd.tau)
        c5 = clock()
        fell = sim.fall()
        c6 = clock()
        ms[i] = c1 - c0, c3 - c2, c4 - c3, c5 - c4, c6 - c5
        if fell:
            ms = ms[: i + 1]
            break
    cpu_cycles = cpu() - cpu_start - cpu_update
    ms *= 1e3
    total = ms.sum(1)
    return {"seconds": len(ms) * sim.config.control_period, "cycles": len(ms),
            "cycle_ms": {"mean": float(total.mean()), "median": float(np.median(total)), "max": float(total.max())},
            "cpu_ms_per_cycle": 1e3 * cpu_cycles / len(ms),
            "parts": {name: float(ms[:, j].mean()) for j, name in enumerate(LOOP_PARTS)},
            "parts_median": {name: float(np.median(ms[:, j])) for j, name in enumerate(LOOP_PARTS)},
            "parts_max": {name: float(ms[:, j].max()) for j, name in enumerate(LOOP_PARTS)},
            "mujoco_alone_ms": mujoco_alone(sim), "target_ms": 0.2, "machine": machine_info()}


def mujoco_alone(sim, repeat: int = 200) -> dict:
    """MuJoCo's substeps of one control cycle alone [ms] (median, max of `repeat`): `mj_step` with nstep = the
    substeps, from `sim`'s current state each time (MjData copied back, untimed), warm in the caches, as the floor
    under the loop's `mujoco_step`. `sim` is left as it was."""
    import mujoco

    m, d = sim.model, sim.data
    saved = mujoco.MjData(m)
    mujoco.mj_copyData(saved, m, d)
    ms = []
    for _ in range(repeat):
        start = time.perf_counter()
        mujoco.mj_step(m, d, nstep=sim.substeps)
        ms.append(1e3 * (time.perf_counter() - start))
        mujoco.mj_copyData(d, m, saved)
    return {"median": float(np.median(ms)), "max": float(np.max(ms))}


def loop_text(result: dict) -> str:
    """The loop benchmark as a few lines."""
    c = result["cycle_ms"]
    lines = [f"control cycle over {result['seconds']:.3f} s ({result['cycles']} cycles): mean {c['mean']:.3f} ms, "
             f"median {c['median']:.3f} ms, max {c['max']:.3f} ms (target {result['target_ms']} ms); CPU "
             f"{result['cpu_ms_per_cycle']:.3f} ms a cycle"]
    lines += [f"  {name:<12} mean {result['parts'][name]:.4f} ms  median {result['parts_median'][name]:.4f} ms  "
              f"max {result['parts_max'][name]:.4f} ms" for name in LOOP_PARTS]
    alone = result["mujoco_alone_ms"]
    lines.append(f"  MuJoCo's substeps alone, warm: median {alone['median']:.4f} ms, max {alone['max']:.4f} ms")
    m = result["machine"]
    lines.append(f"machine: {m['cpu']}, {m['usable_cores']} usable cores, load {m['load_average']}")
    return "\n".join(lines)
