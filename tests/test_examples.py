"""The Python API and the examples: `import hmpc` is cheap and offers the entry points it names; examples/own_ocp.py
and examples/cd_mpc_window.py run as scripts (a subprocess each, as a user runs them) and do what they say; the C
tree of an OCP builds and passes `make test` without Python, and fails it on a wrong reference."""

from __future__ import annotations

import importlib
import os
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from test_deploy import make, no_python_env

EXAMPLES = REPO / "examples"


def run_example(script: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, env=env,
                          timeout=600, cwd=REPO)


# ---------------------------------------------------------------- the package's names


def test_import_hmpc_is_cheap_and_pure():
    """In a fresh interpreter `import hmpc` imports neither CasADi nor MuJoCo, and `dir` lists the entry points."""
    code = ("import sys, hmpc\nheavy = sorted(m for m in ('casadi', 'mujoco', 'pinocchio') if m in sys.modules)\n"
            "print(heavy, 'OCP' in dir(hmpc), 'dance' in dir(hmpc))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["[]", "True", "True"]


def test_every_exported_name_resolves_to_its_object():
    import hmpc
    from hmpc.choreography import loading
    from hmpc.ocp import OCP
    from hmpc.solvers import make_solver

    assert set(hmpc.__all__) <= set(dir(hmpc)) and "__version__" in dir(hmpc)
    for name in hmpc.__all__:
        assert getattr(hmpc, name) is not None, name
    assert hmpc.OCP is OCP and hmpc.make_solver is make_solver
    assert hmpc.dance is importlib.import_module("hmpc.loop.dance").dance  # (hmpc.loop.dance: the function too)
    assert hmpc.load_choreography is loading.load  # the CHOREO loader (built-in name, YAML or .pseq)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        hmpc.nope  # noqa: B018


# ---------------------------------------------------------------- examples/own_ocp.py

SOLVE_LINE = re.compile(r"^(\w+)\s+cost (\S+)\s+iterations\s+(\d+)\s+converged (True|False)$", re.M)


@pytest.fixture(scope="module")
def own_ocp(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    out = tmp_path_factory.mktemp("own_ocp")
    return run_example("own_ocp.py", "--out", str(out)), out


def test_own_ocp_four_back_ends_reach_one_optimum(own_ocp):
    """Our DDP (Python and C), Ipopt and FATROP: each converged, the costs equal to 1e-9 relative (the solvers
    stop at a stationarity of 1e-8, where the cost is exact to its square; 12 digits are printed)."""
    from hmpc.solvers import SOLVERS

    proc, _ = own_ocp
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {m[1]: (float(m[2]), int(m[3]), m[4] == "True") for m in SOLVE_LINE.finditer(proc.stdout)}
    assert set(rows) == set(SOLVERS), proc.stdout
    costs = np.array([cost for cost, _, _ in rows.values()])
    assert all(converged and iterations > 0 for _, iterations, converged in rows.values()), rows
    assert costs.min() > 0 and (costs.max() - costs.min()) / costs.min() < 1e-9, rows
    assert rows["ddp"][:2] == rows["cddp"][:2]  # the same algorithm in C: the same iterations, the printed cost


def test_own_ocp_c_tree_passes_make_test_without_python(own_ocp, tmp_path):
    """The example's tree, rebuilt from clean with only make and the C toolchain on PATH: every function and both
    DDP solves (a short one, the whole OCP: 40 stages) pass; a wrong optimum in reference.txt fails."""
    proc, out = own_ocp
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"make test passed: 9 of 9 checks passed", proc.stdout), proc.stdout
    tree = tmp_path / "tree"
    shutil.copytree(out / "c_tree", tree)
    env = no_python_env(tmp_path)
    assert make(tree, env, "clean").returncode == 0
    built = make(tree, env, "test")
    assert built.returncode == 0, built.stdout + built.stderr
    assert "passed: 9 of 9 checks passed" in built.stdout
    assert re.search(r"^ok   ddp unicycle\s+N 40, converged \(expected converged\)", built.stdout, re.M), built.stdout

    reference = (tree / "reference.txt").read_text().splitlines()
    last = max(i for i, ln in enumerate(reference) if ln.startswith("result "))  # the whole OCP's solve
    status, iterations, cost, defect = reference[last].split()[1:]
    reference[last] = f"result {status} {iterations} {float(cost) * (1 + 1e-6)!r} {defect}"
    (tree / "reference.txt").write_text("\n".join(reference) + "\n")
    wrong = make(tree, env, "test")
    assert wrong.returncode != 0 and re.search(r"^FAIL ddp unicycle\s+N 40", wrong.stdout, re.M), wrong.stdout


def test_ocp_tree_refuses_what_it_cannot_hold(tmp_path):
    """One stage model per tree, C identifiers as names: refused before anything is solved or written."""
    import casadi as ca

    from hmpc.deploy.ocp_tree import write_ocp_tree
    from hmpc.ocp import OCP, StageModel, TerminalModel

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 0)
    stage = StageModel(ca.Function("f", [x, u, p], [x + u]), ca.Function("y", [x, u, p], [u]), np.ones(1))
    other = StageModel(ca.Function("g", [x, u, p], [x - u]), stage.output, np.ones(1))
    terminal = TerminalModel(ca.Function("t", [x, p], [x]), np.ones(1))
    with pytest.raises(ValueError, match="share one stage model"):
        write_ocp_tree(OCP([stage, other], terminal, np.zeros(1)), tmp_path / "a")
    with pytest.raises(ValueError, match="not a C identifier"):
        write_ocp_tree(OCP([stage], terminal, np.zeros(1)), tmp_path / "b", name="my-ocp")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["cd", "wb"])
def test_an_ocp_tree_may_take_the_name_of_a_robot_trees_family(tmp_path, name):
    """A user's OCP named like the robot tree's MPCs builds and passes its check: the controllers' step checks of
    test_main.c follow the hand-written parts a tree holds (HMPC_HAS_CD_STEP, ...), not its family names."""
    import casadi as ca

    from hmpc.deploy.ocp_tree import write_ocp_tree
    from hmpc.ocp import OCP, StageModel, TerminalModel

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 0)
    stage = StageModel(ca.Function("f", [x, u, p], [x + 0.1 * u]), ca.Function("y", [x, u, p], [ca.vertcat(x, u)]),
                       np.ones(2))
    terminal = TerminalModel(ca.Function("t", [x, p], [x]), np.ones(1))
    res = write_ocp_tree(OCP([stage] * 4, terminal, np.ones(1)), tmp_path / "tree", name=name)
    assert "checks passed" in res.log and "FAIL" not in res.log
    assert f"#define HMPC_HAS_{name.upper()} 1" in (tmp_path / "tree" / "hmpc_models.h").read_text()


# ---------------------------------------------------------------- examples/cd_mpc_window.py


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the IHDR chunk of a PNG file."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def test_cd_mpc_window_plots_its_plan(tmp_path):
    """A window of part1 from key frame 3: the plan spans the CD-MPC's horizon, the figure is a 12 x 8 inch PNG."""
    from hmpc.mpc.cd import CDMPCOptions

    proc = run_example("cd_mpc_window.py", "--key", "3", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    window = re.search(r"^window: key frames (\d+) to (\d+), (\d+) iterations", proc.stdout, re.M)
    assert window, proc.stdout
    assert int(window[1]) == 3 and int(window[2]) == 3 + CDMPCOptions().horizon and int(window[3]) > 0
    figure = tmp_path / "cd_mpc_window_3.png"
    assert f"figure: {figure}" in proc.stdout
    assert figure.stat().st_size > 50_000  # drawn: 140 kB; the four panels empty: 30 kB
    assert png_size(figure) == (1200, 800)


def test_cd_mpc_window_bad_key_is_one_line(tmp_path):
    import yaml

    last = len(yaml.safe_load((REPO / "choreography" / "part1.yaml").read_text())["keyframes"]) - 1
    proc = run_example("cd_mpc_window.py", "--key", str(last + 1), "--out", str(tmp_path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"cd_mpc_window.py: --key {last + 1}: part1 has key frames 0 to {last}"
