"""The protocol every solver back-end implements (`Solver`), with what they share: the default and shifted
initial guesses, the check that new data keep the structure a solver was built for, per-iteration callbacks.

A solver is built for the *models* of an OCP (its stage and terminal `StageModel`/`TerminalModel` Functions and
sizes, its horizon): that is what it compiles or transcribes. It reads the OCP's *data* (x0, parameters,
references, weights, and the models' bounds where a back-end enforces them) at every solve. `set_problem` gives it
another OCP of the same models, e.g. each MPC window, and refuses one of other models with a ValueError that
names what differs; `ocp` is read-only.
"""

from __future__ import annotations

import hashlib
import threading
from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Iterable
from typing import Protocol

import numpy as np

from hmpc.ocp import OCP, Solution, StageModel, TerminalModel
from hmpc.solvers.callbacks import Callback, CallbackVerbose, Reporter


class SolverOptions(Protocol):
    """What the options dataclass of every back-end holds (DDPOptions, NLPOptions): defaults of a solve."""

    max_iter: int
    tol: float
    verbose: bool


def model_key(stage: StageModel) -> tuple[int, int, int]:
    """What a stage model's compiled or transcribed functions depend on: its dynamics and output Functions and its
    `Constraint` (not its box bounds, which are data); stages with one key share their functions."""
    return id(stage.dynamics), id(stage.output), id(stage.constraint)


def terminal_key(terminal: TerminalModel) -> tuple[int, int]:
    """`model_key` of a terminal model: its output Function and its `Constraint`."""
    return id(terminal.output), id(terminal.constraint)


def content_key(model: StageModel | TerminalModel) -> tuple:
    """What a model's Functions compute, by content (the SHA-256 of each one's serialized form: name, inputs,
    outputs, operations; its constraint's bounds): models rebuilt alike (the same robot and options, new Function
    objects) share it, where `model_key` tells Function objects apart. A serialization of each Function (about 40
    ms for the WB-MPC's, a fortieth of building its DDP functions): for building, not solving."""
    c = model.constraint
    fns = (getattr(model, "dynamics", None), model.output, None if c is None else c.function)
    bounds = () if c is None else (c.lower.tobytes(), c.upper.tobytes())
    digests = (None if f is None else hashlib.sha256(f.serialize().encode()).hexdigest() for f in fns)
    return (type(model).__name__, *digests, *bounds)


class Recent:
    """The last `size` values put, by key (least recently used out first; safe to share between threads): what
    models rebuilt alike reuse once the models that built it are gone."""

    def __init__(self, size: int) -> None:
        self.size, self._items, self._lock = size, OrderedDict(), threading.Lock()

    def get(self, key):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
            return self._items.get(key)

    def put(self, key, value) -> None:
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


def _function_names(model: StageModel | TerminalModel) -> str:
    c = "" if model.constraint is None else f", constraint {model.constraint.function.name()!r}"
    if isinstance(model, StageModel):
        return f"dynamics {model.dynamics.name()!r}, output {model.output.name()!r}{c}"
    return f"output {model.output.name()!r}{c}"


def _differ(new: StageModel | TerminalModel, old: StageModel | TerminalModel) -> str:
    """How the Functions of two models differ, for a message."""
    a, b = _function_names(new), _function_names(old)
    return f"{a}, not {b}" if a != b else f"{a}, but other Function objects"


def _models_key(ocp: OCP) -> tuple:
    """The `model_key` of every stage, then the terminal's `terminal_key`."""
    return (*map(model_key, ocp.stages), terminal_key(ocp.terminal))


def _sizes(values: list) -> list:
    """Sizes of numpy arrays (fast); anything else makes the caller look closer."""
    return [getattr(v, "size", None) for v in values]


def shift(xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Warm start for the next MPC solve: drop the first stage and repeat the last."""
    return np.concatenate([xs[1:], xs[-1:]]), np.concatenate([us[1:], us[-1:]])


class Solver(ABC):
    """A back-end of an `OCP` (see the module docstring): `ddp`, `cddp`, `ipopt`, `fatrop`."""

    name: str
    options: SolverOptions
    prints_iterations = True  # options.verbose adds a CallbackVerbose (False: the back-end prints its own log)

    def __init__(self, ocp: OCP) -> None:
        nus = {s.nu for s in ocp.stages}
        if len(nus) != 1:
            raise ValueError(f"{type(self).__name__}: every stage must have the same input size")
        self.nx, self.nu = ocp.nx, nus.pop()
        # what it is built for: the models (kept alive, so that the ids of their Functions stay theirs) and sizes
        self._models = (tuple(ocp.stages), ocp.terminal)
        self._models_key = _models_key(ocp)
        everything: list[StageModel | TerminalModel] = [*ocp.stages, ocp.terminal]
        self._npar, self._ny = [m.npar for m in everything], [m.ny for m in everything]
        self._check_data(ocp, type(self).__name__)
        self._ocp = ocp
        self._callbacks: tuple[Callback, ...] = ()

    @property
    def ocp(self) -> OCP:
        """The OCP whose data the next solve reads (read-only: give new data with `set_problem`)."""
        return self._ocp

    def set_problem(self, ocp: OCP) -> None:
        """Solve `ocp` from now on: an OCP of the models this solver was built for (the same Functions and horizon)
        with its own data; ValueError naming what differs otherwise."""
        who = f"{type(self).__name__}.set_problem"
        self._check_models(ocp, who)
        self._check_data(ocp, who)
        self._ocp = ocp

    def _checked_ocp(self) -> OCP:
        """The OCP of a solve, its stages checked against the models this solver was built for (its stage list
        may have been changed in place since `set_problem`)."""
        self._check_models(self._ocp, f"{type(self).__name__}.solve")
        return self._ocp

    def _check_models(self, ocp: OCP, who: str) -> None:
        """ValueError naming the first difference unless `ocp` has, stage by stage and at the terminal, the model
        Functions this solver was built for."""
        stages, terminal = self._models
        if ocp.terminal is terminal and tuple(ocp.stages) == stages:  # the same (immutable) models: compared in C
            return
        if _models_key(ocp) == self._models_key:
            return
        if ocp.N != len(stages):
            raise ValueError(f"{who}: the OCP has horizon N = {ocp.N}, the solver was built for N = {len(stages)}")
        for k, (new, old) in enumerate(zip(ocp.stages, stages)):
            if model_key(new) != model_key(old):
                raise ValueError(f"{who}: stage {k} of the OCP has other model Functions than the solver was built "
                                 f"for ({_differ(new, old)})")
        raise ValueError(f"{who}: the OCP's terminal has another model Function than the solver was built for "
                         f"({_differ(ocp.terminal, terminal)})")

    def _check_data(self, ocp: OCP, who: str) -> None:
        """ValueError naming the entry unless x0, and the parameters, references and weights of every stage and the
        terminal, have the sizes of the models this solver was built for."""
        if np.size(ocp.x0) != self.nx:
            raise ValueError(f"{who}: the OCP's x0 has {np.size(ocp.x0)} entries, the models' state {self.nx}")
        for name, sizes, what in (("params", self._npar, "parameters"), ("refs", self._ny, "outputs"),
                                  ("weights", self._ny, "outputs")):
            values = getattr(ocp, name)
            if _sizes(values) == sizes:
                continue
            if len(values) != len(sizes):
                raise ValueError(f"{who}: the OCP has {len(values)} {name}, its N + 1 = {len(sizes)} models need one "
                                 "each")
            for k, (v, n) in enumerate(zip(values, sizes)):
                if np.size(v) != n:
                    raise ValueError(f"{who}: the OCP's {name}[{k}] has {np.size(v)} entries, its model has {n} {what}")

    @property
    def callbacks(self) -> tuple[Callback, ...]:
        """Called once per iteration of every solve (hmpc.solvers.callbacks); empty by default."""
        return self._callbacks

    @callbacks.setter
    def callbacks(self, callbacks: Iterable[Callback]) -> None:
        callbacks = tuple(callbacks)
        if not all(callable(cb) for cb in callbacks):
            raise TypeError(f"{type(self).__name__}.callbacks: every callback must be callable")
        self._callbacks = callbacks

    def _reporter(self, t0: float) -> Reporter:
        """The callbacks of one solve started at t0 (time.perf_counter()), with a printer if options.verbose."""
        printer = (CallbackVerbose(),) if self.options.verbose and self.prints_iterations else ()
        return Reporter(self.name, self._callbacks + printer, t0)

    def _limits(self, max_iter: int | None, tol: float | None) -> tuple[int, float]:
        """The iteration limit and tolerance of a solve: the arguments, or the options' where None."""
        return (self.options.max_iter if max_iter is None else max_iter,
                self.options.tol if tol is None else tol)

    def initial_guess(self, xs_init=None, us_init=None) -> tuple[np.ndarray, np.ndarray]:
        """(xs (N+1, nx), us (N, nu)) of a solve, new float arrays: the guess given, or every state x0, every
        input 0."""
        ocp = self._ocp
        N = ocp.N
        x0 = np.asarray(ocp.x0, dtype=float)
        xs = np.tile(x0, (N + 1, 1)) if xs_init is None else np.array(xs_init, dtype=float).reshape(N + 1, self.nx)
        us = np.zeros((N, self.nu)) if us_init is None else np.array(us_init, dtype=float).reshape(N, self.nu)
        return xs, us

    def warm_start_shift(self, solution: Solution) -> tuple[np.ndarray, np.ndarray]:
        """(xs, us) for the next receding-horizon solve: `shift` of the solution."""
        return shift(solution.xs, solution.us)

    @abstractmethod
    def solve(self, xs_init=None, us_init=None, max_iter: int | None = None, tol: float | None = None) -> Solution:
        """Solve the current OCP from (xs_init, us_init) (default `initial_guess`), with the options' iteration
        limit and tolerance unless given."""

    @abstractmethod
    def for_thread(self) -> Solver:
        """A solver of this one's models for use on another thread at the same time (its own OCP, callbacks
        copied, sharing whatever compiled parts are safe to share)."""

