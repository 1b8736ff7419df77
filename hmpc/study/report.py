"""Study figures and computation-time table of a dance run (paper Figs. 8 and 9, Table II).

`draw_run(DIR)` reads the folder that `hmpc dance --out DIR` writes, ``log.npz`` (through
`hmpc.loop.log_schema`: its robot, choreography and options are recorded in it) and, when
present, ``summary.json`` (the fall, for the title), and writes into DIR:

* ``footsteps.png`` (Fig. 8 top): the ground plane x-y [m] of the world frame, equal aspect.
  The robot's sole rectangle (robot metadata, sole frame) stands at every reference footstep
  (`log_schema.footsteps`). The CoM (solid) and ZMP (dotted) paths of the
  reference, CD-MPC, WB-MPC and measured motion are drawn over it.
* ``com_zmp.png`` (Fig. 8 bottom): x and y [m] (world) of CoM and ZMP over time, the four
  sources, with the key-frame times as faint vertical lines.
* ``angular_momentum.png`` (Fig. 9): the global angular momentum L about the CoM (world
  axes) [kg m^2/s] x, y, z of the four sources, and the local angular momentum L_hat (of
  the joint motion, base-frame axes) of the reference and the measured motion.
* ``joint_tracking.png``: reference and measured angles [rad] of the torso, shoulder, hip and
  knee joints, and the RMS tracking error [rad] of every joint.
* ``cop.png``: per foot (left, right), the centre of pressure x and y [m] in the measured sole frame (x
  forward, y left) over time: planned (the WB-MPC's applied wrench on the contact plane,
  `log_schema.planned_cop`) and measured (MuJoCo's contact forces), with the sole's edges x_min, x_max and
  y_min, y_max as lines, and the choreography's contact kind of each interval (`log_schema.contact_kinds`)
  shaded: free white, flat grey, toe and heel coloured. On a toe (heel) contact both lie on x = x_max (x_min).
* ``solve_times.png``: the wall-clock time [ms] of every solve, plotted at the simulation time
  [s] where it starts: CD-MPC, and WB-MPC coloured by thread. The deadline is drawn too.
* ``timing.md`` and ``timing.csv`` (Table II): the rows of `timing_table`.

Time is simulation time [s] throughout. NaN samples, such as the ZMP in flight, are gaps in
the curves and are left out of RMS values. A log cut short by a fall or an interruption is
drawn as far as it goes (a log without a control cycle is an InputError). A run with no CD
solve gets an empty CD-MPC row.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from formulations.common import STANDARD_GRAVITY
from hmpc.errors import InputError
from hmpc.loop import log_schema
from hmpc.loop.support import sole_corners
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot

DEADLINE_MS = 20.0  # WB-MPC release delay [ms] of a run without one (HybridOptions.debug())
MPCS = (("cd", "CD-MPC"), ("wb", "WB-MPC"))
JOINT_WORDS = ("torso", "shoulder", "hip", "knee")  # the joints joint_tracking.png draws
MAX_JOINT_PANELS = 16
DPI = 110


@dataclass(frozen=True)
class Source:
    """One of the motions compared: its label, log key prefix and colour."""

    label: str
    prefix: str
    color: str


REFERENCE = Source("reference", "ref_", "0.35")
CD = Source("CD-MPC", "cd_", "tab:blue")
WB = Source("WB-MPC", "wb_", "tab:orange")
MEASURED = Source("measured", "", "tab:green")
SOURCES = (REFERENCE, CD, WB, MEASURED)
FOOT_COLORS = {"left": "tab:purple", "right": "tab:red"}


def timing_table(log: Mapping[str, np.ndarray], deadline_ms: float = DEADLINE_MS) -> list[dict]:
    """Table II, one row per MPC (CD-MPC, WB-MPC): `solves`, `iterations_median`, `mean_ms`,
    `median_ms`, `max_ms`, `ms_per_iteration` (total time over total iterations), `failures`
    (solve_ok false: for CD-MPC, not converged within its iterations; for WB-MPC, non-finite)
    and, for WB-MPC, `over_deadline_share` (fraction of solves longer than deadline_ms).
    Times are wall-clock ms. Statistics of an MPC without solves are None."""
    kind = np.asarray(log["solve_kind"]).astype(str)
    ok = np.asarray(log["solve_ok"], dtype=bool)
    rows = []
    for key, label in MPCS:
        sel = kind == key
        ms = np.asarray(log["solve_ms"], dtype=float)[sel]
        its = np.asarray(log["solve_iterations"], dtype=float)[sel]
        some = len(ms) > 0
        rows.append({
            "mpc": label, "solves": int(sel.sum()),
            "iterations_median": float(np.median(its)) if some else None,
            "mean_ms": float(ms.mean()) if some else None,
            "median_ms": float(np.median(ms)) if some else None,
            "max_ms": float(ms.max()) if some else None,
            "ms_per_iteration": float(ms.sum() / its.sum()) if its.sum() > 0 else None,
            "failures": int(np.sum(~ok[sel])),
            "over_deadline_share": float(np.mean(ms > deadline_ms)) if some and key == "wb" else None,
        })
    return rows


def draw_run(run_dir: Path, robot: str | Path | None = None, deadline_ms: float | None = None) -> list[Path]:
    """Draw the figures and write the timing table of a run folder (see the module docstring);
    returns the paths written. `robot` (a ROBOT argument) overrides the log's robot, which gives
    the sole rectangles and the weight; `deadline_ms` the run's WB-MPC delay (else DEADLINE_MS)."""
    run_dir = Path(run_dir)
    log_path = run_dir / log_schema.LOG_NAME
    log = log_schema.load(log_path)
    log_schema.require_rows(log, log_path, "draw")
    if deadline_ms is None:
        deadline_ms = 1e3 * float(log_schema.read_json(log, "options").get("delay") or 0.0) or DEADLINE_MS
    summary = _load_summary(run_dir / "summary.json")
    model = _robot(robot if robot is not None else log_schema.robot_spec(log), log_path)
    soles = {side: model.meta.feet[side].sole for side in SIDES}
    title = _run_title(log, summary)
    figures = {
        "footsteps.png": _footsteps_figure(log, soles),
        "com_zmp.png": _com_zmp_figure(log),
        "angular_momentum.png": _angular_momentum_figure(log),
        "joint_tracking.png": _joint_tracking_figure(log),
        "cop.png": _cop_figure(log, soles, model.mass * STANDARD_GRAVITY),
        "solve_times.png": _solve_times_figure(log, deadline_ms),
    }
    paths = [_save(fig, run_dir / name, title) for name, fig in figures.items()]
    rows = timing_table(log, deadline_ms)
    return paths + [_write_csv(rows, run_dir / "timing.csv"),
                    _write_markdown(rows, run_dir / "timing.md", f"{title}; WB-MPC deadline {deadline_ms:g} ms")]


# --- inputs -------------------------------------------------------------------------------


def _load_summary(path: Path) -> dict:
    if not path.is_file():
        return {}
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a run summary (JSON): {exc}") from None
    return summary if isinstance(summary, dict) else {}


def _robot(spec: str | Path | None, log_path: Path) -> Robot:
    """The run's robot (its metadata gives the sole rectangles (x_min, x_max, y_min, y_max) [m], sole frame; its
    model the mass)."""
    try:
        return Robot.load(spec)
    except InputError as exc:
        raise InputError(log_path, f"run_info: robot of the run: {exc}") from None


def _run_title(log: Mapping[str, np.ndarray], summary: Mapping) -> str:
    run = log_schema.read_json(log, "run_info")
    span = summary.get("sim_time", float(log["t"][-1] - log["t"][0]))
    head = f"{run.get('choreography', 'a choreography')} on {run.get('robot', 'the robot')}, {span:.2f} s"
    return head + (f" ({summary['fall']})" if summary.get("fell") else "")


# --- plotting helpers -------------------------------------------------------------------


def _figure(width: float, height: float) -> Figure:
    """A figure on its own Agg canvas: no pyplot state, the user's backend untouched."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path, title: str) -> Path:
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=DPI)
    fig.clear()
    return path


def _plot_sources(ax: Axes, log: Mapping[str, np.ndarray], signal: str, xy: Callable[[np.ndarray], tuple],
                  sources: Sequence[Source] = SOURCES, **style) -> None:
    """One line per source of its `signal` (log key prefix + signal), drawn at xy(values)."""
    for src in sources:
        ax.plot(*xy(log[src.prefix + signal]), color=src.color, label=src.label, lw=1.2, **style)


def _over_time(log: Mapping[str, np.ndarray], column: int) -> Callable[[np.ndarray], tuple]:
    return lambda values: (log["t"], values[:, column])


def _ground_path(values: np.ndarray) -> tuple:
    return values[:, 0], values[:, 1]


def _key_lines(ax: Axes, log: Mapping[str, np.ndarray]) -> None:
    t = log["t"]
    if len(t):
        for tk in log["key_times"][(log["key_times"] >= t[0]) & (log["key_times"] <= t[-1])]:
            ax.axvline(tk, color="0.6", lw=0.5, alpha=0.4, zorder=0)


PUSH_COLOR = "tab:red"


def _push_marks(ax: Axes, log: Mapping[str, np.ndarray], signal: str, column: int | None) -> None:
    """Each push of the run (`log_schema.push_windows`) on a plot of the measured `signal`: over time
    (`column` the axis: x 0, y 1), a line at its start and an arrow along its force's component there; on the
    ground plane (`column` None), an arrow from the signal's point at its start along the force."""
    t = log["t"]
    for p in log_schema.push_windows(log):
        if not len(t) or not t[0] <= p["time"] <= t[-1]:
            continue
        k = int(np.searchsorted(t, p["time"]))
        point = np.asarray(log[signal][min(k, len(t) - 1)], dtype=float)
        unit = np.asarray(p["force"][:2], dtype=float) / max(np.linalg.norm(p["force"][:2]), 1e-12)
        label = f"push {p['impulse']:g} N s, {p['direction']:g} deg"
        if column is None:
            start, tip = point[:2], point[:2] + 0.1 * unit  # 10 cm long on the ground
        else:
            ax.axvline(p["time"], color=PUSH_COLOR, lw=0.8, ls="--", zorder=1)
            span = np.diff(ax.get_ylim())[0]
            start, tip = (p["time"], point[column]), (p["time"], point[column] + 0.25 * span * unit[column])
        ax.plot(*start, "o", color=PUSH_COLOR, ms=4, zorder=4)
        ax.annotate("", xy=tip, xytext=start, zorder=4, arrowprops={"arrowstyle": "-|>", "color": PUSH_COLOR,
                                                                    "lw": 1.2, "shrinkA": 0, "shrinkB": 0})
        ax.text(*tip, f" {label}", fontsize=7, color=PUSH_COLOR, zorder=4)


def _time_axes(fig: Figure, rows: int, cols: int) -> np.ndarray:
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    return axes


# --- figures ------------------------------------------------------------------------------


def _footsteps_figure(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple]) -> Figure:
    fig = _figure(9.0, 6.0)
    ax = fig.subplots()
    for side, corners in _footprints(log, soles):
        ax.add_patch(Polygon(corners, closed=True, fc=to_rgba(FOOT_COLORS[side], 0.12), ec=FOOT_COLORS[side], lw=0.8))
    _plot_sources(ax, log, "com", _ground_path)
    _plot_sources(ax, log, "zmp", _ground_path, ls=":")
    _push_marks(ax, log, "com", None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set(xlabel="x [m] (world)", ylabel="y [m] (world)", title="Footsteps (reference stance phases), CoM and ZMP")
    handles = [Line2D([], [], color=s.color, label=s.label) for s in SOURCES] + [
        Line2D([], [], color="k", label="CoM"), Line2D([], [], color="k", ls=":", label="ZMP")] + [
        Patch(fc=to_rgba(c, 0.12), ec=c, label=f"{side} sole") for side, c in FOOT_COLORS.items()]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _com_zmp_figure(log: Mapping[str, np.ndarray]) -> Figure:
    fig = _figure(11.0, 6.5)
    axes = _time_axes(fig, 2, 2)
    for col, (signal, name) in enumerate((("com", "CoM"), ("zmp", "ZMP"))):
        for row, axis in enumerate("xy"):
            ax = axes[row, col]
            _plot_sources(ax, log, signal, _over_time(log, row))
            _key_lines(ax, log)
            _push_marks(ax, log, signal, row)
            ax.set(ylabel=f"{name} {axis} [m]", title=f"{name} {axis} (world)")
    axes[0, 1].legend(fontsize=8)
    return fig


def _angular_momentum_figure(log: Mapping[str, np.ndarray]) -> Figure:
    fig = _figure(11.0, 8.0)
    axes = _time_axes(fig, 3, 2)
    for row, axis in enumerate("xyz"):
        panels = ((0, "L", SOURCES, "global L, about the CoM, world"),
                  (1, "L_hat", (REFERENCE, MEASURED), "local L_hat, base frame"))
        for col, signal, sources, what in panels:
            ax = axes[row, col]
            _plot_sources(ax, log, signal, _over_time(log, row), sources)
            _key_lines(ax, log)
            ax.set(ylabel=f"{signal} {axis} [kg m²/s]", title=f"{what}: {axis}")
    axes[0, 0].legend(fontsize=8)
    axes[0, 1].legend(fontsize=8)
    return fig


def _joint_tracking_figure(log: Mapping[str, np.ndarray]) -> Figure:
    names = [str(n) for n in log["joint_names"]]
    shown = _shown_joints(names)
    cols = 4
    rows = -(-len(shown) // cols)
    fig = _figure(13.0, 2.0 * rows + 3.5)
    grid = fig.add_gridspec(rows + 1, cols, height_ratios=[1.0] * rows + [1.4])
    for n, j in enumerate(shown):
        ax = fig.add_subplot(grid[n // cols, n % cols])
        ax.plot(log["t"], log["ref_theta"][:, j], color=REFERENCE.color, ls="--", lw=1.2, label=REFERENCE.label)
        ax.plot(log["t"], log["theta"][:, j], color=MEASURED.color, lw=1.2, label=MEASURED.label)
        _key_lines(ax, log)
        ax.set(title=names[j], xlabel="time [s]", ylabel="angle [rad]")
        ax.grid(alpha=0.3)
        if n == 0:
            ax.legend(fontsize=7)
    bars = fig.add_subplot(grid[rows, :])
    rms = _rms(log["theta"] - log["ref_theta"])
    bars.bar(np.arange(len(names)), rms, color=[MEASURED.color if j in shown else "0.6" for j in range(len(names))])
    bars.set_xticks(np.arange(len(names)), names, rotation=60, ha="right", fontsize=7)
    bars.set(ylabel="RMS error [rad]", title="RMS joint tracking error, measured - reference (coloured: drawn above)")
    bars.grid(alpha=0.3, axis="y")
    return fig


KIND_COLORS = {"free": "white", "flat": to_rgba("0.5", 0.18), "toe": to_rgba("tab:blue", 0.2),
               "heel": to_rgba("tab:purple", 0.22)}  # the shading of each contact kind in cop.png


def _cop_figure(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple], weight: float) -> Figure:
    fig = _figure(12.0, 6.5)
    axes = _time_axes(fig, 2, 2)
    t, kinds = log["t"], log_schema.contact_kinds(log)
    planned = log_schema.in_sole_frame(log, log_schema.planned_cop(log, soles, weight))
    measured = log_schema.in_sole_frame(log, log["foot_cop"])
    for col, side in enumerate(SIDES):
        for row, axis in enumerate("xy"):
            ax = axes[row, col]
            _kind_spans(ax, t, kinds[:, col])
            edges = soles[side][2 * row:2 * row + 2]
            for edge in edges:
                ax.axhline(edge, color="k", ls="--", lw=0.8, zorder=2)
            ax.plot(t, planned[:, col, row], color=WB.color, lw=1.2, label="planned (WB-MPC)", zorder=3)
            ax.plot(t, measured[:, col, row], color=MEASURED.color, lw=1.0, label="measured (MuJoCo)", zorder=3)
            ax.set_ylim(*_cop_limits(edges, planned[:, col, row], measured[:, col, row]))
            ax.set(ylabel=f"CoP {axis} [m]", title=f"{side} sole: CoP {axis} (sole frame, "
                                                   f"{'forward' if axis == 'x' else 'left'})")
    handles = [Line2D([], [], color=WB.color, label="planned (WB-MPC)"),
               Line2D([], [], color=MEASURED.color, label="measured (MuJoCo)"),
               Line2D([], [], color="k", ls="--", lw=0.8, label="sole edges")] + [
        Patch(fc=c, ec="0.6", lw=0.5, label=f"{kind} contact") for kind, c in KIND_COLORS.items()]
    axes[0, 1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    return fig


def _kind_spans(ax: Axes, t: np.ndarray, kinds: np.ndarray) -> None:
    """Shade each run of one contact kind over time (KIND_COLORS; free left white), up to the next run's start."""
    for kind, color in KIND_COLORS.items():
        if kind == "free":
            continue
        for a, b in log_schema.runs(kinds == kind):
            ax.axvspan(t[a], t[min(b, len(t) - 1)], fc=color, ec="none", zorder=0)


def _cop_limits(edges: Sequence[float], *curves: np.ndarray) -> tuple[float, float]:
    """Axis limits [m] over the sole's edges and the curves' 0.5 to 99.5 percentiles (a spike does not squash
    the plot), with a margin of 15 % of the span."""
    values = np.concatenate([np.asarray(c, dtype=float) for c in curves])
    values = values[np.isfinite(values)]
    lo, hi = min(edges), max(edges)
    if len(values):
        lo, hi = min(lo, float(np.percentile(values, 0.5))), max(hi, float(np.percentile(values, 99.5)))
    margin = 0.15 * (hi - lo)
    return lo - margin, hi + margin


def _solve_times_figure(log: Mapping[str, np.ndarray], deadline_ms: float) -> Figure:
    fig = _figure(11.0, 4.5)
    ax = fig.subplots()
    kind = np.asarray(log["solve_kind"]).astype(str)
    start, ms, thread = log["solve_start"], log["solve_ms"], log["solve_thread"]
    wb = kind == "wb"
    for th in np.unique(thread[wb]):
        sel = wb & (thread == th)
        ax.plot(start[sel], ms[sel], ".", ms=3, color=f"C{int(th) % 10}", label=f"WB-MPC thread {int(th)}")
    cd = kind == "cd"
    if cd.any():
        ax.plot(start[cd], ms[cd], "D", ms=5, mfc="none", color="k", label="CD-MPC")
    ax.axhline(deadline_ms, color="tab:red", ls="--", lw=1.0, label=f"deadline {deadline_ms:g} ms")
    if len(ms) and np.nanmax(ms) > 10.0 * deadline_ms and np.nanmin(ms) > 0.0:
        ax.set_yscale("log")
    _key_lines(ax, log)
    ax.set(xlabel="solve start, simulation time [s]", ylabel="solve time [ms] (wall clock)",
           title=f"Solve times: {int(cd.sum())} CD-MPC, {int(wb.sum())} WB-MPC solves")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3, which="both")
    return fig


# --- figure data ----------------------------------------------------------------------


def _footprints(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple]) -> list[tuple[str, np.ndarray]]:
    """(side, sole corners (4, 2) [m]) of every reference footstep (`log_schema.footsteps`)."""
    return [(step.side, sole_corners(step.center, log_schema.yaw_matrix(step.yaw), soles[step.side]))
            for step in log_schema.footsteps(log)]


def _shown_joints(names: Sequence[str]) -> list[int]:
    """Indices of the joints drawn over time: those naming a JOINT_WORDS word (else the first ones)."""
    shown = [j for word in JOINT_WORDS for j, n in enumerate(names) if word in n]
    return (shown or list(range(len(names))))[:MAX_JOINT_PANELS]


def _rms(err: np.ndarray) -> np.ndarray:
    """RMS over rows of each column, NaN rows left out (0 where a column has no finite value)."""
    finite = np.isfinite(err)
    count = finite.sum(0)
    total = np.where(finite, err, 0.0) ** 2
    return np.sqrt(total.sum(0) / np.maximum(count, 1))


# --- table ----------------------------------------------------------------------------------

COLUMNS = (  # key, Markdown header, format
    ("mpc", "MPC", "{}"), ("solves", "solves", "{}"), ("iterations_median", "iterations (median)", "{:g}"),
    ("mean_ms", "mean [ms]", "{:.2f}"), ("median_ms", "median [ms]", "{:.2f}"), ("max_ms", "max [ms]", "{:.2f}"),
    ("ms_per_iteration", "per iteration [ms]", "{:.2f}"), ("failures", "not ok", "{}"),
    ("over_deadline_share", "over deadline", "{:.1%}"),
)


def _write_csv(rows: Sequence[Mapping], path: Path) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([key for key, _, _ in COLUMNS])
        writer.writerows([["" if row[key] is None else row[key] for key, _, _ in COLUMNS] for row in rows])
    return path


def _write_markdown(rows: Sequence[Mapping], path: Path, caption: str) -> Path:
    def cell(value, fmt: str) -> str:
        return "–" if value is None else fmt.format(value)

    lines = [f"Table II: computation time per MPC solve, wall clock ({caption}).", "",
             "| " + " | ".join(head for _, head, _ in COLUMNS) + " |",
             "|" + "|".join("---" if key == "mpc" else "---:" for key, _, _ in COLUMNS) + "|"]
    lines += ["| " + " | ".join(cell(row[key], fmt) for key, _, fmt in COLUMNS) + " |" for row in rows]
    lines += ["", "not ok: a CD-MPC solve that stopped on its iteration count before the tolerance (its plan is "
              "applied); a WB-MPC solve that returned non-finite values (the previous solution is kept)."]
    path.write_text("\n".join(lines) + "\n")
    return path
