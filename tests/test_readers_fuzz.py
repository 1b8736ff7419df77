"""Fuzzing the choreography readers (our YAML, parts files, Choreonoid .pseq) with hypothesis on
mutated real files: the built-in choreographies, our test sequences (tests/data) and the shared
.pseq files where present. A mutation edits the parsed document (deletes, duplicates or swaps
keys and list items, changes numbers, puts values of other types in) or the text (truncates it,
deletes, duplicates or swaps lines, inserts characters, breaks its encoding). Every outcome must
be a successful read, key frames the legs can reach included (as `hmpc choreo check` reads), or
an InputError of one line naming a file, which the command line turns into exit code 2: never
another exception.

Deterministic (derandomize, no example database) and bounded: the long files are cut to their
first MAX_KEYS keys, whose reading costs what the whole file's would in every other respect."""

from __future__ import annotations

import copy
import os
import re
import shutil
from pathlib import Path

import pytest
import yaml
from conftest import REFERENCE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.errors import InputError

DATA = Path(__file__).resolve().parent / "data"
MAX_KEYS = 8
KEY_START = re.compile(r"\n(?:  - ?\n    time:|- time:)")  # a .pseq ref, a key frame of our YAML
SHARED = [REFERENCE / "choreonoid" / "motion" / f"{n}.pseq" for n in ("mikumiku_intro", "mikumiku_1a", "boxstep")] + \
    [REFERENCE / "choreonoid" / "SR1" / "SR1WalkPattern2.pseq"]
OURS = sorted((DATA / "pseq").glob("*.pseq")) + [DATA / "compose.yaml"] + \
    sorted((DATA / "choreo").glob("*.yaml"))  # ours, for the default robot (contact kinds and surfaces)
BUILTIN = [choreography.choreography_dir() / f"{n}.yaml" for n in ("part1", "part2", "dance")]
CORPUS = {p.name: p for p in BUILTIN + OURS + SHARED}
EXAMPLES = int(os.environ.get("HMPC_FUZZ_EXAMPLES", 25))  # per file and kind of mutation (more for a longer search)
FUZZ = settings(deadline=None, derandomize=True, database=None, max_examples=EXAMPLES,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

ODD_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-(10 ** 400), 10 ** 400), st.floats(), st.text(max_size=6),
    st.sampled_from([0, -1, 1e-320, 1e308, -0.0, "", "Pose", "PoseSeq", "degree", "PronunSymbol", [], {}, [0, 0, 0],
                     [1, 0, 0, 0, 1, 0, 0, 0, 1], {"type": "Pose"}, {"file": "x.pseq"}, ["part1.yaml"],
                     "free", "flat", "toe", "heel", {"point": [0, 0, 0], "normal": [0, 0, 0]},
                     {"point": [0, 0, 0.1], "normal": [0, 1, 0], "friction": -1}]),
    st.lists(st.integers(-3, 40), max_size=4))
NUMBERS = ["0", "-1", "1.0e+400", "1.0e-320", "1.0e+300", "9" * 30, ".nan", "-.inf", "2001-13-01", "x", "[1, 2]",
           "{a: 1}", "true", "~", "!!int x"]
YAML_CHARS = st.text(alphabet=":-[]{},&*!|>'\"#%@` \t\n0123456789.eE+x", min_size=1, max_size=8)


def _cut(text: str) -> str:
    """The text up to its (MAX_KEYS + 1)-th key (a long file's first keys, its own formatting kept)."""
    starts = [m.start() for m in KEY_START.finditer(text)]
    return text[: starts[MAX_KEYS] + 1] if len(starts) > MAX_KEYS else text


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A folder with the parts the parts files name (the built-in parts, our test sequences)."""
    root = tmp_path_factory.mktemp("fuzz")
    for path in BUILTIN[:2]:
        (root / path.name).write_text(_cut(path.read_text()))
    shutil.copytree(DATA / "pseq", root / "pseq")
    return root


def _source(name: str) -> str:
    path = CORPUS[name]
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return _cut(path.read_text())


def _check_read(folder: Path, suffix: str, content: str | bytes, robot) -> None:
    """Read a mutated file as `hmpc choreo check` does: a choreography or a one-line InputError."""
    path = folder / f"mutated{suffix}"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    try:
        ReferenceMotion(choreography.load(path, robot), robot)
    except InputError as exc:
        assert exc.path is not None and "\n" not in str(exc), str(exc)


# ---- mutations of the document --------------------------------------------------------------------
def _containers(node, out: list) -> list:
    """Every mapping and list in a document, depth first."""
    if isinstance(node, (dict, list)):
        out.append(node)
        for child in (node.values() if isinstance(node, dict) else node):
            _containers(child, out)
    return out


def _mutate(doc, data) -> None:
    """One edit at a node of the document, in place."""
    containers = [c for c in _containers(doc, []) if c]
    if not containers:
        return
    node = data.draw(st.sampled_from(containers), label="container")
    keys = list(node) if isinstance(node, dict) else list(range(len(node)))
    key = data.draw(st.sampled_from(keys), label="key")
    op = data.draw(st.sampled_from(["delete", "duplicate", "swap", "replace", "scale", "retype"]), label="op")
    value = node[key]
    if op == "delete":
        del node[key]
    elif op == "duplicate":
        if isinstance(node, list):
            node.insert(data.draw(st.integers(0, len(node))), copy.deepcopy(value))
        else:
            node[data.draw(st.sampled_from(keys))] = copy.deepcopy(value)
    elif op == "swap":
        other = data.draw(st.sampled_from(keys))
        node[key], node[other] = node[other], node[key]
    elif op == "scale" and isinstance(value, (int, float)) and not isinstance(value, bool):
        factor = data.draw(st.sampled_from([-1.0, 0.0, 0.5, 1.0 + 1e-4, 1.0 - 1e-7, 2.0, 1e6, 1e-6]))
        node[key] = value * factor + data.draw(st.sampled_from([0.0, 1e-3, -0.5, 1.0, 10.0]))
    elif op == "retype":
        node[key] = {"value": value} if isinstance(value, list) else [value] if value is not None else str(value)
    else:
        node[key] = copy.deepcopy(data.draw(ODD_VALUES, label="value"))  # the strategy's own lists stay as they are


@pytest.mark.parametrize("name", sorted(CORPUS))
@FUZZ
@given(data=st.data())
def test_mutated_documents_read_or_fail_cleanly(robot, folder, name, data):
    doc = yaml.safe_load(_source(name))
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        _mutate(doc, data)
    _check_read(folder, CORPUS[name].suffix, yaml.safe_dump(doc, sort_keys=False), robot)


# ---- mutations of the text --------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(CORPUS))
@FUZZ
@given(data=st.data())
def test_mutated_texts_read_or_fail_cleanly(robot, folder, name, data):
    text = _source(name)
    lines = text.splitlines(keepends=True)
    op = data.draw(st.sampled_from(["truncate", "delete", "duplicate", "swap", "insert", "number", "encoding"]))
    i, j = (data.draw(st.integers(0, len(lines) - 1)) for _ in range(2))
    if op == "truncate":
        text = text[: data.draw(st.integers(0, len(text)))]
    elif op == "delete":
        text = "".join(lines[:i] + lines[i + 1:])
    elif op == "duplicate":
        text = "".join(lines[: i + 1] + lines[i:])
    elif op == "swap":
        lines[i], lines[j] = lines[j], lines[i]
        text = "".join(lines)
    elif op == "insert":
        at = data.draw(st.integers(0, len(text)))
        text = text[:at] + data.draw(YAML_CHARS) + text[at:]
    elif op == "number":
        numbers = list(re.finditer(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text))
        if numbers:
            m = data.draw(st.sampled_from(numbers))
            new = data.draw(st.sampled_from(NUMBERS))
            text = text[: m.start()] + new + text[m.end():]
    else:
        at = data.draw(st.integers(0, len(text)))
        text = text[:at].encode() + b"\xff\xfe" + text[at:].encode()
    _check_read(folder, CORPUS[name].suffix, text, robot)


def test_the_corpus_reads_unmutated(robot, folder):
    """The fuzzing starts from files that read (but the one made to fail)."""
    for name in sorted(CORPUS):
        if not CORPUS[name].is_file():
            continue
        path = folder / f"unmutated{CORPUS[name].suffix}"
        path.write_text(_source(name))
        if name == "not_orthonormal.pseq":
            with pytest.raises(InputError, match="not a rotation matrix"):
                choreography.load(path, robot)
        elif name != "SR1WalkPattern2.pseq":  # SR1's joint ids on humanoid32: its legs need not reach
            ReferenceMotion(choreography.load(path, robot), robot)
