"""Small mesh files written by tests: boxes as binary STL and as OBJ."""

from __future__ import annotations

import struct
from pathlib import Path

QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]  # outward faces


def _corners(lo, hi) -> list[tuple[float, float, float]]:
    return [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]


def box_stl(path: Path, lo, hi) -> None:
    """A binary STL box from corner lo to corner hi [m]."""
    c = _corners(lo, hi)
    tris = [t for a, b, e, f in QUADS for t in ((a, b, e), (a, e, f))]
    data = b"\0" * 80 + struct.pack("<I", len(tris))
    for t in tris:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *c[i]) for i in t) + b"\0\0"
    path.write_bytes(data)


def box_obj(path: Path, lo, hi) -> None:
    """An OBJ box from corner lo to corner hi [m]."""
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in _corners(lo, hi))
                    + "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in QUADS))
