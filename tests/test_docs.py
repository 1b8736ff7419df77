"""The README's layout section is the tree: every path it names exists, and every package and
module of the source packages is named in it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LISTED_IN_FULL = ("hmpc", "formulations")  # folders whose every module the layout must name


def layout_paths(readme: str) -> list[str]:
    """The paths of the README's layout block: a fenced block after '## Layout', two spaces of
    indentation a level, each line's first word a file or a folder (ending in '/')."""
    section = readme.split("\n## Layout", 1)[1]
    block = section.split("```", 2)[1]
    stack: list[str] = []
    paths = []
    for line in block.splitlines():
        if not line.strip():
            continue
        depth = (len(line) - len(line.lstrip(" "))) // 2
        name = line.split()[0]
        stack = stack[:depth] + [name]
        paths.append("".join(stack))
    return paths


def test_layout_paths_exist():
    paths = layout_paths((ROOT / "README.md").read_text())
    assert len(paths) > 20
    missing = [p for p in paths if not (ROOT / p).exists()]
    assert not missing, f"the README's layout names paths that do not exist: {missing}"


def test_layout_names_every_module():
    listed = {p.rstrip("/") for p in layout_paths((ROOT / "README.md").read_text())}
    unlisted = []
    for top in LISTED_IN_FULL:
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if "__pycache__" in rel.parts or re.fullmatch(r"__\w+__\.py", path.name):
                continue
            if str(rel) not in listed:
                unlisted.append(str(rel))
        for folder in sorted(p for p in (ROOT / top).rglob("*") if p.is_dir() and p.name != "__pycache__"):
            if str(folder.relative_to(ROOT)) not in listed:
                unlisted.append(str(folder.relative_to(ROOT)) + "/")
    assert not unlisted, f"the README's layout does not name: {unlisted}"


def test_layout_parser_nests():
    text = "x\n## Layout\n\n```\na/      one\n  b.py  two\n  c/    three\n    d.py\ne/\n```\n"
    assert layout_paths(text) == ["a/", "a/b.py", "a/c/", "a/c/d.py", "e/"]
