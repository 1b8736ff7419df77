"""A self-contained C tree of a robot's CD-MPC and WB-MPC model functions and the DDP solver (no Python).

`write_tree(robot, out)` writes into `out`:

- one generated C file per function (CasADi `CodeGenerator`, casadi_real double, casadi_int long long), for
  each family (cd: `cd_mpc_models(robot.mass, length=robot.cd_length_scale)`,
  wb: `wb_mpc_models(robot)`, weighted by the controller's
  effective weights, `hmpc.mpc.weights`, which the tree's functions take as inputs):
  FAMILY_dynamics, FAMILY_output (the stage model), FAMILY_terminal_output (the terminal model) and the DDP's
  functions of them, exactly those `hmpc.solvers.ddp.compiled` builds and `CDDP` compiles (renamed; the
  Jacobians of the linearizations sparse, everything else dense): FAMILY_linearization, FAMILY_rollout,
  FAMILY_terminal_linearization, FAMILY_terminal_cost (of the inner models of the augmented Lagrangian each MPC
  is solved with, FAMILY_constraint beside them); beside the CD-MPC's models the hand-written cd_step.c with the
  generated cd_data.c, which starts a window from the previous plan and the measured soles and solves it as the
  controller does at a key frame switch, in C only (the window's data per key frame, which depend on the
  choreography only, come from `CentroidalMPC.window_reference`); and beside the WB-MPC's models wb_stage_targets
  (`hmpc.mpc.wb.stage_targets`), wb_stage_problem, wb_pack_state and wb_rebase, and the hand-written gather.c
  and wb_problem.c, which build its problems from a CD-MPC plan and a measured state, and warm-start a solve
  from the previous solution, and wb_step.c with the generated wb_data.c, which solves them as the controller
  does, in C only;
- `hmpc_models.h` (CasADi's declarations of every function, their input and output sizes, the model sizes,
  a table `hmpc_functions` of them) and `hmpc_models.c` (that table);
- `ddp.c`, `ddp.h`: the DDP solver of `hmpc.solvers.cddp`, which takes the generated functions as pointers;
- `reference.txt`: every function evaluated by CasADi in Python at `CASES` seeded random inputs near an
  operating point of the robot (`standing`: its CoM, soles and composite inertia in its nominal state), per
  family one short DDP solve by the Python `DDP` (its data and result), with the CD-MPC its first two solves of
  part 1 (`cd_step_reference`: a cold start and a switch) and with the WB-MPC one problem of the controller
  (`wb_problem_case`) built and solved as the controller does;
- `test_main.c`, which reads `reference.txt` and checks the compiled functions and the C DDP against it (and
  with -b N, `make bench`, times the solves and the problem);
- a `Makefile` (`make`: libhmpc_models.a; `make test`: the check; flags per file size, see codegen/Makefile.in)
  and README.txt.

The writer serves any models of `hmpc.ocp`: `write_families(out, families, info)` writes the tree of a list of
`Family`s (`hmpc.deploy.ocp_tree` writes a user's OCP with it, adding the DDP solve of that OCP by `ddp_block`).

Cache: `.hmpc_tree.json` in the tree keeps its content hash (every file but reference.txt, which follows
from them and this module's source, which is hashed too; the compiler's version) and whether `make test`
passed. A second `write_tree` with the same hash does nothing and reports compile_s = 0 (when the tree was
written but not yet checked, it only runs the check). Otherwise the earlier tree's files and build products
are removed, the tree is written and, with compile_check, `make -jN test` runs: compile_s is its wall time.
A directory that is not empty and holds no tree is refused (nothing of the user's is overwritten).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from formulations import centroidal as cdm
from formulations import contact as wrench_cone
from hmpc.errors import InputError
from hmpc.mpc.cd import CDMPCOptions, interval_evaluator, mpc_models
from hmpc.mpc.command import INPUTS as COMMAND_INPUTS
from hmpc.mpc.command import OUTPUTS as COMMAND_OUTPUTS
from hmpc.mpc.command import command_function
from hmpc.mpc.gather import KEY, REFERENCE, StageGather
from hmpc.mpc.wb import (
    TARGET_IN,
    TARGET_OUT,
    WBMPCOptions,
    problem_inputs,
    rebase_function,
    stage_problem,
    stage_targets,
)
from hmpc.mpc.weights import default_weights
from hmpc.native.build import c_sources
from hmpc.ocp import OCP, Solution, StageModel, TerminalModel
from hmpc.robot.model import Robot
from hmpc.solvers.ddp import DDP, AugmentedLagrangian, DDPOptions, augmented, compiled

FAMILIES = ("cd", "wb")
TEMPLATES = c_sources()  # ddp.c, ddp.h, Makefile.in, test_main.c
STAMP = ".hmpc_tree.json"
LARGE_SOURCE = 100_000  # bytes of generated C above which a file compiles at the Makefile's OPT_LARGE
CASES = 3  # reference inputs per function
SEED = 0
DDP_N = 3  # stages of the reference DDP solve
DDP_OPTIONS = DDPOptions(max_iter=3, tol=1e-10)  # stops at max_iter, far from the tolerance (no borderline test)
STATUS_CODES = {"converged": 0, "max_iter": 1, "regularization_exceeded": 2, "line_search_failed": 3, "max_outer": 4}
# a WB-MPC tree's C-only problems, warm start and solve (beside wb_data.c, written from the family's data)
CD_SOURCES = ("cd_step.h", "cd_step.c")
WB_SOURCES = ("gather.h", "gather.c", "wb_problem.h", "wb_problem.c", "wb_step.h", "wb_step.c")
BUILD_PRODUCTS = ("libhmpc_models.a", "libhmpc_models.so", "test_main", "test_main.o")

# names of the inputs and outputs of the DDP functions (hmpc.solvers.ddp._build_stage / _build_terminal)
_IO = {
    "linearization": (("x", "u", "p", "ref", "w"), ("F", "F_z", "r", "r_zT")),
    "rollout": (("x_hat", "x", "u", "k", "K", "d_next", "p", "ref", "w", "alpha"), ("x_hat_next", "u_hat", "cost")),
    "terminal_linearization": (("x", "p", "ref", "w"), ("r", "r_xT")),
    "terminal_cost": (("x", "p", "ref", "w"), ("cost",)),
    "dynamics": (("x", "u", "p"), ("x_next",)),
    "output": (("x", "u", "p"), ("y",)),
    "terminal_output": (("x", "p"), ("y",)),
    "stage_targets": (("in",), ("targets",)),
    "stage_problem": (("in",), ("targets", "p", "y_ref")),
    "pack_state": (("state", "r_bar"), ("x",)),
    "rebase": (("q", "m"), ("q_new",)),
    "control_cycle": (COMMAND_INPUTS, COMMAND_OUTPUTS),
    "constraint": (("x", "u", "p"), ("h",)),
    "terminal_constraint": (("x", "p"), ("h",)),
}
_DOC = {
    "constraint": "h(x, u, p) of the stage constraint lower <= h <= upper (hmpc.ocp.Constraint; p: the model's own "
                  "parameters, the first entries of the inner model's)",
    "terminal_constraint": "h_N(x, p) of the terminal constraint lower <= h_N <= upper",
    "dynamics": "x+ = F(x, u, p): the stage dynamics",
    "output": "y(x, u, p): the stage output (the cost is 1/2 |w .* (y - ref)|^2)",
    "terminal_output": "y_N(x, p): the terminal output",
    "linearization": "r = w .* (y - ref); F, F_z = [F_x F_u] and r_zT = [r_x r_u]' (z = (x, u); the Jacobians "
                     "sparse: DDP linearization)",
    "rollout": "one stage of the DDP forward pass: u^ = u + alpha k + K (x^ - x) (K nu x nx, row by row), "
               "x^+ = F(x^, u^, p) - (1 - alpha) d+, cost 1/2 |w .* (y(x^, u^, p) - ref)|^2",
    "terminal_linearization": "r = w .* (y_N - ref) and r_xT = r_x' (sparse)",
    "terminal_cost": "1/2 |w .* (y_N(x, p) - ref)|^2",
    "stage_targets": "the WB-MPC's targets at one stage time from the CD-MPC plan's interval holding it: in = "
                     "(x_start[25], x_end[25], u[25], contact[2], elapsed[1], inertia[9], l_hat[3], rate[1], "
                     "r_bar[9] row-major) -> (CoM position, velocity, L, base angular velocity and rotation, "
                     "then per foot, left first: force, moment, position, velocity, angular velocity, "
                     "rotation[9]; SI, world; hmpc.mpc.wb.stage_targets)",
    "stage_problem": "one stage of a WB-MPC problem from its column (in = stage_targets' input, then the reference "
                     "there: joint angles and rates, contact kinds, normals, frictions, sole poses and twists, the "
                     "soles at the interval's key frame; hmpc.mpc.wb.problem_inputs) -> (stage_targets' targets, "
                     "the stage parameters p, the normalized references y_ref; hmpc.mpc.wb.stage_problem)",
    "pack_state": "the WB-MPC state x of a measured state (RobotState.vector: p, quaternion (w, x, y, z), theta, "
                  "v, omega, dtheta) and the base rotation R_bar (row-major; Layout.state_function)",
    "rebase": "Log(Exp(q) M): a warm start's base rotation q re-expressed for a new R_bar, M = R_bar_prev R_bar' "
              "(column-major; hmpc.mpc.wb.rebase_function)",
    "control_cycle": "the torque command of a WB-MPC solution's stage k at the fraction alpha of it, from the "
                     "measured state (RobotState.vector): its feedback u = u_k + K_k (x - x*), the foot wrenches "
                     "masked by contact and saturated into the contacts' cones, inverse dynamics with the joint "
                     "damping, clipped to the torque limits -> tau, the base acceleration, the joints clipped, x, u "
                     "(gain_t: K_k row-major; hmpc.mpc.command.command_function)",
}


@dataclass
class DeployResult:
    """What `write_tree` did: the tree, its function names, the check build's wall time [s] (0: cached)."""

    out: Path
    functions: list[str]
    compile_s: float
    files: list[str]
    cached: bool = False
    log: str = ""  # the output of `make test` (empty when cached or not built)


@dataclass(frozen=True)
class Sample:
    """One operating point of a family: stage (x, u, p) and terminal p."""

    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    p_terminal: np.ndarray


@dataclass
class Family:
    """The models of one MPC (cd or wb), its reference operating points and its sizes for the header."""

    name: str
    stage: StageModel
    terminal: TerminalModel
    samples: list[Sample]
    sizes: dict[str, int] = field(default_factory=dict)
    extras: dict[str, ca.Function] = field(default_factory=dict)  # by kind: functions beside the models
    standing: Standing | None = None  # a robot's families: its standing, which the samples are near
    data: dict[str, np.ndarray] = field(default_factory=dict)  # arrays a family's C needs beside its functions


@dataclass(frozen=True)
class Entry:
    """One function of the tree."""

    name: str
    kind: str
    family: str
    fn: ca.Function


@dataclass(frozen=True)
class TreeInfo:
    """What a tree is of, in its texts: `name` (HMPC_ROBOT, the check's banner), `title` ("robot humanoid32":
    the header, Makefile and README), `contents` (what the header's functions are) and the README's `intro`."""

    name: str
    title: str
    contents: str
    intro: tuple[str, ...]


# ---------------------------------------------------------------- the models and their operating points


def _rotation(rng: np.random.Generator, scale: float) -> np.ndarray:
    from hmpc import rotations

    return rotations.quat_to_matrix(rotations.quat_exp(rng.normal(scale=scale, size=3)))


@dataclass(frozen=True)
class Standing:
    """A robot standing in its nominal state (`Robot.nominal_state`: base above the origin, soles on z = 0), world
    frame: the centre of the tree's reference inputs."""

    com: np.ndarray  # (3,) centre of mass [m]
    feet: np.ndarray  # (2, 3) sole frame origins, left then right [m]
    inertia: np.ndarray  # (3, 3) composite inertia about the CoM [kg m²]

    @property
    def height(self) -> float:
        """The CoM height above the mean sole height [m]."""
        return float(self.com[2] - self.feet[:, 2].mean())

    def inertia_noise(self, rng: np.random.Generator) -> np.ndarray:
        """A symmetric perturbation of the inertia, a tenth of its smallest principal moment (it stays positive
        definite) [kg m²]."""
        return float(np.linalg.eigvalsh(self.inertia)[0]) * _sym(rng, 0.1)


def standing(robot: Robot) -> Standing:
    """The robot's `Standing` by pinocchio: CoM, sole frames (`meta.feet[side].frame`), composite inertia (CCRBA)."""
    pm = robot.pin_model
    pd = pm.createData()
    q, v = robot.to_pinocchio(robot.nominal_state())
    pin.forwardKinematics(pm, pd, q, v)
    pin.updateFramePlacements(pm, pd)
    feet = robot.sole_positions(robot.nominal_state())
    com = np.array(pin.centerOfMass(pm, pd, q, v))
    pin.ccrba(pm, pd, q, v)
    return Standing(com, feet, np.array(pd.Ig.inertia))


def _cd_operating_point(rng: np.random.Generator, contact: tuple, t: float,
                        stand: Standing) -> tuple[np.ndarray, np.ndarray]:
    """A CD-MPC (x, u) near `stand` at time t [s] in a contact mode: stance feet with their stiffness near the
    static one, swing feet moving; an interval of 0.3 to 0.4 s."""
    from formulations import centroidal as cd

    x = np.zeros(cd.NX)
    x[cd.X["p"]] = stand.com + rng.normal(scale=0.02, size=3)
    x[cd.X["v"]], x[cd.X["L"]] = rng.normal(scale=0.1, size=3), rng.normal(scale=0.5, size=3)
    x[cd.X["t"]], x[cd.X["base_rot"]] = t, rng.normal(scale=0.1, size=3)
    u = np.zeros(cd.NU)
    u[cd.U["tau"]] = 0.3 + 0.1 * rng.random()
    lam = cd.static_stiffness(stand.height, sum(contact))
    for side, foot, c in zip(cd.FEET, stand.feet, contact):
        x[cd.X[f"{side}_pos"]] = foot + rng.normal(scale=0.02, size=3)
        x[cd.X[f"{side}_rpy"]] = rng.normal(scale=0.05, size=3)
        if c:
            u[cd.U[f"{side}_lambda"]] = lam * (1.0 + 0.1 * rng.normal())
            u[cd.U[f"{side}_r"]], u[cd.U[f"{side}_eta"]] = rng.normal(scale=0.02, size=2), rng.normal(size=3)
        else:
            u[cd.U[f"{side}_vel"]] = rng.normal(scale=0.3, size=3)
            u[cd.U[f"{side}_omega"]] = rng.normal(scale=0.3, size=3)
    return x, u


def cd_family(robot: Robot, cases: int = CASES, seed: int = SEED) -> Family:
    """CD-MPC models of the robot as the controller builds them (`hmpc.mpc.cd.mpc_models` of the default
    `CDMPCOptions`); operating points near its standing, in double and single support. As the WB family's, its DDP
    functions are those of the inner models of the augmented Lagrangian the controller solves the CD-MPC with
    (parameters (p, lambda, rho), output (y, r_c)), its stage constraint's h beside them; the samples' multipliers
    are small, their penalty the controller's."""
    options = CDMPCOptions()
    models = mpc_models(robot.mass, robot.cd_length_scale, options)
    stand = standing(robot)
    rng = np.random.default_rng(seed)
    modes = [(True, True), (True, False), (False, True)]
    outer = models.stage((True, True))  # every contact mode shares these Functions (modes differ in bounds)
    stage = augmented(outer)
    samples = []
    for k in range(cases):
        contact = modes[k % len(modes)]
        x, u = _cd_operating_point(rng, contact, 0.2 * k, stand)
        inertias = np.array([stand.inertia + stand.inertia_noise(rng) for _ in range(models.n_substeps)])
        p = cdm.stage_parameters(contact, inertias, rng.normal(scale=0.3, size=(models.n_substeps, 3)),
                                 charts=_charts(rng))
        samples.append(Sample(x, u, np.r_[p, 0.1 * rng.normal(size=outer.nc), options.penalty],
                              np.zeros(models.terminal.npar)))
    sizes = {"NX": stage.nx, "NU": stage.nu, "NP": outer.npar, "NY": outer.ny, "NP_N": models.terminal.npar,
             "NY_N": models.terminal.ny, "NC": outer.nc, "NP_AL": stage.npar, "NY_AL": stage.ny,
             "X_LEFT_POS": cdm.X["left_pos"].start, "X_RIGHT_POS": cdm.X["right_pos"].start}
    data = {"weights": np.asarray(stage.weights, float), "weights_N": np.asarray(models.terminal.weights, float)}
    extras = {"constraint": outer.constraint.function}
    return Family("cd", stage, models.terminal, samples, sizes, extras, standing=stand, data=data)


def _charts(rng: np.random.Generator) -> np.ndarray:
    """Charts of the base rotation at an interval's start and end (`formulations.centroidal.base_charts`): a
    rotation of up to a few radians and one near it, so the generated C is checked off the identity chart."""
    start = _rotation(rng, 1.5)
    return np.array([start, _rotation(rng, 0.3) @ start])


def _sym(rng: np.random.Generator, scale: float) -> np.ndarray:
    a = rng.normal(scale=scale, size=(3, 3))
    return 0.5 * (a + a.T)


def wb_family(robot: Robot, cases: int = CASES, seed: int = SEED) -> Family:
    """WB-MPC models of the robot; operating points near its nominal posture, about half the weight per foot. Its
    DDP functions are those of the inner models of the augmented Lagrangian the controller solves the WB-MPC with
    (`hmpc.solvers.ddp.augmented`: parameters (p, lambda, rho), output (y, r_c)), its stage constraint's h beside
    them, as `hmpc.solvers.cddp` compiles them; the samples' multipliers are small, their penalty the
    controller's."""
    from formulations.whole_body import FEET, wb_mpc_models

    outer, terminal, layout = wb_mpc_models(robot, weights=default_weights("wb"))
    stage = augmented(outer)
    rho = WBMPCOptions().penalty
    rng = np.random.default_rng(seed + 1)
    x_nominal = layout.pack_state(robot.nominal_state(), np.eye(3))
    noise = np.zeros(layout.nx)
    for name, scale in (("p", 0.01), ("v", 0.1), ("q", 0.1), ("omega", 0.2), ("theta", 0.1), ("dtheta", 0.5)):
        noise[layout.x[name]] = scale
    weight = robot.mass * 9.81
    samples = []
    for _ in range(cases):
        x = x_nominal + noise * rng.normal(size=layout.nx)
        u = np.zeros(layout.nu)
        u[layout.u["ddtheta"]] = rng.normal(scale=5.0, size=layout.n_dof)
        for side in FEET:
            u[layout.u[f"f_{side}"]] = [0.0, 0.0, 0.5 * weight] + rng.normal(scale=0.1 * weight, size=3)
            u[layout.u[f"eta_{side}"]] = rng.normal(scale=5.0, size=3)
        p = layout.parameters(_rotation(rng, 0.2), {side: _rotation(rng, 0.2) for side in FEET})
        samples.append(Sample(x, u, np.r_[p, rng.normal(scale=1.0, size=outer.nc), rho], p))
    targets = stage_targets(interval_evaluator(robot.mass), robot.mass)
    problem = stage_problem(targets, layout, WBMPCOptions().max_friction)
    pack = layout.state_function()
    sizes = {"NX": stage.nx, "NU": stage.nu, "NP": outer.npar, "NY": outer.ny, "NP_N": terminal.npar,
             "NY_N": terminal.ny, "NC": outer.nc, "NP_AL": stage.npar, "NY_AL": stage.ny, "N_DOF": layout.n_dof,
             "TARGETS_IN": targets.nnz_in(0), "TARGETS_OUT": targets.nnz_out(0), "PROBLEM_IN": problem.nnz_in(0),
             "STATE": pack.nnz_in(0), "X_Q": layout.x["q"].start}
    extras = {"constraint": outer.constraint.function, "stage_targets": targets, "stage_problem": problem,
              "pack_state": pack, "rebase": rebase_function(), "control_cycle": command_function(robot, layout)}
    wrench = [(layout.u[f"{u}_{side}"], TARGET_OUT[f"foot_{t}_{side}"]) for u, t in (("f", "force"), ("eta", "moment"))
              for side in FEET]
    data = {"weights": np.asarray(stage.weights, float), "weights_N": np.asarray(terminal.weights, float),
            "lower": np.asarray(outer.constraint.lower, float), "upper": np.asarray(outer.constraint.upper, float),
            "wrench_inputs": np.concatenate([np.r_[u] for u, _ in wrench]),
            "wrench_targets": np.concatenate([np.r_[t] for _, t in wrench]),
            "surface": np.concatenate([wrench_cone.contact_parameters(  # flat feet on the floor: a command's cones
                "flat", [0.0, 0.0, 1.0], np.eye(3), robot.meta.feet[side].sole, wrench_cone.MIN_FORCE_FRACTION * weight,
                WBMPCOptions().max_friction) for side in FEET])}
    return Family("wb", stage, terminal, samples, sizes, extras, standing(robot), data)


_FAMILY_BUILDERS: dict[str, Callable[[Robot], Family]] = {"cd": cd_family, "wb": wb_family}


def _renamed(f: ca.Function, name: str, kind: str) -> ca.Function:
    """f under its tree name, with named inputs and outputs; the model functions' outputs dense, the DDP's
    functions' as `compiled` built them (their Jacobians sparse)."""
    sym = f.sx_in() if f.is_a("SXFunction") else f.mx_in()
    names_in, names_out = _IO[kind]
    outs = f.call(sym)
    if kind in ("dynamics", "output", "terminal_output", "constraint", "terminal_constraint"):
        outs = [ca.densify(o) for o in outs]
    return ca.Function(name, sym, outs, list(names_in), list(names_out))


def entries(family: Family) -> list[Entry]:
    """The functions of a family, in the order of the header: the models, then the DDP's functions."""
    stage, term = compiled(family.stage), compiled(family.terminal)
    fns = {
        "dynamics": family.stage.dynamics, "output": family.stage.output, "terminal_output": family.terminal.output,
        "linearization": stage.linearization, "rollout": stage.rollout,
        "terminal_linearization": term.linearization, "terminal_cost": term.cost,
    }
    if family.stage.constraint is not None:  # the stage constraint h(x, u, p) (its bounds: the model's)
        fns["constraint"] = family.stage.constraint.function
    out = []
    for kind, f in (fns | family.extras).items():
        name = f"{family.name}_{kind}"
        out.append(Entry(name, kind, family.name, _renamed(f, name, kind)))
    return out


# ---------------------------------------------------------------- generated C


def _generate(fn: ca.Function) -> tuple[str, str]:
    """(C source, header) of one function in a file named after it."""
    gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": True, "casadi_real": "double",
                                              "casadi_int": "long long int"})
    gen.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + os.sep)
        return Path(tmp, f"{fn.name()}.c").read_text(), Path(tmp, f"{fn.name()}.h").read_text()


def _declarations(header: str) -> str:
    """The function declarations of a CasADi header (without its preamble and extern "C" wrapper)."""
    lines = header.splitlines()
    start = max(i for i, ln in enumerate(lines) if ln.startswith("#define casadi_int")) + 2  # after its #endif
    stop = max(i for i, ln in enumerate(lines) if ln.startswith("#ifdef __cplusplus"))
    return "\n".join(ln for ln in lines[start:stop] if ln.strip())


def _shape(sp: ca.Sparsity) -> str:
    shape = f"{sp.size1()}" if sp.size2() == 1 else f"{sp.size1()}x{sp.size2()}"
    return shape if sp.is_dense() else f"{shape} sparse {sp.nnz()}"


def _signature(fn: ca.Function) -> str:
    ins = ", ".join(f"{fn.name_in(i)}[{_shape(fn.sparsity_in(i))}]" for i in range(fn.n_in()))
    outs = ", ".join(f"{fn.name_out(i)}[{_shape(fn.sparsity_out(i))}]" for i in range(fn.n_out()))
    return f"{fn.name()}({ins}) -> ({outs})"


def _header(info: TreeInfo, families: list[Family], items: list[tuple[Entry, str]], parts: Sequence[str] = ()) -> str:
    """hmpc_models.h: the declarations of `items` (entries and CasADi's header text), the families' sizes, and
    HMPC_HAS_<PART> for each hand-written part of the tree (`parts`: "cd_step", "wb_step", ...), whose checks
    test_main.c compiles."""
    lines = [
        f"/* hmpc deployment tree of {info.title}: {info.contents} (generated by",
        f" * hmpc.deploy.tree with CasADi {ca.__version__}). Every function has CasADi's C API:",
        " *   int fn(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);",
        " * arg[i] / res[i]: input / output i, column-major (vectors as they are; K (nu x nx) of a rollout row",
        " * by row), dense but for the Jacobians of the linearizations: those hold their nonzeros only, in the",
        " * compressed-column pattern fn_sparsity_out(i) gives; iw, w: work arrays of fn_work's sz_iw, sz_w",
        " * entries (fn_SZ_IW, fn_SZ_W); arg, res need fn_SZ_ARG, fn_SZ_RES pointers. Returns 0 on success.",
        " * No global state: thread safe. Sizes below as name[rows], name[rows x cols] or, for a sparse output,",
        " * name[rows x cols sparse nonzeros]. See README.txt. */",
        "#ifndef HMPC_MODELS_H", "#define HMPC_MODELS_H", "", "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
        "#ifndef casadi_real", "#define casadi_real double", "#endif", "#ifndef casadi_int",
        "#define casadi_int long long int", "#endif", "", f'#define HMPC_ROBOT "{info.name}"',
    ]
    for fam in families:
        lines.append(f"#define HMPC_HAS_{fam.name.upper()} 1")
        lines += [f"#define HMPC_{fam.name.upper()}_{k} {v}" for k, v in fam.sizes.items()]
    lines += [f"#define HMPC_HAS_{part.upper()} 1" for part in parts]
    for entry, header in items:
        lines += ["", f"/* {_signature(entry.fn)}", f" *   {_DOC[entry.kind]} */", _declarations(header)]
    lines += [
        "", "/* The table of every function above (hmpc_models.c). */", "typedef struct {", "    const char *name;",
        "    int (*eval)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);",
        "    int (*work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);",
        "    casadi_int (*n_in)(void);", "    casadi_int (*n_out)(void);",
        "    const casadi_int *(*sparsity_in)(casadi_int i);", "    const casadi_int *(*sparsity_out)(casadi_int i);",
        "    const char *(*name_in)(casadi_int i);", "    const char *(*name_out)(casadi_int i);",
        "} hmpc_function;", "", "extern const hmpc_function hmpc_functions[];", "extern const int hmpc_n_functions;",
        "/* The function called `name`, or NULL. */", "const hmpc_function *hmpc_find_function(const char *name);",
        "", "/* Raise the work sizes sz (arg, res, iw, w) to those of a function's `work` (fn_work) where larger. */",
        "static inline void hmpc_max_work(int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *),",
        "                                 casadi_int *sz) {", "    casadi_int v[4];",
        "    work(&v[0], &v[1], &v[2], &v[3]);", "    for (int i = 0; i < 4; ++i) sz[i] = v[i] > sz[i] ? v[i] : sz[i];",
        "}", "", "#ifdef __cplusplus", '} /* extern "C" */', "#endif", "", "#endif /* HMPC_MODELS_H */", "",
    ]
    return "\n".join(lines)


def _registry(names: list[str]) -> str:
    rows = [f'    {{"{n}", {n}, {n}_work, {n}_n_in, {n}_n_out, {n}_sparsity_in, {n}_sparsity_out, {n}_name_in, '
            f'{n}_name_out}},' for n in names]
    return "\n".join([
        "/* The table of the tree's functions (generated by hmpc.deploy.tree). */", "#include <string.h>", "",
        '#include "hmpc_models.h"', "", "const hmpc_function hmpc_functions[] = {", *rows, "};", "",
        f"const int hmpc_n_functions = {len(names)};", "",
        "const hmpc_function *hmpc_find_function(const char *name) {",
        "    for (int i = 0; i < hmpc_n_functions; ++i)",
        "        if (strcmp(hmpc_functions[i].name, name) == 0) return &hmpc_functions[i];",
        "    return NULL;", "}", "",
    ])


def _makefile(info: TreeInfo, sources: dict[str, str], handwritten: Sequence[str] = ()) -> str:
    by_size = sorted(sources, key=lambda n: -len(sources[n]))  # largest first: make -j starts those at once
    large = [n[:-2] + ".o" for n in by_size if len(sources[n]) > LARGE_SOURCE]
    small = [n[:-2] + ".o" for n in by_size if len(sources[n]) <= LARGE_SOURCE]
    text = (TEMPLATES / "Makefile.in").read_text()
    for key, value in (("TITLE", info.title), ("LARGE_KB", str(LARGE_SOURCE // 1000)),
                       ("LARGE_OBJS", " ".join(large)), ("SMALL_OBJS", " ".join(small)),
                       ("EXTRA_OBJS", " ".join(n[:-2] + ".o" for n in handwritten))):
        text = text.replace(f"@{key}@", value)
    return text


ROBOT_INTRO = (
    "Generated C of the model functions a DDP needs for the CD-MPC (centroidal, cd_*) and WB-MPC",
    "(whole-body, wb_*) problems of hmpc, and hmpc's DDP solver in C, written by `hmpc codegen`",
    "(hmpc.deploy.tree). Building and testing need GNU make and a C99 compiler only: no Python.",
)


_EXTRA_README = {
    "wb_problem.h": ("  gather.h, gather.c   hmpc_wb_gather: a WB-MPC problem's stage columns from a CD-MPC plan and",
                     "                       the reference table (the plan's interval, the re-timing, the table rows)",
                     "  wb_problem.h, .c     hmpc_wb_problem: the WB-MPC problem from a plan and a measured state (the",
                     "                       gather, wb_stage_problem per stage, wb_pack_state), as hmpc builds it,",
                     "                       and hmpc_wb_warm_start: a solve's initial guess and multipliers from the",
                     "                       previous solution; make test checks both against Python's (wb_problem,",
                     "                       wb_warm_start) and the solve itself (ddp_al wb)"),
    "cd_step.h": ("  cd_step.h, .c        hmpc_cd_solver / hmpc_cd_start / hmpc_cd_solve: the CD-MPC solve at a key",
                  "                       frame switch as the controller makes it (the window's start from the",
                  "                       previous plan and the measured soles, then the solve) with cd_data.c's",
                  "                       weights and DDP options; the window's data per key frame come from hmpc",
                  "                       (CentroidalMPC.window_reference); the cd_step lines of make test, make bench",
                  "  cd_data.c            those data, written from hmpc's CD-MPC options and weights"),
    "wb_step.h": ("  wb_step.h, .c        hmpc_wb_solver / hmpc_wb_cold_start / hmpc_wb_solve: the WB-MPC solve as the",
                  "                       controller makes it, with wb_data.c's weights, bounds and DDP options (the",
                  "                       wb_step line of make test; make bench times it)",
                  "  wb_data.c            those data, written from hmpc's WB-MPC options and weights"),
}


def _readme(info: TreeInfo, entries_: list[Entry], families: list[Family], extra_files: Sequence[str] = ()) -> str:
    title = f"hmpc deployment tree of {info.title}"
    lines = [
        title,
        "=" * len(title),
        "",
        *info.intro,
        "",
        "Build:   make -j2          -> libhmpc_models.a (every function and hmpc_ddp_solve)",
        "         make -j2 shared   -> libhmpc_models.so",
        "Test:    make -j2 test     -> builds test_main and runs ./test_main reference.txt: each function",
        "                             at a few seeded random inputs, per family one short DDP solve, and the",
        "                             controller's steps (cd_step, wb_*) against the values Python computed",
        "                             (one line per check; exit 1 on a mismatch). See test_main.c for the",
        "                             tolerances.",
        "Bench:   make bench        -> times every function, solve and step (C only)",
        "Flags:   make CC=clang CFLAGS='-O2 -fPIC'   (see the Makefile for the per-file optimization levels)",
        "",
        "Files",
        "  hmpc_models.h        declarations of every function (CasADi's C API), their sizes, the table",
        "  hmpc_models.c        the table hmpc_functions / hmpc_find_function",
        "  ddp.h, ddp.c         hmpc_ddp_solve: Gauss-Newton multiple-shooting DDP over the functions",
        "                       FAMILY_linearization / _rollout / _terminal_linearization / _terminal_cost",
        "                       (fill a hmpc_ddp_problem with their pointers and work sizes; test_main.c",
        "                       shows how)",
        *(line for name in extra_files for line in _EXTRA_README.get(name, ())),
        "  test_main.c          the check;  reference.txt  its reference values",
        "  Makefile, README.txt",
        "",
        "Functions (inputs -> outputs, sizes as rows or rows x cols, column-major; dense but the Jacobians",
        "marked sparse with their number of nonzeros, stored as CasADi's compressed columns: fn_sparsity_out)",
    ]
    for e in entries_:
        lines += [f"  {e.name}.c", f"      {_signature(e.fn)}", f"      {_DOC[e.kind]}"]
    lines += ["", "Model sizes"]
    for fam in families:
        lines.append(f"  {fam.name}: " + ", ".join(f"{k} {v}" for k, v in fam.sizes.items()))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- reference values


def _inputs(entry: Entry, fam: Family, s: Sample, rng: np.random.Generator) -> list[np.ndarray]:
    """Inputs of a function at an operating point: refs near the outputs there, the model weights."""
    if entry.kind == "stage_targets":
        return [_target_column(rng, fam.standing)]
    if entry.kind == "stage_problem":
        return [_problem_column(rng, fam.standing, fam.sizes["N_DOF"])]
    if entry.kind == "pack_state":
        return [_state_vector(rng, fam.standing, fam.sizes["N_DOF"]), _rotation(rng, 0.3).ravel()]
    if entry.kind == "rebase":
        return [rng.normal(scale=0.3, size=3), _rotation(rng, 0.3).ravel()]
    if entry.kind == "control_cycle":  # a measured state near the sample's, the sample's stage, some feedback
        n_dof, nx, nu = fam.sizes["N_DOF"], fam.sizes["NX"], fam.sizes["NU"]
        return [_state_vector(rng, fam.standing, n_dof), s.x, s.x + 0.01 * rng.normal(size=nx), s.u,
                0.01 * rng.normal(size=nx * nu), rng.integers(2, size=2), fam.data["surface"],
                _rotation(rng, 0.2).ravel(), [rng.uniform()]]
    if entry.kind in ("constraint", "terminal_constraint"):  # the model's own parameters: the first of the inner's
        x, p = entry.fn.size1_in(0), entry.fn.size1_in(entry.fn.n_in() - 1)
        head = [s.x[:x], s.u] if entry.kind == "constraint" else [s.x[:x]]
        return [*head, (s.p if entry.kind == "constraint" else s.p_terminal)[:p]]
    st, te = fam.stage, fam.terminal
    y = np.asarray(st.output(s.x, s.u, s.p)).ravel()
    ref, w = y + 0.1 * rng.normal(size=y.size), np.asarray(st.weights, dtype=float)
    y_n = np.asarray(te.output(s.x, s.p_terminal)).ravel()
    ref_n, w_n = y_n + 0.1 * rng.normal(size=y_n.size), np.asarray(te.weights, dtype=float)
    nx, nu = st.nx, st.nu
    if entry.kind in ("dynamics", "output"):
        return [s.x, s.u, s.p]
    if entry.kind == "terminal_output":
        return [s.x, s.p_terminal]
    if entry.kind == "linearization":
        return [s.x, s.u, s.p, ref, w]
    if entry.kind == "rollout":
        dx = 0.01 * rng.normal(size=nx) * np.maximum(1.0, np.abs(s.x))
        return [s.x + dx, s.x, s.u, 0.01 * rng.normal(size=nu), 0.01 * rng.normal(size=nu * nx),
                1e-3 * rng.normal(size=nx), s.p, ref, w, np.array([rng.uniform(0.25, 1.0)])]
    return [s.x, s.p_terminal, ref_n, w_n]  # terminal_linearization, terminal_cost


def _target_column(rng: np.random.Generator, stand: Standing) -> np.ndarray:
    """An input of `stage_targets`: a CD-MPC interval (`_cd_operating_point`) in a random contact mode, a swing
    foot moving to its next footstep, a random instant in it, an inertia near the robot's standing one, an L_hat,
    the charts of the base rotation (`_charts`) and an R̄ tilted from the start's."""
    from formulations import centroidal as cd

    contact = [(1, 1), (1, 0), (0, 1)][rng.integers(3)]
    x0, u = _cd_operating_point(rng, contact, rng.uniform(0.0, 10.0), stand)
    tau = u[cd.U["tau"]][0]
    x1 = x0 + 0.05 * rng.normal(size=cd.NX)
    x1[cd.X["t"]] = x0[cd.X["t"]] + tau
    for side, c in zip(cd.FEET, contact):
        x1[cd.X[f"{side}_pos"]] = x0[cd.X[f"{side}_pos"]] + (0.0 if c else [0.15, 0.0, 0.0])
        x1[cd.X[f"{side}_rpy"]] = x0[cd.X[f"{side}_rpy"]] + (0.0 if c else rng.normal(scale=0.1, size=3))
    parts = {"x_start": x0, "x_end": x1, "u": u, "contact": contact, "elapsed": rng.uniform(0.0, tau),
             "inertia": stand.inertia + stand.inertia_noise(rng), "l_hat": rng.normal(scale=0.5, size=3),
             "rate": rng.uniform(0.8, 1.2)}
    parts["chart_start"], parts["chart_end"] = _charts(rng)
    parts["r_bar"] = _rotation(rng, 0.2) @ parts["chart_start"]
    col = np.zeros(TARGET_IN["r_bar"].stop)
    for name, value in parts.items():
        col[TARGET_IN[name]] = np.ravel(value)  # R̄ row-major, as WholeBodyMPC.problem passes it
    return col


def _unit_quaternions(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    from hmpc import rotations

    return np.array([rotations.quat_exp(rng.normal(scale=scale, size=3)) for _ in range(n)])


def _problem_column(rng: np.random.Generator, stand: Standing, n_dof: int) -> np.ndarray:
    """An input of `stage_problem`: a `_target_column`, then a reference near the robot standing (joint angles and
    rates, random contact kinds, normals within 0.2 rad of up, frictions, sole poses and twists, and the soles at a
    key frame near them)."""
    from formulations import contact as wc

    slots = problem_inputs(n_dof)
    normals = [_rotation(rng, 0.1)[:, 2] for _ in range(2)]  # tilted normals: the z axes of small rotations
    parts = {"targets": _target_column(rng, stand), "theta": rng.normal(scale=0.3, size=n_dof),
             "dtheta": rng.normal(size=n_dof), "kind": rng.integers(len(wc.KINDS), size=2),
             "normal": normals, "friction": rng.uniform(0.4, 1.2, size=2),
             "foot_pos": stand.feet + rng.normal(scale=0.02, size=(2, 3)), "foot_quat": _unit_quaternions(rng, 2, 0.2),
             "foot_vel": rng.normal(scale=0.3, size=(2, 3)), "foot_omega": rng.normal(scale=0.5, size=(2, 3)),
             "key_foot_pos": stand.feet + rng.normal(scale=0.02, size=(2, 3)),
             "key_foot_quat": _unit_quaternions(rng, 2, 0.2)}
    col = np.zeros(slots["key_foot_quat"].stop)
    for name, value in parts.items():
        col[slots[name]] = np.ravel(value)
    return col


def _state_vector(rng: np.random.Generator, stand: Standing, n_dof: int) -> np.ndarray:
    """A `RobotState.vector` near standing: base at the CoM height, a quaternion of up to a few tenths of a radian
    (not normalized: `pack_state` normalizes it), joint angles and rates, base twist."""
    from hmpc.robot.state import RobotState

    quat = _unit_quaternions(rng, 1, 0.3)[0] * rng.uniform(0.9, 1.1)
    pos, theta = stand.com + rng.normal(scale=0.02, size=3), rng.normal(scale=0.3, size=n_dof)
    vel, omega, dtheta = rng.normal(scale=0.2, size=3), rng.normal(scale=0.5, size=3), rng.normal(size=n_dof)
    return RobotState(pos, quat, theta, vel, omega, dtheta).vector()


def _numbers(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))  # repr: the shortest string that reads back exactly


def _vector(key: str, values) -> str:
    values = np.ravel(np.asarray(values, dtype=float))
    return f"{key} {values.size} {_numbers(values)}"


def _function_reference(entry: Entry, fam: Family, seed: int) -> list[str]:
    rng = np.random.default_rng([seed, sum(map(ord, entry.name))])
    lines = [f"function {entry.name} {len(fam.samples)}"]
    fn = entry.fn
    for s in fam.samples:
        args = [np.asarray(a, dtype=float).ravel() for a in _inputs(entry, fam, s, rng)]
        for i, a in enumerate(args):
            if a.size != fn.nnz_in(i):
                raise ValueError(f"{entry.name}: input {i} needs {fn.nnz_in(i)} numbers, got {a.size}")
            lines.append(f"in {i} {a.size} {_numbers(a)}")
        outs = fn.call([ca.reshape(ca.DM(a), fn.size1_in(i), fn.size2_in(i)) for i, a in enumerate(args)])
        for i, o in enumerate(outs):
            v = np.array(o.nonzeros(), dtype=float)
            if not np.all(np.isfinite(v)):
                raise RuntimeError(f"{entry.name}: output {fn.name_out(i)} is not finite at a reference input")
            lines.append(f"out {i} {v.size} {_numbers(v)}")
    return lines


def _ddp_reference(fam: Family, seed: int) -> list[str]:
    """A short DDP solve on DDP_N stages by the Python DDP: references from a rollout of the samples' inputs (the
    unconstrained problem: the tree's DDP check is of the inner solver, `hmpc_ddp_solve`; the augmented Lagrangian
    around it is checked in the trees of `hmpc.deploy.ocp_tree`)."""
    st, te = replace(fam.stage, constraint=None), fam.terminal
    rng = np.random.default_rng([seed, 99])
    n = DDP_N
    picks = [fam.samples[k % len(fam.samples)] for k in range(n)]
    x0 = picks[0].x
    us_ref = np.array([s.u for s in picks])
    params = [s.p for s in picks] + [picks[0].p_terminal]
    xs_ref = [x0]
    for k in range(n):
        xs_ref.append(np.asarray(st.dynamics(xs_ref[k], us_ref[k], params[k])).ravel())
    refs = [np.asarray(st.output(xs_ref[k], us_ref[k], params[k])).ravel() for k in range(n)]
    refs.append(np.asarray(te.output(xs_ref[n], params[n])).ravel())
    refs = [r + 0.05 * rng.normal(size=r.size) for r in refs]
    ocp = OCP([st] * n, te, x0, params=params, refs=refs)
    xs0 = np.tile(x0, (n + 1, 1))
    us0 = us_ref * (1.0 + 0.05 * rng.normal(size=us_ref.shape))
    return ddp_block(fam.name, ocp, DDP_OPTIONS, xs0, us0, DDP(ocp, DDP_OPTIONS).solve(xs0, us0))


def ddp_block(prefix: str, ocp: OCP, options: DDPOptions, xs0: np.ndarray, us0: np.ndarray, sol: Solution) -> list[str]:
    """The `ddp` block of reference.txt (codegen/test_main.c): `ocp`, whose stages share the functions PREFIX_*,
    solved from (xs0, us0) with `options`, its data and the Python `DDP`'s solution `sol`."""
    st, te, n = ocp.stages[0], ocp.terminal, ocp.N
    gains = np.zeros((n, st.nu, st.nx)) if sol.gains is None else sol.gains  # (not compared without a policy)
    o = options
    opts = [o.max_iter, o.tol, o.mu0, o.mu_min, o.mu_max, o.mu_factor, o.alpha_min, o.accept_ratio, o.merit_rho,
            int(o.final_expansion)]
    return [
        f"ddp {prefix} {n} {st.nx} {st.nu} {st.npar} {st.ny} {te.npar} {te.ny}",
        _vector("options", opts), _vector("x0", ocp.x0), _vector("params", np.concatenate(ocp.params)),
        _vector("refs", np.concatenate(ocp.refs)), _vector("weights", np.concatenate(ocp.weights)),
        _vector("xs", xs0), _vector("us", us0),
        f"result {STATUS_CODES[sol.info['status']]} {sol.iterations} {sol.cost!r} {sol.max_defect!r}",
        _vector("xs", sol.xs), _vector("us", sol.us), _vector("gains", gains),  # (N, nu, nx) C order
    ]


def constrained_ddp_block(prefix: str, ocp: OCP, inner: OCP, options: DDPOptions, rho0: float, xs0: np.ndarray,
                          us0: np.ndarray, sol: Solution) -> list[str]:
    """The `ddp_al` block of reference.txt (codegen/test_main.c): the constrained `ocp`, whose stages share one
    model, solved by the augmented Lagrangian from (xs0, us0), zero multipliers and penalty rho0 with `options`:
    its inner problem `inner` (the functions PREFIX_*) at those multipliers, and the Python `DDP`'s solution."""
    st, te, n = inner.stages[0], inner.terminal, ocp.N
    nc, nc_n = ocp.stages[0].nc, ocp.terminal.nc
    o = options
    opts = [o.max_iter, o.tol, o.mu0, o.mu_min, o.mu_max, o.mu_factor, o.alpha_min, o.accept_ratio, o.merit_rho,
            int(o.final_expansion)]
    bounds = [(c.lower, c.upper) if c is not None else (np.zeros(0), np.zeros(0))
              for c in (ocp.stages[0].constraint, ocp.terminal.constraint)]
    lam = [np.zeros(m.nc) if v is None else v for m, v in zip([*ocp.stages, ocp.terminal], sol.info["multipliers"])]
    return [
        f"ddp_al {prefix} {n} {st.nx} {st.nu} {st.npar} {st.ny} {te.npar} {te.ny} {nc} {nc_n}",
        _vector("options", opts), _vector("al", [o.constraint_tol, o.rho_factor, o.rho_max, o.max_outer, rho0]),
        _vector("lower", bounds[0][0]), _vector("upper", bounds[0][1]), _vector("lower_N", bounds[1][0]),
        _vector("upper_N", bounds[1][1]), _vector("x0", ocp.x0), _vector("params", np.concatenate(inner.params)),
        _vector("refs", np.concatenate(inner.refs)), _vector("weights", np.concatenate(inner.weights)),
        _vector("xs", xs0), _vector("us", us0),
        f"result {STATUS_CODES[sol.info['status']]} {sol.iterations} {sol.info['outer_iterations']} {sol.cost!r} "
        f"{sol.info['constraint_violation']!r}",
        _vector("xs", sol.xs), _vector("us", sol.us), _vector("multipliers", np.concatenate(lam)),
    ]


@dataclass
class WBProblemCase:
    """A WB-MPC problem of a robot dancing part 1 of the built-in dance, for the `wb_problem` check: the CD-MPC's
    second plan, a solve starting inside its window from the reference state there (perturbed), what
    `hmpc_wb_problem` takes (the gather's sources, the table rows it reads) and the controller's problem
    (`WholeBodyMPC.problem`) and columns."""

    t0: float
    dt: float
    horizon: int
    measured: object  # the RobotState the solve starts from
    gather: StageGather
    plan: object  # CDPlan
    rows: np.ndarray  # the table rows the gather reads (sorted)
    columns: np.ndarray
    problem: object  # WBProblem
    mpc: object  # the WholeBodyMPC that built it

    @property
    def state(self) -> np.ndarray:
        """The measured state as `hmpc_wb_problem` takes it (`RobotState.vector`)."""
        return self.measured.vector()

    @property
    def r_bar(self) -> np.ndarray:
        """The measured base rotation R̄ (3, 3)."""
        return self.measured.rot

    def controller_ms(self, runs: int = 200) -> dict[str, float]:
        """Median times [ms] of the controller on this problem, beside the tree's C-only calls (`make bench`):
        building it (`WholeBodyMPC.problem`: Python driving the gather and the generated functions) and the whole
        cold solve (`WholeBodyMPC.solve`: the problem, the initial guess and the C DDP)."""
        state = self.measured
        out = {}
        for key, call in (("problem_ms", lambda: self.mpc.problem(self.t0, state, self.plan)),
                          ("solve_ms", lambda: self.mpc.solve(self.t0, state, self.plan))):
            times = []
            for _ in range(runs + 1):  # the first builds what is built once (the solver)
                start = time.perf_counter()
                call()
                times.append(1e3 * (time.perf_counter() - start))
            out[key] = float(np.median(times[1:]))
        return out


def _part1_cd_mpc(robot: Robot):
    """The controller's CD-MPC (default options) of part 1 of the built-in dance on `robot`, before its first solve:
    the source of the tree's CD-MPC and WB-MPC step checks."""
    from hmpc import choreography
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.mpc.cd import CentroidalMPC

    return CentroidalMPC(ReferenceMotion(choreography.load("part1", robot), robot))


def wb_problem_case(robot: Robot, seed: int = SEED) -> WBProblemCase:
    """The robot's `WBProblemCase` (seeded)."""
    from hmpc.mpc.wb import WholeBodyMPC
    from hmpc.robot.state import RobotState

    cd = _part1_cd_mpc(robot)
    reference = cd.reference
    cd.solve(0)
    plan = cd.solve(1)
    wb = WholeBodyMPC(reference, cd)
    rng = np.random.default_rng([seed, 7])
    t0 = float(plan.times[0] + rng.uniform(0.1, 0.3))
    ref = reference.whole_body(np.array([t0]))
    n = robot.n_dof
    state = RobotState(ref.base_pos[0] + rng.normal(scale=0.01, size=3), ref.base_quat[0],
                       ref.theta[0] + rng.normal(scale=0.02, size=n), ref.base_vel[0] + rng.normal(scale=0.05, size=3),
                       ref.base_omega[0] + rng.normal(scale=0.1, size=3), ref.dtheta[0] + rng.normal(scale=0.1, size=n))
    table = reference.table()
    gather = StageGather(table, cd.key_times, problem_inputs(n), TARGET_IN)
    dt, horizon = wb.options.dt, wb.options.horizon
    times = wb.stage_times(t0)
    used = np.concatenate([table.index(cd.reference_time(plan, times)[0]), gather.key_rows(plan)])
    columns = gather(plan, t0, dt, horizon + 1, state.rot)
    return WBProblemCase(t0, dt, horizon, state, gather, plan, np.unique(used), columns, wb.problem(t0, state, plan),
                         wb)


def _wb_problem_reference(case: WBProblemCase, fam: Family) -> list[str]:
    """The `wb_problem` block of reference.txt (codegen/test_main.c): `case`'s inputs of `hmpc_wb_problem` (the
    plan's arrays whole, the table's fields at the rows read) and its outputs by CasADi from the family's
    wb_stage_problem and wb_pack_state (the controller's problem agrees: tests/test_deploy.py)."""
    g, n = case.gather, case.horizon
    table, plan = g.table, case.plan
    ti = g.target_in
    lines = [f"wb_problem wb {n} {g.width} {len(g.sources(plan))}",
             _vector("grid", [case.t0, case.dt, table.t0, table.dt, len(table.wb.t)]),
             _vector("times", plan.times), _vector("key_times", g.key_times[plan.k0:plan.k0 + len(plan.times)]),
             _vector("key_rows", g.key_rows(plan)),
             _vector("columns_at", [ti["elapsed"].start, ti["rate"].start, ti["r_bar"].start])]
    for a, dest, row in g.sources(plan):
        rows = case.rows if row in (REFERENCE, KEY) else np.arange(len(a))
        lines += [_vector("segment", [row, dest.start, a.shape[1], len(rows)]), _vector("rows", rows),
                  _vector("data", a[rows])]
    outs, pack_fn = _stage_problems(case, fam), fam.extras["pack_state"]
    ny_n = fam.sizes["NY_N"]
    r_bar_t = ca.reshape(ca.DM(case.r_bar.ravel()), 3, 3)  # R̄ row-major read column-major, as the C reads it
    x0 = np.array(pack_fn.call([ca.DM(case.state), r_bar_t])[0].nonzeros(), dtype=float)
    return [*lines, _vector("state", case.state), _vector("r_bar", case.r_bar), _vector("columns", case.columns),
            _vector("targets", [o[0] for o in outs]), _vector("params", [o[1] for o in outs]),
            _vector("refs", np.concatenate([*(o[2] for o in outs[:n]), outs[n][2][:ny_n]])), _vector("x0", x0)]


def _stage_problems(case: WBProblemCase, fam: Family) -> list[list[np.ndarray]]:
    """(targets, p, y_ref) of each of `case`'s stage columns, by CasADi from the family's wb_stage_problem."""
    fn = fam.extras["stage_problem"]
    return [[np.array(o.nonzeros(), dtype=float) for o in fn.call([ca.DM(c)])] for c in case.columns]


def _wb_reference(case: WBProblemCase, fam: Family) -> list[str]:
    """The WB-MPC tree's checks of a controller's problem: building it (`wb_problem`), solving it (`ddp_al`, and
    `wb_step` with the tree's own data), and the next solve's warm start from that solution (`wb_warm_start`)."""
    targets = np.array([o[0] for o in _stage_problems(case, fam)])
    return [*_wb_problem_reference(case, fam), *_wb_solve_reference(case, targets), *_wb_warm_start_reference(case)]


def _wb_warm_start_reference(case: WBProblemCase, later: float = 0.013) -> list[str]:
    """The `wb_warm_start` block of reference.txt: the controller's solution of `case`, then the initial guess and
    the multipliers' start of a solve `later` [s] from the state there turned and moved (another R-bar), as
    `WholeBodyMPC.initial_guess` and its multipliers' start make them."""
    from hmpc.robot.state import RobotState
    from hmpc.rotations import quat_exp, quat_multiply

    wb, n, state = case.mpc, case.horizon, case.measured
    warm = wb.solve(case.t0, state, case.plan)
    t1 = case.t0 + later
    turned = RobotState(state.pos + [0.01, -0.005, 0.0], quat_multiply(quat_exp(np.array([0.02, -0.03, 0.1])),
                                                                      state.quat), state.theta, state.vel,
                        state.omega, state.dtheta)
    problem = wb.problem(t1, turned, case.plan)
    xs, us = wb.initial_guess(problem, t1, warm)
    lam = np.array(wb.multipliers_start(t1, warm)["multipliers"][:-1])
    return [f"wb_warm_start wb {n}", _vector("grid", [t1, case.dt, warm.t0]), _vector("x0", problem.ocp.x0),
            _vector("r_bar", problem.r_bar), _vector("r_bar_prev", warm.r_bar), _vector("xs_prev", warm.xs),
            _vector("us_prev", warm.us), _vector("lam_prev", warm.multipliers), _vector("xs", xs), _vector("us", us),
            _vector("lam", lam)]


def _wb_solve_reference(case: WBProblemCase, targets: np.ndarray) -> list[str]:
    """The `ddp_al wb` and `wb_step wb` blocks of reference.txt: `case`'s WB-MPC problem solved as the controller
    solves it (its options: iterations, one outer iteration, the penalty; a cold start: the measured state held,
    the reference wrenches of `targets` (the stages', (N + 1) x TARGET_OUT), zero multipliers) by the Python DDP,
    which `hmpc_ddp_solve_al` must repeat in C from the inner problem's data, and `hmpc_wb_solve` from the problem's
    and the tree's own weights and options."""
    wb, ocp = case.mpc, case.problem.ocp
    options = wb_solve_options()
    xs0, us0 = wb.initial_guess(case.problem, case.t0, None)
    sol = DDP(ocp, options).solve(xs0, us0)
    al = AugmentedLagrangian(ocp)
    lam0, rho0 = al.start(None, None, options.rho0)
    n = case.horizon
    step = [f"wb_step wb {n}", _vector("x0", ocp.x0), _vector("params", np.concatenate(ocp.params)),
            _vector("refs", np.concatenate(ocp.refs)), _vector("targets", targets),  # a cold start's wrenches
            f"result {STATUS_CODES[sol.info['status']]} {sol.iterations}", _vector("xs", sol.xs),
            _vector("us", sol.us), _vector("multipliers", np.concatenate(sol.info["multipliers"][:-1]))]
    return [*constrained_ddp_block("wb", ocp, al.inner_ocp(ocp, lam0, rho0), options, rho0, xs0, us0, sol), *step]


def cd_step_reference(robot: Robot, feet_offset: float = 1e-3) -> list[str]:
    """The `cd_step cd` blocks of reference.txt (codegen/test_main.c): the CD-MPC's first two solves of part 1 of the
    built-in dance as the controller makes them, the cold start of key frame 0 and the switch to key frame 1 from
    its plan, each with the stance soles measured `feet_offset` [m] off where the plan (the reference) puts them:
    the window's data (`CentroidalMPC.window_reference`, `cd_mpc_ocp`), the previous plan, the start
    (`CentroidalMPC.window_start`) and the solution of the Python DDP with the controller's options from there."""
    mpc = _part1_cd_mpc(robot)
    opt, x = mpc.options, cdm.X
    feet_at = [x[f"{side}_pos"] for side in cdm.FEET]
    lines, prev = [], None
    for k0 in (0, 1):
        ref = mpc.window_reference(k0)
        shift = 0 if prev is None else k0 - prev.k0
        predicted = ref.x_ref[0] if prev is None else prev.xs[shift]
        feet = np.array([predicted[a] + feet_offset * np.array([1.0, -0.5, 0.25]) for a in feet_at])
        x0, xs0, us0, start_al = mpc.window_start(k0, ref, feet)
        ocp = cdm.cd_mpc_ocp(mpc.models, ref, x0)
        first = prev is None
        ddp = DDP(ocp, replace(opt.ddp_options(), max_iter=opt.iteration_limit(first), tol=opt.tol))
        if not first:
            ddp.augmented_lagrangian.last_violation = prev.violation  # as the controller's solver remembers it
        sol = ddp.solve(xs0, us0, **start_al)
        lam0 = start_al["multipliers"][:-1] if start_al else [np.zeros(m.nc) for m in ocp.stages]
        rho0 = start_al["rho"] if start_al else opt.penalty
        bounds = [(m.constraint.lower, m.constraint.upper) for m in ocp.stages]
        lines += [f"cd_step cd {ocp.N} {shift} {opt.iteration_limit(first)}",
                  _vector("stance0", ref.contacts[0]), _vector("feet", feet), _vector("x_ref", ref.x_ref),
                  _vector("u_ref", ref.u_ref), _vector("params", np.concatenate(ocp.params)),
                  _vector("refs", np.concatenate(ocp.refs)), _vector("lower", [b[0] for b in bounds]),
                  _vector("upper", [b[1] for b in bounds])]
        if not first:
            lines += [_vector("xs_prev", prev.xs), _vector("us_prev", prev.us),
                      _vector("lam_prev", np.concatenate(prev.multipliers[:-1])),
                      _vector("prev", [prev.rho, prev.violation])]
        lines += [_vector("x0", x0), _vector("xs", xs0), _vector("us", us0), _vector("lam", np.concatenate(lam0)),
                  _vector("rho", [rho0]), f"result {STATUS_CODES[sol.info['status']]} {sol.iterations}",
                  _vector("xs", sol.xs), _vector("us", sol.us),
                  _vector("multipliers", np.concatenate(sol.info["multipliers"][:-1])),
                  _vector("rho", [sol.info["rho"]])]
        prev = mpc.solve(k0, feet)  # the controller's plan: the next window starts from it
    return lines


def cd_switch_ms(robot: Robot, runs: int = 50) -> float:
    """Median time [ms] of the controller's CD-MPC solve at the switch `cd_step_reference` checks (key frame 1 of
    part 1 from the plan of key frame 0, the soles where that plan puts them): `CentroidalMPC.solve`, its window's
    reference and OCP built in Python, the solve in C; beside `make bench`'s cd_step cd/switch."""
    mpc = _part1_cd_mpc(robot)
    first = mpc.solve(0)
    times = []
    for _ in range(runs + 1):  # the first builds the window's solver
        mpc.plan = first
        start = time.perf_counter()
        mpc.solve(1)
        times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times[1:]))


def _cd_data(fam: Family) -> str:
    """cd_data.c: what `hmpc_cd_solve` solves with (cd_step.h), from the family's weights and the CD-MPC's options."""
    opt = CDMPCOptions()
    o = replace(opt.ddp_options(), max_iter=opt.iterations, tol=opt.tol)
    return _solver_data("cd", "The CD-MPC's weights and solver options", fam.data, ("weights", "weights_N"), o,
                        [f"const int hmpc_cd_first_iterations = {opt.iteration_limit(True)};"])


def _solver_data(name: str, what: str, data: dict[str, np.ndarray], arrays: Sequence[str], o: DDPOptions,
                 extra: Sequence[str] = ()) -> str:
    """NAME_data.c of a deployment tree's MPC: `what` (a comment), the `arrays` of `data` (const double
    hmpc_NAME_KEY[]), its DDP and augmented Lagrangian options `o` and first penalty, then the `extra` lines."""
    return "\n".join([
        f"/* {what} as the controller has them", f" * (generated by hmpc.deploy.tree; see {name}_step.h). */",
        "#include <math.h>", "", f'#include "{name}_step.h"', "",
        *(f"const double hmpc_{name}_{k}[{data[k].size}] = {{{_c_doubles(data[k])}}};" for k in arrays),
        f"const hmpc_ddp_options hmpc_{name}_ddp_options = {_c_ddp_options(o)};",
        f"const hmpc_ddp_al_options hmpc_{name}_al_options = {_c_al_options(o)};",
        f"const double hmpc_{name}_rho0 = {o.rho0!r};", *extra, ""])


def _c_ddp_options(o: DDPOptions) -> str:
    """The C initializer of `o` as a hmpc_ddp_options (codegen/ddp.h), without a callback."""
    numbers = _c_doubles([o.tol, o.mu0, o.mu_min, o.mu_max, o.mu_factor, o.alpha_min, o.accept_ratio, o.merit_rho])
    return f"{{{o.max_iter}, {numbers}, {int(o.final_expansion)}, NULL, NULL}}"


def _c_al_options(o: DDPOptions) -> str:
    """The C initializer of `o`'s outer loop as a hmpc_ddp_al_options (codegen/ddp.h)."""
    return f"{{{_c_doubles([o.constraint_tol, o.rho_factor, o.rho_max])}, {o.max_outer}}}"


def wb_solve_options() -> DDPOptions:
    """The DDP options the controller solves its WB-MPC problems with: its solver's, with a solve's iterations and
    tolerance."""
    opt = WBMPCOptions()
    return replace(opt.ddp_options(), max_iter=opt.iterations, tol=opt.tol)


def _c_doubles(values) -> str:
    return ", ".join("INFINITY" if v == np.inf else "-INFINITY" if v == -np.inf else repr(float(v))
                     for v in np.ravel(values))


def _wb_data(fam: Family) -> str:
    """wb_data.c: what `hmpc_wb_solve` solves with (wb_step.h), from the family's data and `wb_solve_options`."""
    d = fam.data
    return _solver_data("wb", "The WB-MPC's weights, constraint bounds and solver options", d,
                        ("weights", "weights_N", "lower", "upper"), wb_solve_options(), [
        f"const int hmpc_wb_wrench_inputs[12] = {{{', '.join(str(int(i)) for i in d['wrench_inputs'])}}};",
        f"const int hmpc_wb_wrench_targets[12] = {{{', '.join(str(int(i)) for i in d['wrench_targets'])}}};"])


def reference_text(families: list[Family], entries_: list[Entry], seed: int = SEED, extra: Sequence[str] = ()) -> str:
    """reference.txt: every function at its family's samples, one DDP solve per family, then the `extra` lines
    (more `ddp` blocks)."""
    by_name = {f.name: f for f in families}
    lines = ["hmpc-reference 1"]
    for e in entries_:
        lines += _function_reference(e, by_name[e.family], seed)
    for fam in families:
        lines += _ddp_reference(fam, seed)
    return "\n".join([*lines, *extra, "end", ""])


# ---------------------------------------------------------------- the tree


def _compiler_version() -> str:
    cc = os.environ.get("CC") or "cc"
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return f"{cc}: {proc.stdout.splitlines()[0] if proc.stdout else proc.stderr.strip()}"
    except (OSError, subprocess.SubprocessError):
        return f"{cc}: not found"


def _read_stamp(out: Path) -> dict:
    try:
        return json.loads((out / STAMP).read_text())
    except (OSError, ValueError):
        return {}


def _clean(out: Path, stamp: dict) -> None:
    """Remove the files of an earlier tree (by its stamp) and the build products."""
    old = list(stamp.get("files", [])) + [f[:-2] + ".o" for f in stamp.get("files", []) if f.endswith(".c")]
    for name in {*old, *BUILD_PRODUCTS, STAMP}:
        path = out / name
        if path.is_file() and path.parent == out:
            path.unlink()


def _parse_include(include: Sequence[str] | str) -> tuple[str, ...]:
    items = [include] if isinstance(include, str) else list(include)
    items = [p.strip() for item in items for p in item.split(",") if p.strip()]
    unknown = [p for p in items if p not in FAMILIES]
    if unknown or not items:
        raise InputError(None, f"include: choose among {', '.join(FAMILIES)} (got {', '.join(items) or 'nothing'})")
    return tuple(f for f in FAMILIES if f in items)


def write_tree(robot: Robot | str | Path | None, out: Path | str, *, compile_check: bool = True,
               include: Sequence[str] | str = FAMILIES, jobs: int | None = None) -> DeployResult:
    """Write (or keep, when its content hash is unchanged) the C tree of `robot` in `out`; see the module docstring.

    include: the families, "cd" and/or "wb". compile_check: run `make -j<jobs> test` (default jobs: the CPU
    count) and raise RuntimeError if it fails. Returns the tree, its functions, files and compile_s, the
    wall time of that build (0.0 when the tree was already there).
    """
    robot = robot if isinstance(robot, Robot) else Robot.load(robot)
    tree_stamp(out)  # a bad `out` fails before the models are built
    families = [_FAMILY_BUILDERS[name](robot) for name in _parse_include(include)]
    stand = standing(robot)
    near = (f"The reference inputs are near {robot.name} standing in its nominal posture: CoM at "
            f"({', '.join(f'{c:.3f}' for c in stand.com)}) m, {stand.height:.3f} m above the soles, soles at y = "
            f"{stand.feet[0, 1]:+.3f} / {stand.feet[1, 1]:+.3f} m.")
    info = TreeInfo(robot.name, f"robot {robot.name}", "the CD-MPC / WB-MPC model functions", (*ROBOT_INTRO, "", near))
    by_name = {fam.name: fam for fam in families}
    sources: dict[str, str] = {}
    for name, hand_written, data in (("cd", CD_SOURCES, _cd_data), ("wb", WB_SOURCES, _wb_data)):
        if name in by_name:
            sources |= {f: (TEMPLATES / f).read_text() for f in hand_written} | {f"{name}_data.c": data(by_name[name])}

    def reference() -> list[str]:
        return [*(cd_step_reference(robot) if "cd" in by_name else ()),
                *(_wb_reference(wb_problem_case(robot), by_name["wb"]) if "wb" in by_name else ())]

    return write_families(out, families, info, compile_check=compile_check, jobs=jobs, extra_sources=sources,
                          extra_reference=reference)


def tree_stamp(out: Path | str) -> dict:
    """The stamp of the tree in `out` ({} where there is none); InputError if `out` is a file, or a folder that is
    not empty and holds no tree."""
    out = Path(out)
    stamp = _read_stamp(out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "is not a directory")
    if not stamp and out.is_dir() and any(out.iterdir()):
        raise InputError(out, "is not empty and holds no hmpc C tree: choose a new or empty directory")
    return stamp


def write_families(out: Path | str, families: Sequence[Family], info: TreeInfo, *, compile_check: bool = True,
                   jobs: int | None = None, extra_reference: Sequence[str] | Callable[[], Sequence[str]] = (),
                   key: bytes = b"", extra_sources: dict[str, str] | None = None) -> DeployResult:
    """Write (or keep) the C tree of the models `families` in `out`, as `write_tree` does for a robot's.

    extra_reference: more lines for reference.txt before its end (`ddp_block`s), or a call that makes them (only
    when the tree is written); key: what they and the families' samples follow from beyond this module's source
    (reference.txt is left out of the content hash); extra_sources: hand-written C (name -> text; the .c files
    compiled into the library with the solver's flags).
    """
    out = Path(out)
    stamp = tree_stamp(out)
    all_entries = [e for fam in families for e in entries(fam)]
    names = [e.name for e in all_entries]
    generated = [(e, *_generate(e.fn)) for e in all_entries]
    sources = {f"{e.name}.c": src for e, src, _ in generated}
    files = {
        **sources,
        "hmpc_models.h": _header(info, families, [(e, h) for e, _, h in generated],
                                 [n[:-2] for n in sorted(extra_sources or {}) if n.endswith(".h")]),
        "hmpc_models.c": _registry(names),
        "ddp.c": (TEMPLATES / "ddp.c").read_text(),
        "ddp.h": (TEMPLATES / "ddp.h").read_text(),
        "test_main.c": (TEMPLATES / "test_main.c").read_text(),
        **(extra_sources or {}),
        "Makefile": _makefile(info, sources, [n for n in extra_sources or {} if n.endswith(".c")]),
        "README.txt": _readme(info, all_entries, families, list(extra_sources or {})),
    }
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(f"{name}\0{files[name]}\0".encode())
    digest.update(Path(__file__).read_bytes())  # the reference inputs and the DDP problem are defined here
    digest.update(key)
    digest.update(_compiler_version().encode())
    digest_key = digest.hexdigest()[:32]
    listed = sorted([*files, "reference.txt"])

    same = stamp.get("hash") == digest_key and all((out / f).is_file() for f in listed)
    if same and (stamp.get("checked") or not compile_check):
        return DeployResult(out, names, 0.0, listed, cached=True)
    if not same:  # a new tree; (the same one, never checked: keep what make built from the unchanged files)
        out.mkdir(parents=True, exist_ok=True)
        _clean(out, stamp)
    extra = extra_reference() if callable(extra_reference) else extra_reference
    files["reference.txt"] = reference_text(list(families), all_entries, extra=extra)
    for name, text in files.items():
        path = out / name
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)
    compile_s, log = 0.0, ""
    record = {"hash": digest_key, "checked": False, "name": info.name, "functions": names, "files": listed}
    (out / STAMP).write_text(json.dumps(record, indent=1))  # unchecked until `make test` passes
    if compile_check:
        compile_s, log = build(out, jobs)
        (out / STAMP).write_text(json.dumps({**record, "checked": True, "compile_s": compile_s}, indent=1))
    return DeployResult(out, names, compile_s, listed, log=log)


def bench_tree(out: Path, runs: int = 200, jobs: int | None = None) -> dict[str, dict[str, float]]:
    """`make bench` in a built tree: per timed call ("ddp cd", "wb_problem wb", ...) its median, min and max [ms] over
    `runs` runs (C only, no Python in the loop)."""
    _, log = build(out, jobs, "bench", (f"BENCH_RUNS={runs}",))
    found = re.findall(r"^bench (\S+)\s+(\S+)\s+\d+ runs: median ([\d.]+) ms, min ([\d.]+), max ([\d.]+)$", log, re.M)
    return {f"{what} {name}": {"median_ms": float(med), "min_ms": float(lo), "max_ms": float(hi)}
            for what, name, med, lo, hi in found}


def build(out: Path, jobs: int | None = None, target: str = "test", variables: Sequence[str] = ()) -> tuple[float, str]:
    """Run `make -j<jobs> <target>` in the tree; (wall time [s], output). RuntimeError if make fails."""
    make = shutil.which("make")
    if make is None:
        raise RuntimeError("make is not installed: cannot build the C tree")
    jobs = jobs or os.cpu_count() or 1
    start = time.perf_counter()
    proc = subprocess.run([make, f"-j{jobs}", target, *variables], cwd=out, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    log = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise RuntimeError(f"`make {target}` in {out} failed (exit {proc.returncode}): {log.strip()[-2000:]}")
    return elapsed, log
