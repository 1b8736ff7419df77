"""hmpc.deploy.tree: the C tree builds and checks itself with make and a C compiler only (no Python on PATH), fails
on a wrong reference value, and is not rebuilt when unchanged. The fast tests use the CD-MPC functions only."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import reference_file

from formulations import centroidal as cd
from hmpc.cli import main
from hmpc.deploy.tree import DeployResult, bench_tree, standing, write_tree
from hmpc.errors import InputError
from hmpc.mpc.cd import CDMPCOptions
from hmpc.robot.check import mujoco_composite_inertia

KINDS = ("dynamics", "output", "terminal_output", "linearization", "rollout", "terminal_linearization",
         "terminal_cost", "constraint")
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
                 "cd_step.h", "cd_step.c", "cd_data.c", "reference.txt", *(f"{f}.c" for f in res.functions)):
        assert name in res.files and (out / name).is_file(), name
    header = (out / "hmpc_models.h").read_text()
    for f in res.functions:  # CasADi's API of every function, with its sizes
        api = f"int {f}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);"
        assert api in header
        assert f"const casadi_int* {f}_sparsity_in(casadi_int i);" in header and f"#define {f}_SZ_W" in header
    # the inner model of the augmented Lagrangian: p (153), lambda (9), rho; y (50), r_c (9)
    assert "/* cd_linearization(x[25], u[25], p[163], ref[59], w[59]) -> (F[25], F_z[25x50 sparse 223], r[59], " \
        "r_zT[50x59 sparse 67])" in header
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
    # the controller's first CD-MPC solve and its switch to the next key frame, in C only with the tree's data
    assert re.search(r"^ok   cd_step cd +N 15, a cold start: start max error 0\.0e\+00; solve ", proc.stdout, re.M)
    assert re.search(r"^ok   cd_step cd +N 15, from the plan 1 key frame\(s\) before: start max error 0\.0e\+00; "
                     r"solve converged", proc.stdout, re.M)
    assert "passed: 11 of 11 checks passed" in proc.stdout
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
    ("gains", True, 1e-6, r"^FAIL ddp cd .* max error .* > 1e-8"),  # the DDP's result (only it has gains)
    ("us", True, 1e-6, r"^FAIL cd_step cd .* from the plan"),  # the CD-MPC switch's solution (the last "us" line)
], ids=["function", "ddp", "cd_step"])
def test_a_wrong_reference_value_fails(built_cd_tree, tmp_path, prefix, last, rel, failing):
    out, built = built_cd_tree
    assert built.returncode == 0
    copy = tmp_path / "tree"
    shutil.copytree(out, copy)  # with the build products and their times: nothing to rebuild
    _bump(copy / "reference.txt", prefix, last, 7, rel)
    proc = make(copy, no_python_env(tmp_path), "test")
    assert proc.returncode != 0
    assert re.search(failing, proc.stdout, re.M), proc.stdout
    assert "FAILED: 10 of 11 checks passed" in proc.stdout
    assert "cc " not in proc.stdout  # only the test ran


def test_second_write_is_served_from_the_stamp(cd_tree, built_cd_tree, robot):
    out, _ = cd_tree
    checked = write_tree(robot, out, include=("cd",))  # same content, not checked yet: runs `make test` only
    assert checked.compile_s > 0 and not checked.cached and "passed: 11 of 11" in checked.log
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
    out = tmp_path / "new"
    assert main(["codegen", "--out", str(out), "--bench", "--no-check"]) == 2  # nothing to time: refused
    assert not out.exists()


@pytest.mark.slow
def test_full_default_tree_cold_build(robot, tmp_path):
    """The whole tree of the default robot (CD and WB): cold `make -j test` within 3 minutes, then cached."""
    res = write_tree(robot, tmp_path / "tree")
    print(f"cold build of the full tree: {res.compile_s:.1f} s\n{res.log}")
    assert res.functions == [f"{fam}_{k}" for fam in ("cd", "wb") for k in KINDS] + [
        "wb_stage_targets", "wb_stage_problem", "wb_pack_state", "wb_rebase", "wb_control_cycle"]
    assert 0 < res.compile_s <= 180.0
    assert "passed: 29 of 29 checks passed" in res.log
    assert re.search(r"^ok   wb_step wb +N 10, ", res.log, re.M)  # the same solve with the tree's own data
    assert re.search(r"^ok   ddp_al wb +N 10, ", res.log, re.M)  # a controller's WB-MPC solve, in C
    assert re.search(r"^ok   wb_warm_start wb +N 10, ", res.log, re.M)  # and the next one's warm start
    assert re.search(r"^ok   wb_problem wb .* max error 0\.0e\+00", res.log, re.M)  # built in C as in Python
    assert write_tree(robot, tmp_path / "tree").compile_s == 0.0
    bench = bench_tree(tmp_path / "tree", runs=5)  # make bench: C only
    assert sorted(k for k in bench if not k.startswith("function ")) == [
        "cd_step cd/first", "cd_step cd/switch", "ddp cd", "ddp wb", "ddp_al wb", "wb_problem wb", "wb_step wb"]
    assert sorted(k[len("function "):] for k in bench if k.startswith("function ")) == sorted(res.functions)
    assert all(0 < v["min_ms"] <= v["median_ms"] <= v["max_ms"] for v in bench.values())


def test_the_trees_wb_targets_are_the_controllers(robot):
    """wb_stage_targets of the tree is the function the WB-MPC builds its problems with (same values at the
    tree's reference inputs), so a deployment computes the same targets."""
    from hmpc import choreography
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.deploy.tree import _target_column, wb_family
    from hmpc.mpc.cd import CentroidalMPC
    from hmpc.mpc.wb import stage_targets

    family = wb_family(robot)
    tree = family.extras["stage_targets"]
    controller = stage_targets(CentroidalMPC(ReferenceMotion(choreography.load("part1", robot), robot)).evaluate,
                               robot.mass)
    rng = np.random.default_rng(3)
    for _ in range(5):
        col = _target_column(rng, family.standing)
        assert np.array_equal(np.asarray(tree(col)), np.asarray(controller(col)))


def test_the_trees_wb_problem_is_the_controllers(robot):
    """The C-only WB-MPC problem of the tree (`hmpc_wb_problem`: the gather, then wb_stage_problem per stage and
    wb_pack_state, whose values reference.txt holds) is the controller's: `WholeBodyMPC.problem` of the same plan
    and state gives the same x0, stage parameters and references (to rounding: the controller's C is compiled with
    fused multiply-adds)."""
    import casadi as ca

    from hmpc.deploy.tree import wb_family, wb_problem_case

    family, case = wb_family(robot), wb_problem_case(robot)
    ocp, n = case.problem.ocp, case.horizon
    stage_problem, pack_state = family.extras["stage_problem"], family.extras["pack_state"]
    for k, col in enumerate(case.columns):
        _, p, y = (np.array(o).ravel() for o in stage_problem(col))
        np.testing.assert_allclose(ocp.params[k], p, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ocp.refs[k], y if k < n else y[:len(ocp.refs[n])], rtol=1e-12, atol=1e-12)
    x0 = np.array(pack_state(case.state, ca.reshape(ca.DM(case.r_bar.ravel()), 3, 3))).ravel()
    np.testing.assert_allclose(ocp.x0, x0, rtol=1e-12, atol=1e-12)
    assert len(case.rows) >= n + 1 and case.problem.contact.any()


# ---------------------------------------------------------------- the reference inputs follow the robot


@pytest.fixture(scope="module")
def sample_robot(tmp_path_factory):
    """../shared's Choreonoid sample robot imported into a temporary MJCF (skipped where ../shared is absent)."""
    from hmpc.robot.body_import import import_body
    from hmpc.robot.model import Robot

    body = reference_file("choreonoid", "sample_robot1.body")
    return Robot.load(import_body(body, tmp_path_factory.mktemp("sample") / "sample_robot1.xml").out)


def mujoco_standing(robot):
    """CoM [m], sole sites (2, 3) [m] and composite inertia about the CoM [kg m^2] of the robot standing in its
    nominal state, by MuJoCo (independent of the tree's pinocchio)."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = robot.to_mujoco(robot.nominal_state())
    mujoco.mj_forward(m, d)
    com = d.subtree_com[m.body(robot.meta.base_link).id].copy()
    feet = np.array([d.site_xpos[m.site(robot.meta.feet[side].frame).id] for side in ("left", "right")])
    return com, feet, mujoco_composite_inertia(m, d, com)


def reference_inputs(tree: Path, function: str) -> list[list]:
    """The inputs of every case of `function` in the tree's reference.txt."""
    lines = (tree / "reference.txt").read_text().splitlines()
    start = lines.index(next(ln for ln in lines if ln.startswith(f"function {function} ")))
    cases, current = [], None
    for ln in lines[start + 1:]:
        words = ln.split()
        if words[0] != "in" and words[0] != "out":
            break
        if words[0] == "in":
            if words[1] == "0":
                current = []
                cases.append(current)
            current.append(np.array([float(w) for w in words[3:]]))
    return cases


@pytest.mark.parametrize("which", ["default", "sample"])
def test_standing_is_the_robots(which, robot, request):
    """The centre of the reference inputs: CoM, soles and composite inertia of the nominal standing state, by
    pinocchio, against MuJoCo."""
    subject = robot if which == "default" else request.getfixturevalue("sample_robot")
    stand, (com, feet, inertia) = standing(subject), mujoco_standing(subject)
    assert np.allclose(stand.com, com, rtol=0, atol=1e-9) and np.allclose(stand.feet, feet, rtol=0, atol=1e-9)
    assert np.allclose(stand.inertia, inertia, rtol=0, atol=1e-9)
    assert stand.height == pytest.approx(com[2] - feet[:, 2].mean(), abs=1e-9)
    assert abs(feet[:, 2]).max() < 1e-9 and feet[0, 1] > 0.05 > -0.05 > feet[1, 1]  # standing on z = 0, apart


@pytest.fixture(scope="module")
def sample_cd_tree(sample_robot, tmp_path_factory) -> Path:
    """The CD-MPC tree of the sample robot, written by `hmpc codegen` (in-process), not built."""
    out = tmp_path_factory.mktemp("deploy") / "sample_cd"
    argv = ["codegen", "--robot", str(sample_robot.mjcf_path), "--out", str(out), "--include", "cd", "--no-check"]
    assert main(argv) == 0
    return out


def test_codegen_tree_follows_the_robot(sample_robot, sample_cd_tree, cd_tree, robot):
    """`hmpc codegen --robot SAMPLE` writes a tree whose reference inputs sit around that robot's standing point:
    with the same seeds as the default robot's tree, the CD-MPC inputs differ from those by exactly the difference
    of the two robots' CoM and soles (MuJoCo), the stance stiffness by the ratio of √(g/h) of their CoM heights,
    and the inertias by the same perturbation relative to each robot's composite inertia."""
    out = sample_cd_tree
    assert json.loads((out / ".hmpc_tree.json").read_text())["name"] == sample_robot.name != robot.name
    com_s, feet_s, inertia_s = mujoco_standing(sample_robot)
    com_d, feet_d, inertia_d = mujoco_standing(robot)
    h_s, h_d = com_s[2] - feet_s[:, 2].mean(), com_d[2] - feet_d[:, 2].mean()
    assert abs(h_s - h_d) > 5e-3  # the two robots stand differently (0.936 m against 0.929 m)
    assert f"{h_s:.3f} m above the soles" in (out / "README.txt").read_text()
    e_s, e_d = np.linalg.eigvalsh(inertia_s)[0], np.linalg.eigvalsh(inertia_d)[0]
    default_tree, _ = cd_tree
    cases_s, cases_d = reference_inputs(out, "cd_dynamics"), reference_inputs(default_tree, "cd_dynamics")
    assert len(cases_s) == len(cases_d) == 3
    n_sub = 10
    for (x_s, u_s, p_s), (x_d, u_d, p_d) in zip(cases_s, cases_d):
        shift = np.zeros(cd.NX)
        shift[cd.X["p"]] = com_s - com_d
        shift[cd.X["left_pos"]], shift[cd.X["right_pos"]] = feet_s[0] - feet_d[0], feet_s[1] - feet_d[1]
        assert np.allclose(x_s - x_d, shift, rtol=0, atol=1e-9)
        stance = [i for i, side in enumerate(cd.FEET) if u_d[cd.U[f"{side}_lambda"]][0] > 0]
        ratio = np.ones(cd.NU)
        for i in stance:
            ratio[cd.U[f"{cd.FEET[i]}_lambda"]] = np.sqrt(h_d / h_s)
        assert stance and np.allclose(u_s, u_d * ratio, rtol=1e-12, atol=0)
        assert np.array_equal(p_s[cd.PAR_CONTACT], p_d[cd.PAR_CONTACT])
        blocks_s, blocks_d = p_s[2:2 + 12 * n_sub].reshape(n_sub, 12), p_d[2:2 + 12 * n_sub].reshape(n_sub, 12)
        noise_s = (blocks_s[:, :9] - inertia_s.ravel()) / e_s
        noise_d = (blocks_d[:, :9] - inertia_d.ravel()) / e_d
        assert np.allclose(noise_s, noise_d, rtol=0, atol=1e-9) and np.abs(noise_d).max() > 0.01
        assert np.array_equal(blocks_s[:, 9:], blocks_d[:, 9:])  # L_hat: the same draw


def test_another_robots_tree_passes_make_test(sample_cd_tree, tmp_path):
    """The sample robot's CD-MPC tree builds and passes its check without Python (about 15 s)."""
    proc = make(sample_cd_tree, no_python_env(tmp_path), "test")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "passed: 11 of 11 checks passed" in proc.stdout


def test_the_trees_weights_are_the_controllers(cd_tree, robot):
    """The tree's reference DDP solve is weighted as the controller's CD-MPC (hmpc.mpc.weights), not the paper's."""
    out, _ = cd_tree
    line = next(ln for ln in (out / "reference.txt").read_text().splitlines() if ln.startswith("weights "))
    weights = np.array([float(w) for w in line.split()[2:]])
    models = cd.cd_mpc_models(robot.mass, weights=CDMPCOptions().weights)
    stage, paper = models.stage((True, True)).weights, cd.cd_mpc_models(robot.mass).stage((True, True)).weights
    assert np.array_equal(weights[:stage.size], stage) and not np.array_equal(stage, paper)
    assert CDMPCOptions().weights["base_rotation"] != cd.TABLE_1B_WEIGHTS["base_rotation"]


def _block(reference: Path, head: str) -> dict[str, np.ndarray]:
    """The keyed vectors of the reference.txt block whose first line is `head`, up to the next block; the result's
    vectors (after its "result" line) keyed with a "result " prefix."""
    lines = reference.read_text().splitlines()
    start, out, prefix = lines.index(head), {}, ""
    for ln in lines[start + 1:]:
        words = ln.split()
        if words[0] == "result":
            prefix = "result "
            continue
        if words[0] in ("function", "ddp", "ddp_al", "cd_step", "wb_problem", "wb_step", "wb_warm_start", "end"):
            break
        out[prefix + words[0]] = np.array([float(w) for w in words[2:]])
    return out


def test_the_trees_cd_step_is_the_controllers(cd_tree, robot):
    """The CD-MPC switch that `make test` checks the tree's C against (the Python DDP's solution from the controller's
    start, reference.txt) is the controller's plan: `CentroidalMPC.solve` of the same key frame and soles, solved by
    the CDDP, gives the same trajectories and multipliers (to the solvers' round-off)."""
    from hmpc import choreography
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.mpc.cd import CentroidalMPC

    out, _ = cd_tree
    mpc = CentroidalMPC(ReferenceMotion(choreography.load("part1", robot), robot))
    for k0, head in ((0, "cd_step cd 15 0 200"), (1, "cd_step cd 15 1 20")):
        block = _block(out / "reference.txt", head)
        plan = mpc.solve(k0, block["feet"].reshape(2, 3))
        np.testing.assert_allclose(plan.xs.ravel(), block["result xs"], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(plan.us.ravel(), block["result us"], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(np.concatenate(plan.multipliers[:-1]), block["result multipliers"], rtol=1e-8,
                                   atol=1e-8)
        assert plan.rho == block["result rho"][0]
        np.testing.assert_array_equal(plan.xs[0], block["x0"])  # the start: the measured soles in x0
    assert not np.array_equal(block["x0"], block["xs_prev"].reshape(16, -1)[1])  # (the soles moved it)
