"""Numbers in the text the commands print and the tables they write."""

from __future__ import annotations

DASH = "–"  # where a figure does not exist (a run too short to have it, a solver that did not run)


def number(value: float | None, digits: int = 1, unit: str = "") -> str:
    """`value` with `digits` decimals and `unit`, or a dash where there is none."""
    return DASH if value is None else f"{value:.{digits}f}{unit}"
