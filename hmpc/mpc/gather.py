"""The WB-MPC problem's stage columns (`hmpc.mpc.wb.problem_inputs`), gathered from a CD-MPC plan and the reference
table.

A solve starting at t0 has stage times t_i = t0 + i dt. Each stage's column holds the plan's interval k holding
t_i (its key-frame states, inputs, contact, charts, contact kinds, normals and frictions), the time since the
interval's planned start, the rate of the CD-MPC's schedule there, the measured base rotation R̄, and the reference
table's rows at the stage's reference time (the choreography's time, re-timed by the plan: `CentroidalMPC.
reference_time`) and at the interval's first key frame (what a rolling foot's targets move with).

`problem_columns` is the definition, in numpy. `StageGather` is the same as one C call (codegen/gather.c and .h,
compiled once per machine, cached; the deployment tree has them too): it copies the rows with the same arithmetic,
so its columns are numpy's bit for bit (tests/test_gather.py), in about a tenth of the time. A plan's arrays are
bound once per plan, on first use.
"""

from __future__ import annotations

import ctypes as ct
import threading
from dataclasses import dataclass

import numpy as np

from formulations import contact as wrench_cone
from hmpc.choreography.reference import ReferenceTable
from hmpc.native.build import DEFAULT_FLAGS, c_sources, compile_source

# codegen/gather.c's row kinds: the interval's key frame, the next one, the reference time's table row, the table row
# of the interval's first key frame
INTERVAL, NEXT, REFERENCE, KEY = range(4)
FLAGS = (*DEFAULT_FLAGS, "-ffp-contract=off")  # no fused multiply-adds: numpy's roundings, operation by operation


def problem_columns(cd, plan, table: ReferenceTable, t: np.ndarray, r_bar: np.ndarray, slots: dict[str, slice],
                    target_in: dict[str, slice]) -> np.ndarray:
    """The stage columns (len(t), width) at stage times t [s] (numpy; see the module docstring). `cd` the
    `CentroidalMPC` (its re-timing and key-frame times), `plan` its `CDPlan`, r_bar (3, 3), `slots` the column's
    fields (`problem_inputs`), `target_in` those of its targets part (`TARGET_IN`)."""
    k, times = plan.interval(t), plan.times
    t_ref, rate = cd.reference_time(plan, t)
    wb, cen = table.at(t_ref)
    key = table.at(cd.key_times[plan.k0 + k])[0]
    n = len(t)
    out = np.empty((n, slots["key_foot_quat"].stop))
    for name, value in (("x_start", plan.xs[k]), ("x_end", plan.xs[k + 1]), ("u", plan.us[k]),
                        ("contact", plan.contact[k]), ("elapsed", (t - times[k])[:, None]),
                        ("inertia", cen.inertia.reshape(n, -1)), ("l_hat", cen.L_hat), ("rate", rate[:, None]),
                        ("chart_start", plan.charts[k].reshape(n, -1)),
                        ("chart_end", plan.charts[k + 1].reshape(n, -1)),
                        ("r_bar", np.broadcast_to(r_bar.ravel(), (n, 9)))):
        out[:, target_in[name]] = value
    for name, value in (("theta", wb.theta), ("dtheta", wb.dtheta), ("kind", wrench_cone.kind_codes(plan.kinds[k])),
                        ("normal", plan.normals[k].reshape(n, -1)), ("friction", plan.frictions[k]),
                        ("foot_pos", wb.foot_pos.reshape(n, -1)), ("foot_quat", wb.foot_quat.reshape(n, -1)),
                        ("foot_vel", wb.foot_vel.reshape(n, -1)), ("foot_omega", wb.foot_omega.reshape(n, -1)),
                        ("key_foot_pos", key.foot_pos.reshape(n, -1)), ("key_foot_quat", key.foot_quat.reshape(n, -1))):
        out[:, slots[name]] = value
    return out


class _Segment(ct.Structure):
    _fields_ = [("data", ct.c_void_p), ("stride", ct.c_longlong), ("width", ct.c_longlong), ("dest", ct.c_longlong),
                ("row", ct.c_longlong)]


class _Gather(ct.Structure):
    _fields_ = [("n_intervals", ct.c_longlong), ("times", ct.c_void_p), ("key_times", ct.c_void_p),
                ("key_rows", ct.c_void_p), ("table_t0", ct.c_double), ("table_dt", ct.c_double),
                ("table_rows", ct.c_longlong), ("segments", ct.c_void_p), ("n_segments", ct.c_longlong),
                ("elapsed_col", ct.c_longlong), ("rate_col", ct.c_longlong), ("r_bar_col", ct.c_longlong),
                ("width", ct.c_longlong)]


_LIBRARY: list[ct.PyDLL] = []
_LOCK = threading.Lock()


def _gather_function():
    """codegen/gather.c compiled (or from the cache) and loaded, once a process; it keeps the GIL (microseconds)."""
    with _LOCK:
        if not _LIBRARY:
            folder = c_sources()
            path, _ = compile_source((folder / "gather.c").read_text(), "hmpc_gather", (*FLAGS, f"-I{folder}"),
                                     key=((folder / "gather.h").read_text(),))
            _LIBRARY.append(ct.PyDLL(str(path)))
    fn = _LIBRARY[0].hmpc_wb_gather
    fn.restype = ct.c_int
    fn.argtypes = [ct.c_void_p, ct.c_double, ct.c_double, ct.c_longlong, ct.c_void_p, ct.c_void_p]
    return fn


@dataclass(frozen=True)
class _Bound:
    """One plan's gather description; immutable once made, so threads may share it."""

    plan: object
    gather: _Gather
    address: int  # of `gather`
    keep: tuple  # the arrays and segments the description points into


class StageGather:
    """`problem_columns` as one C call, for one reference table and column layout; safe to call from several
    threads (each call has its own output, each plan its own bound description)."""

    def __init__(self, table: ReferenceTable, key_times: np.ndarray, slots: dict[str, slice],
                 target_in: dict[str, slice]):
        self._fn = _gather_function()
        self.table, self.key_times = table, np.ascontiguousarray(key_times, dtype=float)
        self.slots, self.target_in = slots, target_in
        self.width = slots["key_foot_quat"].stop
        wb, cen = table.wb, table.cen
        self._reference = [(wb.theta, slots["theta"]), (wb.dtheta, slots["dtheta"]), (wb.foot_pos, slots["foot_pos"]),
                           (wb.foot_quat, slots["foot_quat"]), (wb.foot_vel, slots["foot_vel"]),
                           (wb.foot_omega, slots["foot_omega"]), (cen.inertia, target_in["inertia"]),
                           (cen.L_hat, target_in["l_hat"])]
        self._key = [(wb.foot_pos, slots["key_foot_pos"]), (wb.foot_quat, slots["key_foot_quat"])]
        self._bound: _Bound | None = None
        self._threads = threading.local()  # each thread's output buffers

    def __call__(self, plan, t0: float, dt: float, n_stages: int, r_bar: np.ndarray) -> np.ndarray:
        """The columns (n_stages, width) of stage times t0 + i dt [s] for `plan` (a `CDPlan`) and r_bar (3, 3)."""
        bound = self._bound
        if bound is None or bound.plan is not plan:
            self._bound = bound = self._bind(plan)
        buffers = getattr(self._threads, "buffers", None)
        if buffers is None or buffers[0].shape[0] != n_stages:
            buffers = self._threads.buffers = self._buffers(n_stages)
        out, rot, out_address, rot_address = buffers
        rot[...] = r_bar
        self._fn(bound.address, t0, dt, n_stages, rot_address, out_address)
        return out.copy()

    def _buffers(self, n_stages: int) -> tuple:
        """A thread's output and R̄ buffers and their addresses (looked up once: numpy takes over a microsecond)."""
        out, rot = np.empty((n_stages, self.width)), np.empty((3, 3))
        return out, rot, out.ctypes.data, rot.ctypes.data

    def sources(self, plan) -> list[tuple[np.ndarray, slice, int]]:
        """What the columns are gathered from: (source (rows, width), its slot in a column, its row kind) for the plan's
        arrays and the table's fields (each a C-contiguous float64 copy or view)."""
        ti, slots = self.target_in, self.slots
        kinds = wrench_cone.kind_codes(plan.kinds)
        plan_sources = [(plan.xs, ti["x_start"], INTERVAL), (plan.xs, ti["x_end"], NEXT), (plan.us, ti["u"], INTERVAL),
                        (plan.contact, ti["contact"], INTERVAL), (plan.charts, ti["chart_start"], INTERVAL),
                        (plan.charts, ti["chart_end"], NEXT), (kinds, slots["kind"], INTERVAL),
                        (plan.normals, slots["normal"], INTERVAL), (plan.frictions, slots["friction"], INTERVAL)]
        table = [*((a, s, REFERENCE) for a, s in self._reference), *((a, s, KEY) for a, s in self._key)]
        out = []
        for a, dest, row in [*plan_sources, *table]:
            a = np.ascontiguousarray(a, dtype=float).reshape(len(a), -1)
            if a.shape[1] != dest.stop - dest.start:
                raise ValueError(f"StageGather: a source of {a.shape[1]} columns for {dest.stop - dest.start}")
            out.append((a, dest, row))
        return out

    def key_rows(self, plan) -> np.ndarray:
        """The table row of each of the plan's intervals' first key frame (int64)."""
        keys = self.key_times[plan.k0:plan.k0 + len(plan.us)]
        return np.ascontiguousarray(self.table.index(keys), dtype=np.int64)

    def _bind(self, plan) -> _Bound:
        """The C description of `plan`'s gather: the segments pointing into its `sources`."""
        n = len(plan.us)
        times = np.ascontiguousarray(plan.times, dtype=float)
        keys = np.ascontiguousarray(self.key_times[plan.k0:plan.k0 + n + 1])
        key_rows = self.key_rows(plan)
        sources = self.sources(plan)
        segments = (_Segment * len(sources))()
        for seg, (a, dest, row) in zip(segments, sources):
            seg.data, seg.stride, seg.width, seg.dest, seg.row = a.ctypes.data, a.shape[1], a.shape[1], dest.start, row
        ti = self.target_in
        gather = _Gather(n, times.ctypes.data, keys.ctypes.data, key_rows.ctypes.data, self.table.t0, self.table.dt,
                         len(self.table.wb.t), ct.addressof(segments), len(sources), ti["elapsed"].start,
                         ti["rate"].start, ti["r_bar"].start, self.width)
        return _Bound(plan, gather, ct.addressof(gather), (times, keys, key_rows, sources, segments))
