"""hmpc.deploy.tree: the C tree builds and checks itself with make and a C compiler only (no Python on PATH), fails
on a wrong reference value, and is not rebuilt when unchanged. The fast tests use the CD-MPC functions only."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from hmpc.deploy.tree import DeployResult, write_tree
from hmpc.errors import InputError

KINDS = ("dynamics", "output", "terminal_output", "linearization", "rollout", "terminal_linearization",
         "terminal_cost")
TOOLS = ("make", "cc", "gcc", "ar", "as", "ld", "rm")  # all that `make test` runs


def no_python_env(tmp: Path) -> dict[str, str]:
    """An environment whose PATH holds only the C toolchain and make (symlinks): no python, no venv."""
    bin_dir = tmp / "bin"
    bin_dir.mkdir(exist_ok=True)
    for tool in TOOLS:
        found = shutil.which(tool, path="/usr/local/bin:/usr/bin:/bin")
        if found is None and tool in ("make", "cc"):
            pytest.skip(f"{tool} is not installed")
        if found and not (bin_dir / tool).exists():
            (bin_dir / tool).symlink_to(found)
    assert not any(p.name.startswith("python") for p in bin_dir.iterdir())
    return {"PATH": str(bin_dir), "LC_ALL": "C"}


def make(tree: Path, env: dict[str, str], *targets: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-j2", *targets], cwd=tree, env=env, capture_output=True, text=True,
                          executable=shutil.which("make", path=env["PATH"]))


@pytest.fixture(scope="module")
def cd_tree(tmp_path_factory, robot) -> tuple[Path, DeployResult]:
    """The CD-MPC tree of the default robot, written but not built."""
    out = tmp_path_factory.mktemp("deploy") / "cd"
    return out, write_tree(robot, out, include=("cd",), compile_check=False)


@pytest.fixture(scope="module")
def built_cd_tree(cd_tree, tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """cd_tree after `make -j2 test` with no Python on PATH."""
    out, _ = cd_tree
    return out, make(out, no_python_env(tmp_path_factory.mktemp("env")), "test")


def test_tree_layout(cd_tree):
    out, res = cd_tree
    assert res.out == out and res.compile_s == 0.0 and not res.cached
    assert res.functions == [f"cd_{k}" for k in KINDS]
    for name in ("Makefile", "README.txt", "hmpc_models.h", "hmpc_models.c", "ddp.c", "ddp.h", "test_main.c",
                 "reference.txt", *(f"{f}.c" for f in res.functions)):
        assert name in res.files and (out / name).is_file(), name
    header = (out / "hmpc_models.h").read_text()
    for f in res.functions:  # CasADi's API of every function, with its sizes
        api = f"int {f}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);"
        assert api in header
        assert f"const casadi_int* {f}_sparsity_in(casadi_int i);" in header and f"#define {f}_SZ_W" in header
    assert "/* cd_linearization(x[25], u[25], p[122], ref[50], w[50]) -> (F[25], F_z[25x50 sparse 223], r[50], " \
        "r_zT[50x50 sparse 50])" in header
    assert "#define HMPC_CD_NX 25" in header and "#define casadi_int long long int" in header
    assert (out / "ddp.c").read_text() == (Path(__file__).parents[1] / "codegen" / "ddp.c").read_text()
    makefile = (out / "Makefile").read_text()
    assert "make -j2 test" in (out / "README.txt").read_text() and "\ntest: " in makefile
    assert not any("python" in ln.lower() for ln in makefile.splitlines() if not ln.startswith("#"))
    # above 100 kB at OPT_LARGE, largest first (510 kB, 146 kB)
    assert re.search(r"^LARGE_OBJS = cd_linearization\.o cd_rollout\.o$", makefile, re.M)
    assert "cd_dynamics.o" in re.search(r"^SMALL_OBJS = .*$", makefile, re.M).group(0)  # 86 kB


def test_make_test_builds_and_passes_without_python(built_cd_tree):
    out, proc = built_cd_tree
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for kind in KINDS:
        assert re.search(rf"^ok   cd_{kind} +3 cases, max error", proc.stdout, re.M), proc.stdout
    assert re.search(r"^ok   ddp cd .* max_iter \(expected max_iter\), 3 iterations", proc.stdout, re.M)
    assert "passed: 8 of 8 checks passed" in proc.stdout
    assert (out / "libhmpc_models.a").is_file() and (out / "test_main").is_file()


def _bump(reference: Path, prefix: str, last: bool, entry: int, rel: float) -> None:
    """Change value `entry` of the first (or last) line starting with `prefix` by `rel` (relative-ish)."""
    lines = reference.read_text().splitlines()
    hits = [i for i, ln in enumerate(lines) if ln.startswith(prefix + " ")]
    i = hits[-1] if last else hits[0]
    words = lines[i].split()
    j = len(prefix.split()) + 1 + entry  # after the key words and the count
    v = float(words[j])
    words[j] = repr(v + rel * max(1.0, abs(v)))
    lines[i] = " ".join(words)
    reference.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("prefix, last, rel, failing", [
    ("out 3", False, 1e-9, r"^FAIL cd_linearization +3 cases, max error .* > 1e-12 \(case 0, output r_zT entry 7:"),
    ("us", True, 1e-6, r"^FAIL ddp cd .* max error .* > 1e-8"),  # the DDP's result (the last "us" line)
], ids=["function", "ddp"])
def test_a_wrong_reference_value_fails(built_cd_tree, tmp_path, prefix, last, rel, failing):
    out, built = built_cd_tree
    assert built.returncode == 0
    copy = tmp_path / "tree"
    shutil.copytree(out, copy)  # with the build products and their times: nothing to rebuild
    _bump(copy / "reference.txt", prefix, last, 7, rel)
    proc = make(copy, no_python_env(tmp_path), "test")
    assert proc.returncode != 0
    assert re.search(failing, proc.stdout, re.M), proc.stdout
    assert "FAILED: 7 of 8 checks passed" in proc.stdout
    assert "cc " not in proc.stdout  # only the test ran


def test_second_write_is_served_from_the_stamp(cd_tree, built_cd_tree, robot):
    out, _ = cd_tree
    checked = write_tree(robot, out, include=("cd",))  # same content, not checked yet: runs `make test` only
    assert checked.compile_s > 0 and not checked.cached and "passed: 8 of 8" in checked.log
    again = write_tree(robot, out, include="cd")
    assert again.compile_s == 0.0 and again.cached and again.functions == checked.functions
    assert again.files == checked.files


def test_bad_include_and_foreign_directories_are_refused(robot, tmp_path):
    with pytest.raises(InputError, match="include"):
        write_tree(robot, tmp_path, include=("nope",))
    (tmp_path / "notes.txt").write_text("not a tree")
    with pytest.raises(InputError, match="is not empty and holds no hmpc C tree"):
        write_tree(robot, tmp_path, include="cd", compile_check=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.slow
def test_full_default_tree_cold_build(robot, tmp_path):
    """The whole tree of the default robot (CD and WB): cold `make -j test` within 3 minutes, then cached."""
    res = write_tree(robot, tmp_path / "tree")
    print(f"cold build of the full tree: {res.compile_s:.1f} s\n{res.log}")
    assert res.functions == [f"{fam}_{k}" for fam in ("cd", "wb") for k in KINDS] + ["wb_stage_targets"]
    assert 0 < res.compile_s <= 180.0
    assert "passed: 17 of 17 checks passed" in res.log
    assert write_tree(robot, tmp_path / "tree").compile_s == 0.0


def test_the_trees_wb_targets_are_the_controllers(robot):
    """wb_stage_targets of the tree is the function the WB-MPC builds its problems with (same values at the
    tree's reference inputs), so a deployment computes the same targets."""
    import numpy as np

    from hmpc import choreography
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.deploy.tree import _target_column, wb_family
    from hmpc.mpc.cd import CentroidalMPC
    from hmpc.mpc.wb import stage_targets

    tree = wb_family(robot).extras["stage_targets"]
    controller = stage_targets(CentroidalMPC(ReferenceMotion(choreography.load("part1", robot), robot)).evaluate,
                               robot.mass)
    rng = np.random.default_rng(3)
    for _ in range(5):
        col = _target_column(rng)
        assert np.array_equal(np.asarray(tree(col)), np.asarray(controller(col)))
