"""Mesh files of imported robots: finding them, and reading them through MuJoCo.

MuJoCo reads STL, OBJ and MSH meshes; nothing installed reads VRML (.wrl) or COLLADA (.dae),
so those are reported and replaced by stand-ins (see `hmpc.robot.infer`). A mesh's vertices
are in the frame of the geoms that use it, in metres after its per-axis `scale`.
"""

from __future__ import annotations

import tempfile
from functools import lru_cache
from pathlib import Path
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from hmpc.rotations import quat_to_matrix

READABLE = (".stl", ".obj", ".msh")  # the mesh files MuJoCo decodes


class MeshError(Exception):
    """A mesh that does not convert; its text says why (one line)."""


def resolve(uri: str, folder: Path) -> Path:
    """The file a mesh URI names: ``file://`` and plain paths (relative to `folder`, the folder of
    the robot file), ``package://NAME/REST`` searched as NAME/REST in `folder` and its parents,
    then as REST there. Raises MeshError where no such file exists."""
    text = uri.strip()
    if text.startswith("file://"):
        text = text[len("file://"):]
    candidates: list[Path] = []
    if text.startswith("package://"):
        rest = Path(text[len("package://"):])
        for base in (folder, *folder.parents):
            candidates += [base / rest, base / Path(*rest.parts[1:])] if len(rest.parts) > 1 else [base / rest]
    else:
        path = Path(text)
        candidates.append(path if path.is_absolute() else folder / path)
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise MeshError(f"mesh file {uri} not found (looked beside {folder})")


def vertices(file: Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """The vertices (n x 3) [m] of a mesh file in its own frame, times `scale`, as MuJoCo reads them.
    Raises MeshError for a format MuJoCo does not read or a file it cannot decode."""
    if file.suffix.lower() not in READABLE:
        raise MeshError(f"{file.name}: {file.suffix} meshes are not read (MuJoCo reads {', '.join(READABLE)}; "
                        "nothing installed reads the others)")
    return _vertices(str(Path(file).resolve()), tuple(float(s) for s in scale)).copy()


def check_inline(points: np.ndarray, faces: np.ndarray, what: str) -> None:
    """Raise MeshError where MuJoCo refuses an inline mesh (points n x 3 [m], triangles m x 3)."""
    vertex = " ".join(repr(float(x)) for x in np.ravel(points))
    _compile(f'vertex="{vertex}" face="{" ".join(map(str, np.ravel(faces)))}"', what)


@lru_cache(maxsize=256)
def _vertices(file: str, scale: tuple[float, float, float]) -> np.ndarray:
    model = _compile(f'file={quoteattr(file)} scale="{" ".join(map(repr, scale))}"', Path(file).name)
    # MuJoCo stores a mesh about its centroid in its principal axes (mesh_pos, mesh_quat); undo that.
    start, count = model.mesh_vertadr[0], model.mesh_vertnum[0]
    local = np.asarray(model.mesh_vert[start:start + count], dtype=float)
    rot = quat_to_matrix(np.asarray(model.mesh_quat[0], dtype=float))
    return model.mesh_pos[0] + local @ rot.T


def _compile(mesh_attrs: str, what: str) -> mujoco.MjModel:
    """A one-body MuJoCo model around one mesh asset in a colliding geom (the stricter use: MuJoCo
    then also builds its convex hull)."""
    xml = (f'<mujoco><asset><mesh name="m" {mesh_attrs}/></asset>'
           '<worldbody><body><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
           '<geom type="mesh" mesh="m"/></body></worldbody></mujoco>')
    with tempfile.TemporaryDirectory() as folder:
        model_file = Path(folder) / "mesh.xml"
        model_file.write_text(xml)
        try:
            return mujoco.MjModel.from_xml_path(str(model_file))
        except ValueError as exc:
            first = " ".join(str(exc).split()) or type(exc).__name__
            raise MeshError(f"{what}: MuJoCo cannot read it ({first[:160]})") from None
