"""The figures of a study table (`hmpc study`, docs/studies.md), each drawn only where the study's inputs allow it:

* fall_rate.png: the share of runs that fell [%] against the push impulse [N s], a line per push direction
  (runs with no push at impulse 0 in every line; needs two impulses or more);
* com_err_vs_model_error.png: the CoM RMS error [m] (against the choreography's CoM) against the simulated
  robot's mass over the model's (`model_error.mass_scale`), runs without a push (needs two mass scales);
* largest_impulse_survived.png: the largest push impulse [N s] survived against the time of the push [s, on the
  choreography's clock], a line per direction (needs two push times).

Failed runs (an error, a dead worker) are left out of every figure.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

FIGURES = ("fall_rate.png", "com_err_vs_model_error.png", "largest_impulse_survived.png")


def draw_study(rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """Draw the figures the rows (typed, `hmpc.study.study.read_table`) allow into `out`; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    ok = [r for r in rows if r.get("status") == "ok"]
    paths = []
    for name, draw in zip(FIGURES, (_fall_rate, _com_vs_mass, _largest_survived)):
        if draw(ok, Path(out) / name):
            paths.append(Path(out) / name)
    return paths


def _direction(row: Mapping[str, Any]) -> str:
    d = row.get("push_direction")
    return "no push" if d is None else f"{d:g} deg"


def _fall_rate(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    impulses = {r["push_impulse"] for r in rows}
    if len(impulses) < 2:
        return False
    by_dir: dict[str, dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    unpushed = [r for r in rows if not r["push_impulse"]]
    for r in rows:
        if r["push_impulse"]:
            by_dir[_direction(r)][r["push_impulse"]].append(bool(r["fell"]))
    if not by_dir:
        return False
    fig, ax = _axes()
    for label, cells in sorted(by_dir.items()):
        cells = dict(cells)
        if unpushed:
            cells[0.0] = [bool(r["fell"]) for r in unpushed]
        xs = sorted(cells)
        ax.plot(xs, [100.0 * sum(cells[x]) / len(cells[x]) for x in xs], "o-", label=f"direction {label}")
    ax.set(xlabel="push impulse [N s]", ylabel="runs that fell [%]", ylim=(-5, 105),
           title=f"Fall rate against push impulse ({len(rows)} runs)")
    ax.legend()
    return _save(fig, path)


def _com_vs_mass(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    calm = [r for r in rows if not r["push_impulse"] and r.get("com_rms_err") is not None]
    scales = sorted({r["mass_scale"] for r in calm})
    if len(scales) < 2:
        return False
    fig, ax = _axes()
    fell = [r for r in calm if r["fell"]]
    stood = [r for r in calm if not r["fell"]]
    ax.plot([r["mass_scale"] for r in stood], [r["com_rms_err"] for r in stood], "o", label="danced on")
    if fell:
        ax.plot([r["mass_scale"] for r in fell], [r["com_rms_err"] for r in fell], "rx", label="fell (to the fall)")
    means = [sum(r["com_rms_err"] for r in calm if r["mass_scale"] == s) / sum(r["mass_scale"] == s for r in calm)
             for s in scales]
    ax.plot(scales, means, "k-", lw=1, label="mean")
    ax.set(xlabel="simulated mass / model mass", ylabel="CoM RMS error [m]",
           title=f"CoM tracking against model error ({len(calm)} runs without a push)")
    ax.legend()
    return _save(fig, path)


def _largest_survived(rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    pushed = [r for r in rows if r["push_impulse"] and r.get("push_time") is not None]
    if len({r["push_time"] for r in pushed}) < 2:
        return False
    by_dir: dict[str, dict[float, float]] = defaultdict(dict)
    for r in pushed:
        cell = by_dir[_direction(r)]
        best = cell.get(r["push_time"], 0.0)
        cell[r["push_time"]] = max(best, 0.0 if r["fell"] else float(r["push_impulse"]))
    tested = max(r["push_impulse"] for r in pushed)
    fig, ax = _axes()
    for label, cell in sorted(by_dir.items()):
        xs = sorted(cell)
        ax.plot(xs, [cell[x] for x in xs], "o-", label=f"direction {label}")
    ax.axhline(tested, color="0.6", ls="--", lw=1, label=f"largest tested ({tested:g} N s)")
    ax.set(xlabel="push time [s]", ylabel="largest impulse survived [N s]", ylim=(0, 1.1 * tested),
           title="The largest push survived over the dance (0: none survived)")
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
