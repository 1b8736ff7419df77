"""The figures of a study table (`hmpc study`, docs/studies.md), each drawn only where the study's inputs allow it:

* fall_rate.png: the share of runs that fell [%] against the push impulse [N s], a line per push direction
  (runs with no push at impulse 0 in every line; needs two impulses or more);
* com_err_vs_model_error.png: the CoM RMS error [m] (against the choreography's CoM) against the simulated
  robot's mass over the model's (`model_error.mass_scale`), runs without a push, marked by what else perturbs them
  (a CoM offset, other perturbations), a line through the runs of a mass scale alone (needs two mass scales);
* largest_impulse_survived.png: the largest push impulse [N s] survived against the time of the push [s, on the
  choreography's clock], a line per direction (needs two push times);
* push_outcomes.png: every pushed run at its push's time [s] and direction [deg] (random ones as drawn),
  survived or fell, marker size by impulse (needs two pushed runs).

Runs whose push direction is random share one line ("random directions") in the first and third figures.

Failed runs (an error, a dead worker) are left out of every figure.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

FIGURES = ("fall_rate.png", "com_err_vs_model_error.png", "largest_impulse_survived.png", "push_outcomes.png")
RANDOM_DIRECTIONS = "random directions"


def draw_study(rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """Draw the figures the rows (typed, `hmpc.study.study.read_table`) allow into `out`; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    ok = [r for r in rows if r.get("status") == "ok"]
    paths = []
    for name, draw in zip(FIGURES, (_fall_rate, _com_vs_mass, _largest_survived, _push_outcomes)):
        if draw(ok, Path(out) / name):
            paths.append(Path(out) / name)
    return paths


def _direction(row: Mapping[str, Any]) -> float | None:
    """The key of a pushed row's line: its push direction [deg], None where it was drawn at random."""
    if any(k.startswith("push.") and k.endswith(".direction") and v == "random" for k, v in row.items()):
        return None
    return float(row["push_direction"])


def _lines(by_dir: Mapping[float | None, Any]) -> list[tuple[str, Any]]:
    """(label, cells) of each line: fixed directions by angle, then the random ones."""
    keys = sorted(by_dir, key=lambda d: (d is None, d or 0.0))
    return [(RANDOM_DIRECTIONS if d is None else f"direction {d:g} deg", by_dir[d]) for d in keys]


def _fall_rate(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    impulses = {r["push_impulse"] for r in rows}
    if len(impulses) < 2:
        return False
    by_dir: dict[float | None, dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    unpushed = [r for r in rows if not r["push_impulse"]]
    for r in rows:
        if r["push_impulse"]:
            by_dir[_direction(r)][r["push_impulse"]].append(bool(r["fell"]))
    if not by_dir:
        return False
    fig, ax = _axes()
    for k, (d, cells) in enumerate(_lines(by_dir)):
        cells = dict(cells)
        if unpushed:
            cells[0.0] = [bool(r["fell"]) for r in unpushed]
        xs = sorted(cells)
        n = sum(len(cells[x]) for x in xs if x)
        ax.plot(xs, [100.0 * sum(cells[x]) / len(cells[x]) for x in xs], "o-", ms=7 - 1.2 * k, alpha=0.85,
                label=f"{d} ({n} pushed runs)")
    ax.set(xlabel="push impulse [N s]", ylabel="runs that fell [%]", ylim=(-5, 105),
           title="Fall rate against push impulse" + (f" (0 N s: {len(unpushed)} runs without a push)" if unpushed
                                                     else ""))
    ax.legend()
    return _save(fig, path)


OTHER_PERTURBATIONS = ("noise.", "latency.", "faults.", "friction", "torque_scale", "model_error.links.")


def _model_group(row: Mapping[str, Any]) -> str:
    """How an unpushed row is perturbed besides its mass scale: "mass", "CoM offset" or "other"."""
    if any(v is not None for k, v in row.items() if k.startswith(OTHER_PERTURBATIONS)):
        return "other"
    offset = row.get("model_error.com_offset")
    return "CoM offset" if offset is not None and any(json.loads(offset)) else "mass"


def _com_vs_mass(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    calm = [r for r in rows if not r["push_impulse"] and r.get("com_rms_err") is not None]
    scales = sorted({r["mass_scale"] for r in calm})
    if len(scales) < 2:
        return False
    fig, ax = _axes()
    styles = {"mass": ("o", "mass scaled only"), "CoM offset": ("s", "mass scaled, CoM moved"),
              "other": ("^", "with noise, latency, faults, ...")}
    for group, (marker, label) in styles.items():
        these = [r for r in calm if _model_group(r) == group]
        if these:
            ax.plot([r["mass_scale"] for r in these], [r["com_rms_err"] for r in these], marker, ls="none",
                    label=label, alpha=0.85)
    fell = [r for r in calm if r["fell"]]
    if fell:
        ax.plot([r["mass_scale"] for r in fell], [r["com_rms_err"] for r in fell], "rx", ms=10, label="fell")
    pure = [r for r in calm if _model_group(r) == "mass"]
    xs = sorted({r["mass_scale"] for r in pure})
    if len(xs) > 1:
        means = [sum(r["com_rms_err"] for r in pure if r["mass_scale"] == x) / sum(r["mass_scale"] == x for r in pure)
                 for x in xs]
        ax.plot(xs, means, "k-", lw=1)
    ax.set(xlabel="simulated mass / model mass", ylabel="CoM RMS error [m]",
           title=f"CoM tracking against model error ({len(calm)} runs without a push)")
    ax.legend()
    return _save(fig, path)


def _largest_survived(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    pushed = [r for r in rows if r["push_impulse"] and r.get("push_time") is not None]
    if len({r["push_time"] for r in pushed}) < 2:
        return False
    by_dir: dict[float | None, dict[float, float]] = defaultdict(dict)
    for r in pushed:
        cell = by_dir[_direction(r)]
        best = cell.get(r["push_time"], 0.0)
        cell[r["push_time"]] = max(best, 0.0 if r["fell"] else float(r["push_impulse"]))
    tested = max(r["push_impulse"] for r in pushed)
    fig, ax = _axes()
    for k, (d, cell) in enumerate(_lines(by_dir)):
        xs = sorted(cell)
        ax.plot(xs, [cell[x] for x in xs], "o-", ms=7 - 1.2 * k, alpha=0.85, label=d)
    ax.axhline(tested, color="0.6", ls="--", lw=1, label=f"largest tested ({tested:g} N s)")
    ax.set(xlabel="push time [s]", ylabel="largest impulse survived [N s]", ylim=(0, 1.1 * tested),
           title="The largest push survived over the dance (0: none survived)")
    ax.legend()
    return _save(fig, path)


def _push_outcomes(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    pushed = [r for r in rows if r["push_impulse"] and r.get("push_time") is not None
              and r.get("push_direction") not in (None, "random")]
    if len(pushed) < 2:
        return False
    fig, ax = _axes()
    top = max(float(r["push_impulse"]) for r in pushed)
    for fell, style, label in ((False, dict(marker="o", color="tab:green"), "survived"),
                               (True, dict(marker="x", color="tab:red"), "fell")):
        sel = [r for r in pushed if bool(r["fell"]) == fell]
        if sel:
            ax.scatter([r["push_time"] for r in sel], [float(r["push_direction"]) % 360.0 for r in sel],
                       s=[60.0 * float(r["push_impulse"]) / top for r in sel], label=f"{label} ({len(sel)})",
                       **style)
    low = min(float(r["push_impulse"]) for r in pushed)
    impulses = f"{top:g} N s" if low == top else f"{low:g}-{top:g} N s"
    ax.set(xlabel="push time [s]", ylabel="push direction [deg, 0: +x, 90: +y]", ylim=(-10, 370),
           yticks=range(0, 361, 90), title=f"Pushes and their outcome ({len(pushed)} runs, {impulses})")
    ax.legend()
    return _save(fig, path)


def _axes():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    ax.grid(alpha=0.3)
    return fig, ax


def _save(fig, path: Path) -> bool:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
