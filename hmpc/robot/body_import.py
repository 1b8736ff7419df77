"""Importer of Choreonoid body files (formats 1.0 and 2.0, YAML) into an hmpc robot: MJCF + metadata.

`import_body` reads a ``.body`` file into a `RobotSpec` (`hmpc.robot.body_reader`: how each field
is read and the defaults it states), infers the feet, limb groups, joint roles and nominal posture
(`hmpc.robot.infer`) and writes the MJCF and the `RobotMeta` beside it, reporting what it left out
or made up as one-line notes. docs/robots.md describes the import for users.
"""

from __future__ import annotations

from pathlib import Path

from hmpc.robot.body_reader import read_body
from hmpc.robot.imported import ImportResult
from hmpc.robot.infer import check_output, write_import

__all__ = ["ImportResult", "import_body", "read_body"]


def import_body(body_path: str | Path, out_xml: str | Path, feet: tuple[str, str] | None = None,
                knee_bend: float = 0.0) -> ImportResult:
    """Convert a Choreonoid body file into `out_xml` (MJCF) and its ``<stem>.robot.yaml``.

    `feet` names the left and right foot links; without it they come from the file's
    ``footLinks`` or are detected (the lowest link of each of the two lowest branches).
    `knee_bend` [rad] bends the knees of the nominal posture (0: the file's posture).
    Raises InputError for every problem with the input.
    """
    check_output(out_xml)
    return write_import(read_body(body_path), out_xml, feet, knee_bend)
