"""Fuzzing the robot importers (Choreonoid .body, URDF) with hypothesis on mutated files: ours (tests/data/robots,
the URDF biped of tests/test_urdf_import.py) and Choreonoid's SR1 (.body and .urdf) where ../shared is present.
A .body mutation edits the parsed YAML document (tests/test_readers_fuzz.py's edits: delete, duplicate, swap,
replace, scale, retype); a URDF mutation edits the XML tree (an element deleted or duplicated, an attribute deleted
or given an odd value). Every outcome must be an import that loads (`Robot.load`: its MJCF compiles and its
metadata checks) or an InputError of one line naming a file, which the command line turns into exit code 2: never
another exception. Deterministic (derandomize, no example database) and bounded (ROBOT_EXAMPLES per file)."""

from __future__ import annotations

import copy
import itertools
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from conftest import REFERENCE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mesh_files import box_stl
from test_readers_fuzz import _mutate
from test_urdf_import import BIPED

from hmpc.errors import InputError
from hmpc.robot.body_import import import_body
from hmpc.robot.model import Robot
from hmpc.robot.urdf_import import import_urdf

DATA = Path(__file__).resolve().parent / "data"
SR1 = REFERENCE / "choreonoid" / "SR1"
EXAMPLES = int(os.environ.get("HMPC_FUZZ_ROBOT_EXAMPLES", 12))  # per file (more for a longer search)
FUZZ = settings(deadline=None, derandomize=True, database=None, max_examples=EXAMPLES,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
ODD_ATTRIBUTES = st.sampled_from(["", "x", "nan", "inf", "-1", "0", "1e400", "0 0", "0 0 0", "1 2 3 4", "0 0 1",
                                  "revolute", "fixed", "prismatic", "floating", "continuous", "package://none.stl",
                                  "meshes/none.stl", "base", "l_foot"])
_RUN = itertools.count()


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A folder with the biped URDF's mesh (meshes/foot.stl), where the mutated files are written."""
    root = tmp_path_factory.mktemp("robot_fuzz")
    (root / "meshes").mkdir()
    box_stl(root / "meshes" / "foot.stl", (-0.07, -0.05, -0.06), (0.13, 0.05, -0.04))
    return root


def _source(path: Path) -> str:
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path.read_text()


def _import(folder: Path, suffix: str, text: str) -> Robot:
    """Import a file's text (written into `folder` under a new name) and load the result."""
    n = next(_RUN)
    path = folder / f"mutated{n}{suffix}"
    path.write_text(text)
    res = (import_body if suffix == ".body" else import_urdf)(path, folder / f"out{n}.xml")
    return Robot.load(res.out)


def _check_import(folder: Path, suffix: str, text: str) -> None:
    """Import a mutated file and load the result: a Robot or a one-line InputError naming a file."""
    try:
        _import(folder, suffix, text)
    except InputError as exc:
        assert exc.path is not None and "\n" not in str(exc), str(exc)


BODIES = {"namesake.body": DATA / "robots" / "namesake.body", "SR1.body": SR1 / "SR1.body"}


@pytest.mark.parametrize("name", sorted(BODIES))
@FUZZ
@given(data=st.data())
def test_mutated_body_files_import_or_fail_cleanly(folder, name, data):
    doc = yaml.safe_load(_source(BODIES[name]))
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        _mutate(doc, data)
    _check_import(folder, ".body", yaml.safe_dump(doc, sort_keys=False))


URDFS = {"biped.urdf": None, "SR1.urdf": SR1 / "SR1.urdf"}


@pytest.mark.parametrize("name", sorted(URDFS))
@FUZZ
@given(data=st.data())
def test_mutated_urdf_files_import_or_fail_cleanly(folder, name, data):
    root = ET.fromstring(BIPED if URDFS[name] is None else _source(URDFS[name]))
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        parents = [(p, c) for p in root.iter() for c in p]
        parent, child = data.draw(st.sampled_from(parents), label="element")
        op = data.draw(st.sampled_from(["delete", "duplicate", "attribute", "drop attribute"]), label="op")
        if op == "delete":
            parent.remove(child)
        elif op == "duplicate":
            parent.insert(list(parent).index(child), copy.deepcopy(child))
        elif child.attrib:
            key = data.draw(st.sampled_from(sorted(child.attrib)), label="attribute")
            if op == "attribute":
                child.set(key, data.draw(ODD_ATTRIBUTES, label="value"))
            else:
                del child.attrib[key]
    _check_import(folder, ".urdf", ET.tostring(root, encoding="unicode"))


def test_the_corpus_imports_unmutated(folder):
    """The fuzzing starts from files that import, moved into the fuzzing folder."""
    for path in list(BODIES.values()) + [p for p in URDFS.values() if p is not None]:
        if path.is_file():
            assert _import(folder, path.suffix, path.read_text()).n_dof > 0
    assert _import(folder, ".urdf", BIPED).n_dof == 7
