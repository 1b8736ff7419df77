"""The `hmpc` command line.

Every command prints readable text by default and exactly one JSON object on stdout
with --json. Exit codes: 0 success, 2 bad input (one line naming the file and the
problem), 1 internal failure, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from hmpc import stop
from hmpc.errors import InputError, output_folder
from hmpc.fmt import number

if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless: offscreen rendering by EGL (read when mujoco is imported)

EXAMPLES = {
    "bench solvers": "hmpc bench solvers --json\n  hmpc bench solvers --problem cd --instances 2 --out runs/bench",
    "bench reference": "hmpc bench reference --json\n  hmpc bench reference choreography/part1.yaml --repeat 10",
    "bench loop": "hmpc bench loop --json\n  hmpc bench loop --seconds 1",
    "bench peers": "pip install -e '.[peers]'\n  hmpc bench peers --json\n  hmpc bench peers --repeat 50",
    "bench mpc": "hmpc bench mpc --json\n  hmpc bench mpc --seconds 5 --out runs/bench",
    "codegen": "hmpc codegen --out build/c_tree --json\n  cd build/c_tree && make -j2 test\n"
               "  hmpc codegen --out build/c_tree --bench",
    "dance": "hmpc dance --duration 5 --out runs/first\n"
             "  hmpc dance ../shared/reference/choreonoid/motion/boxstep.pseq --out runs/boxstep --json\n"
             "  hmpc dance part1 --video --out runs/part1\n"
             "  hmpc dance --mode realtime --speed 0.2 --duration 6 --out runs/realtime",
    "reproduce": "hmpc reproduce --robots\n  hmpc reproduce --seconds 2 --instances 1 --out runs/quick_study",
    "plot": "hmpc plot runs/dance\n  hmpc plot runs/dance --video",
    "study": "hmpc study examples/study_pushes.yaml --out runs/pushes --json\n"
             "  hmpc study examples/study_pushes.yaml --address ray-head:6379",
    "tune": "hmpc tune examples/tune_weights.yaml --trials 20 --out runs/tune --json",
    "choreo info": "hmpc choreo info --json\n  hmpc choreo info ../shared/reference/choreonoid/motion/boxstep.pseq",
    "choreo check": "hmpc choreo check my_dance.yaml",
    "choreo import": "hmpc choreo import boxstep.pseq -o boxstep.yaml\n  hmpc choreo info boxstep.yaml",
    "robot info": "hmpc robot info --json\n  hmpc robot info robots/humanoid32.xml",
    "robot check": "hmpc robot check --samples 50 --json",
    "robot import-body": "hmpc robot import-body my_robot.body -o my_robot.xml\n"
                         "  hmpc robot info my_robot.xml",
    "robot import-urdf": "hmpc robot import-urdf my_robot.urdf -o my_robot.xml --knee-bend 20\n"
                         "  hmpc robot check my_robot.xml",
}


def _robot_info(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.robot.model import Robot

    robot = Robot.load(args.robot)
    limbs = robot.limb_mass
    ratio = {
        "arm": (limbs["left_arm"] + limbs["right_arm"]) / (2.0 * robot.mass),
        "leg": (limbs["left_leg"] + limbs["right_leg"]) / (2.0 * robot.mass),
    }
    info = {
        "name": robot.name,
        "mjcf": str(robot.mjcf_path),
        "n_dof": robot.n_dof,
        "mass": robot.mass,
        "mass_ratio": ratio,
        "limb_mass": limbs,
        "feet": [robot.meta.feet[s].frame for s in ("left", "right")],
        "base_link": robot.meta.base_link,
        "nominal_base_height": robot.meta.nominal_base_height,
        "joints": robot.joint_names,
        "groups": robot.meta.groups,
    }
    lines = [
        f"robot {robot.name}  ({robot.mjcf_path})",
        f"  actuated joints  {robot.n_dof}",
        f"  mass             {robot.mass:.3f} kg  (each arm {100 * ratio['arm']:.1f} %, each leg "
        f"{100 * ratio['leg']:.1f} %)",
        f"  base link        {robot.meta.base_link}, nominal height {robot.meta.nominal_base_height:.3f} m",
        f"  feet             {', '.join(info['feet'])}",
    ]
    for group, joints in robot.meta.groups.items():
        lines.append(f"  {group:<16} {' '.join(joints)}")
    return info, "\n".join(lines)


def _robot_check(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.robot.check import check_robot
    from hmpc.robot.model import Robot

    if args.samples < 1:
        raise InputError(None, "--samples must be at least 1")
    report = check_robot(Robot.load(args.robot), samples=args.samples, seed=args.seed)
    report["tolerance"] = args.tol
    report["passed"] = all(v <= args.tol for v in report["max_err"].values())
    lines = [f"robot {report['robot']}: {report['samples']} random states (seed {report['seed']}), "
             "symbolic vs pinocchio vs MuJoCo, worst absolute error (SI units)"]
    for name, err in report["max_err"].items():
        lines.append(f"  {name:<24} {err:9.2e}  {'ok' if err <= args.tol else 'FAIL'}")
    lines.append("passed" if report["passed"] else f"FAILED: errors above {args.tol:g}")
    return report, "\n".join(lines)


def _robot_import_body(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.robot.body_import import import_body

    return _robot_import(import_body, args.body, args)


def _robot_import_urdf(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.robot.urdf_import import import_urdf

    return _robot_import(import_urdf, args.urdf, args)


def _robot_import(importer: Callable, source: str, args: argparse.Namespace) -> tuple[dict, str]:
    """Run an importer (`import_body`, `import_urdf`) with the --feet and --knee-bend options."""
    import math

    feet = tuple(args.feet.split(",")) if args.feet else None
    if feet is not None and len(feet) != 2:
        raise InputError(None, "--feet takes two link names, left and right: --feet L_FOOT,R_FOOT")
    if not (math.isfinite(args.knee_bend) and 0.0 <= args.knee_bend < 90.0):
        raise InputError(None, f"--knee-bend must be an angle in [0, 90) degrees, got {args.knee_bend:g}")
    res = importer(source, args.out, feet=feet, knee_bend=math.radians(args.knee_bend))
    info = {"out": str(res.out), "metadata": str(res.meta_path), "n_dof": res.n_dof, "mass": res.mass,
            "notes": res.notes}
    lines = [f"wrote {res.out} and {res.meta_path}: {res.n_dof} joints, {res.mass:.3f} kg"]
    lines += [f"  note: {n}" for n in res.notes]
    return info, "\n".join(lines)


def _load_choreography(args: argparse.Namespace, robot):
    """args.choreo for `robot`, played at args.tempo (a positive number; tempo 0.5 = half speed)."""
    import math

    from hmpc import choreography

    try:
        tempo = float(args.tempo)
    except ValueError:
        raise InputError(None, f"--tempo must be a positive number, got {args.tempo!r}") from None
    if not (math.isfinite(tempo) and tempo > 0.0):
        raise InputError(None, f"--tempo must be a positive number, got {args.tempo!r}")
    return choreography.load(args.choreo, robot).at_tempo(tempo)


def _choreo_info(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc import choreography
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.robot.model import Robot

    robot = Robot.load(args.robot)
    choreo = _load_choreography(args, robot)
    reference = ReferenceMotion(choreo, robot)  # every key frame valid: the legs reach the feet within limits
    speed, fastest = choreography.max_joint_speed(choreo, reference)  # legs included (by IK)
    lifts = choreo.lift_offs()
    info = {
        "name": choreo.name,
        "source": str(choreo.source),
        "robot": robot.name,
        "tempo": choreo.tempo,
        "n_keyframes": choreo.n_keyframes,
        "duration": choreo.duration,
        "n_steps": len(lifts),
        "lift_offs": [{"foot": side, "time": t} for side, t in lifts],
        "max_joint_speed": speed,
        "max_joint_speed_joint": fastest,
        "feet": [robot.meta.feet[s].frame for s in ("left", "right")],
        "contact_phases": choreo.contact_phases(),
        "contacts": choreo.contact_intervals(),
        "surfaces": [surface.as_dict() for surface in choreo.surfaces()],
        "notes": choreo.notes,
    }
    per_foot = {s: sum(1 for side, _ in lifts if side == s) for s in ("left", "right")}
    lines = [
        f"choreography {choreo.name}  ({choreo.source})  for robot {robot.name}",
        f"  key frames       {choreo.n_keyframes} over {choreo.duration:.3f} s",
        f"  foot lift-offs   {len(lifts)} (left {per_foot['left']}, right {per_foot['right']})",
        f"  max joint speed  {speed:.2f} rad/s ({fastest})",
    ] + _contact_lines(info["contacts"], info["surfaces"]) + [f"  note: {n}" for n in choreo.notes]
    return info, "\n".join(lines)


def _contact_lines(contacts: dict[str, list[dict]], surfaces: list[dict], listed: int = 12) -> list[str]:
    """Text of `choreo info`'s contacts (per foot: time per kind, and the intervals where few) and surfaces."""
    lines = []
    for side, runs in contacts.items():
        total = {}
        for run in runs:
            total[run["kind"]] = total.get(run["kind"], 0.0) + run["end"] - run["start"]
        lines.append(f"  contacts {side:<7} " + ", ".join(f"{kind} {total[kind]:.2f} s" for kind in sorted(total)))
        if len(runs) <= listed:
            lines.append("    " + ", ".join(f"{r['kind']} {r['start']:g}-{r['end']:g} s" for r in runs))
    for n, surface in enumerate(surfaces):
        point, normal = (", ".join(f"{v:.3f}" for v in surface[key]) for key in ("point", "normal"))
        lines.append(f"  surface {n}        point ({point}) m, normal ({normal}), friction {surface['friction']:g}")
    return lines


def _choreo_check(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc import choreography
    from hmpc.robot.model import Robot

    conflict = _load_choreography(args, Robot.load(args.robot)).surface_conflict()
    if conflict is not None:
        raise InputError(choreography.resolve_choreography(args.choreo), conflict)
    info, _ = _choreo_info(args)
    return {"valid": True, "n_keyframes": info["n_keyframes"], "source": info["source"]}, \
        f"{info['source']}: valid, {info['n_keyframes']} key frames over {info['duration']:.3f} s"


def _choreo_import(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.choreography.pseq import import_pseq
    from hmpc.robot.model import Robot

    if Path(args.pseq).suffix != ".pseq":
        raise InputError(args.pseq, "expected a Choreonoid .pseq file")
    robot = Robot.load(args.robot)
    choreo = import_pseq(args.pseq, robot)
    out = Path(args.out)
    try:
        choreo.save(out)
    except OSError as exc:
        raise InputError(out, f"cannot write: {exc.strerror}") from None
    info = {"out": str(out), "n_keyframes": choreo.n_keyframes, "duration": choreo.duration, "notes": choreo.notes}
    lines = [f"wrote {out}: {choreo.n_keyframes} key frames over {choreo.duration:.3f} s"]
    return info, "\n".join(lines + [f"  note: {n}" for n in choreo.notes])


def _pace_line(rt: dict, cycles: int) -> str:
    """How well a realtime run kept to the wall clock (`Pacer`'s counts)."""
    line = (f"  realtime at speed {rt['speed']:g}: at most {1e3 * rt['max_lag_s']:.0f} ms (simulation time) behind "
            f"the clock, {rt['late_cycles']} of {cycles} cycles late by over 1 ms of wall time")
    if rt["max_lag_s"] > 0.1:
        line += "; this machine did not keep pace at this speed (a lower --speed does)"
    return line


def _dance(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.loop.dance import dance
    from hmpc.loop.hybrid import HybridOptions
    from hmpc.mpc.weights import load_weight_profile, with_weights
    from hmpc.robot.model import Robot

    if args.duration is not None and not args.duration > 0:
        raise InputError(None, "--duration must be a positive number of seconds")
    if not args.speed > 0:
        raise InputError(None, "--speed must be positive")
    profile = load_weight_profile(args.weights) if args.weights else None
    scenario = _scenario(args)
    robot = Robot.load(args.robot)
    choreo = _load_choreography(args, robot)
    options = HybridOptions.debug() if args.debug else HybridOptions()
    if profile:
        options = with_weights(options, profile)
    out = output_folder(args.out)
    result = dance(robot, choreo, out, duration=args.duration, options=options, progress=not args.quiet,
                   mode=args.mode, speed=args.speed, scenario=scenario)
    s = result.summary
    status = s["fall"] if s["fell"] else ("interrupted" if s["interrupted"] else "danced to the end")
    peak, zmp = s["L_peak"], s["zmp_in_support"]
    lines = [
        f"{choreo.name} on {robot.name}: {status}",
        f"  sim time {s['sim_time']:.3f} s, wall {s['wall_time']:.1f} s, real-time factor {number(s['rtf'], 3)} "
        f"(after a start-up of {s['startup_s']:.1f} s)",
        f"  CoM tracking RMS {number(s['com_rms_err'], 4, ' m')} ({number(s['com_rms_err_cd'], 4, ' m')} from the "
        f"CD-MPC's plan), ZMP in support {number(None if zmp is None else 100 * zmp, 1, ' %')}",
        f"  |L| peak: reference {number(peak['reference'], 2)}, CD-MPC {number(peak['cd'], 2)}, "
        f"WB-MPC {number(peak['wb'], 2)}, measured {number(peak['measured'], 2)} kg m^2/s",
    ]
    for kind in ("cd", "wb"):
        t = s["timing"][kind]
        if t["mean_ms"] is not None:
            lines.append(f"  {kind.upper()}-MPC solve: mean {t['mean_ms']:.1f} ms, max {t['max_ms']:.1f} ms "
                         f"({s[f'n_{kind}_solves']} solves)")
    skipped = s.get("realtime", {}).get("skipped_turns", 0)
    skips = f"; {skipped} of the misses are turns skipped, their thread still busy" if skipped else ""
    lines.append(f"  deadline misses: {s['deadline_misses']} of {s['n_wb_solves']} WB-MPC solves "
                 f"(deadline {s['deadline_ms']:.0f} ms{skips}), solve failures: {s['solve_failures']}")
    if "realtime" in s:
        lines.append(_pace_line(s["realtime"], round(s["sim_time"] * 1000)))
    if s["perturbations"]:
        lines.append(_robustness_line(s))
    lines.append(f"  wrote {result.summary_path} and {result.log_path}")
    s = dict(s, files=[str(result.summary_path), str(result.log_path)])
    if s["sim_time"] > 0:
        _studies(args, robot, out, s, lines)
    else:
        lines.append("  no figures: the run stopped before its first control cycle")
    return s, "\n".join(lines)


def _scenario(args: argparse.Namespace):
    """The perturbations of `hmpc dance`: the --scenario file, with the simple options overriding its fields
    (--push adding pushes)."""
    from dataclasses import replace

    from hmpc.loop.perturb import ModelError, Scenario, load_scenario, parse_push_option, parse_scenario

    scenario = load_scenario(args.scenario) if args.scenario else Scenario()
    kw = {}
    for key, value in (("friction", args.friction), ("seed", args.seed)):
        if value is not None:  # the file's checks, naming the option
            kw[key] = getattr(parse_scenario({key: value}, f"--{key}"), key)
    if args.push:
        kw["pushes"] = scenario.pushes + tuple(parse_push_option(p) for p in args.push)
    if args.mass_scale is not None:
        me = parse_scenario({"model_error": {"mass_scale": args.mass_scale}}, "--mass-scale").model_error
        kw["model_error"] = replace(scenario.model_error or ModelError(), mass_scale=me.mass_scale)
    if args.extra_latency_ms is not None:
        kw["latency"] = parse_scenario({"latency": {"extra_ms": args.extra_latency_ms,
                                                    "jitter_ms": (scenario.latency.jitter_ms if scenario.latency
                                                                  else 0.0)}}, "--extra-latency-ms").latency
    return replace(scenario, **kw)


def _robustness_line(s: dict) -> str:
    """The robustness figures of a perturbed run, in one line."""
    r = s["robustness"] or {}
    rec = ", ".join("never" if x is None else f"{x:.2f} s" for x in r.get("recovery_s", []))
    return (f"  perturbed ({', '.join(k for k in s['perturbations'] if k != 'seed')}): CoM peak deviation "
            f"{number(r.get('com_peak_dev'), 3, ' m')}, ZMP margin min {number(r.get('zmp_margin_min'), 3, ' m')}"
            + (f", recovery after each push: {rec}" if rec else "")
            + (f", fell at {s['fall_time']:.3f} s" if s["fall_time"] is not None else ""))


def _studies(args: argparse.Namespace, robot, out: Path, info: dict, lines: list[str]) -> None:
    """The figures and tables of a run folder, its video (--video) and the viewer (--watch)."""
    if not getattr(args, "no_figures", False):
        from hmpc.study.report import draw_run

        paths = draw_run(out, robot=robot.meta.path or robot.name)
        info["files"] = info.get("files", []) + [str(p) for p in paths]
        lines.append(f"  drew {len(paths) - 2} figures and timing.md / timing.csv into {out}")
    if args.video:
        from hmpc.study.video import render_video

        video = render_video(out, robot, fps=args.fps)
        info["video"] = {k: str(v) if isinstance(v, Path) else v for k, v in video.items()}
        lines.append(f"  rendered {video['video']} ({video['frames']} frames at {video['fps']} fps, "
                     f"{video['render_s']:.1f} s) and {video['strip']}")
    if args.watch:
        from hmpc.study.video import watch

        watch(out, robot)


def _plot(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.loop import log_schema
    from hmpc.robot.model import Robot

    out = Path(args.run)
    log = log_schema.load(out / log_schema.LOG_NAME)  # a missing, old or malformed log is bad input
    robot = Robot.load(args.robot or log_schema.robot_spec(log))  # the run's robot: its metadata, else its name
    info: dict = {"run": str(out), "files": []}
    lines = [f"run {out}"]
    _studies(args, robot, out, info, lines)
    return info, "\n".join(lines)


def _reproduce(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.study.reproduce import ReproduceOptions, reproduce

    if args.seconds is not None and not args.seconds > 0:
        raise InputError(None, "--seconds must be a positive number of seconds")
    if args.instances < 1:
        raise InputError(None, "--instances must be at least 1")
    out = output_folder(args.out)
    options = ReproduceOptions(seconds=args.seconds, instances=args.instances, strip=not args.no_strip,
                               video=args.video, robots=args.robots, robustness=args.robustness)
    study = reproduce(out, options, progress=not args.quiet)
    lines = [f"rewrote {out}: {', '.join(study['runs'])}, the solver comparison and the MPC timing "
             f"({study['wall_s'] / 60:.1f} min); see {out / 'README.md'}"]
    for part, run in study["runs"].items():
        s = run["summary"]
        lines.append(f"  {part}: {s['fall'] if s['fell'] else 'danced to the end'} ({s['sim_time']:.2f} s)")
    return study, "\n".join(lines)


def _study(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.study.study import load_study, run_study

    study = load_study(args.file)
    _check_cpus(args)
    out = output_folder(args.out or study.out or Path("runs") / Path(args.file).stem)
    r = run_study(study, out, address=args.address, num_cpus=args.num_cpus, progress=not args.quiet,
                  retry_failed=args.retry_failed)
    status = "interrupted" if r["interrupted"] else "done"
    lines = [f"study {args.file}: {status}, {r['finished']} of {r['runs']} runs finished ({r['resumed']} from an "
             f"earlier run, {r['launched']} launched), {r['failed']} failed, {r['wall_s'] / 60:.1f} min",
             f"  table {r['table']}"] + [f"  figure {f}" for f in r["figures"]]
    return r, "\n".join(lines)


def _tune(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.study.tune import load_tune, tune, tune_text

    spec = load_tune(args.file)
    _check_cpus(args)
    if args.trials is not None and args.trials < 1:
        raise InputError(None, "--trials must be at least 1")
    out = output_folder(args.out or spec.out or Path("runs") / Path(args.file).stem)
    r = tune(spec, out, trials=args.trials, address=args.address, num_cpus=args.num_cpus, progress=not args.quiet)
    return r, tune_text(r)


def _check_cpus(args: argparse.Namespace) -> None:
    if args.num_cpus is not None and args.num_cpus < 1:
        raise InputError(None, "--num-cpus must be at least 1")


def _add_ray_args(p: argparse.ArgumentParser) -> None:
    """The options of the commands that run on Ray (`study`, `tune`)."""
    p.add_argument("file", metavar="FILE.yaml", help="study file (docs/studies.md)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: the file's `out`, else runs/<file name>); a rerun into the same "
                        "folder resumes")
    p.add_argument("--address", default=None, metavar="A",
                   help="join the Ray cluster at A (host:port, or auto); default: a local Ray, one worker a core")
    p.add_argument("--num-cpus", type=int, default=None, metavar="N",
                   help="local Ray: N workers (default: the number of cores)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _codegen(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.deploy.tree import write_tree
    from hmpc.robot.model import Robot

    robot = Robot.load(args.robot)
    if args.bench and args.no_check:
        raise InputError(None, "--bench needs the tree built: leave out --no-check")
    res = write_tree(robot, Path(args.out), compile_check=not args.no_check, include=args.include)
    info = {"out": str(res.out), "robot": robot.name, "functions": res.functions, "compile_s": res.compile_s,
            "cached": res.cached, "checked": not args.no_check, "files": res.files}
    bench_lines = []
    if args.bench:
        from hmpc.deploy.tree import bench_tree, cd_switch_ms, wb_problem_case

        info["bench"] = bench_tree(res.out)
        bench_lines = [f"  C only, make bench: {k} median {v['median_ms']:.4f} ms (max {v['max_ms']:.4f})"
                       for k, v in info["bench"].items()]
        info["controller"] = {}
        if "cd_step cd/switch" in info["bench"]:
            info["controller"]["cd_switch_ms"] = cd_switch_ms(robot)
            bench_lines.append(f"  the same CD-MPC switch in the controller (Python driving C): "
                               f"{info['controller']['cd_switch_ms']:.4f} ms (median)")
        if "wb_problem wb" in info["bench"]:
            info["controller"] |= wb_problem_case(robot).controller_ms(runs=50)
            bench_lines.append(f"  the same WB-MPC problem in the controller (Python driving C): built in "
                               f"{info['controller']['problem_ms']:.4f} ms, built and solved in "
                               f"{info['controller']['solve_ms']:.4f} ms (medians)")
    if res.cached:
        status = "unchanged (same content hash), nothing rebuilt"
    elif args.no_check:
        status = "written, not built (--no-check)"
    else:
        status = f"built and checked by `make test` in {res.compile_s:.1f} s"
    lines = [f"C tree {res.out}: {len(res.functions)} functions of {robot.name}, {status}",
             "  " + " ".join(res.functions),
             f"  to build and check it without Python: cd {res.out} && make -j2 test", *bench_lines]
    return info, "\n".join(lines)


def _bench_solvers(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc import choreography
    from hmpc.robot.model import Robot
    from hmpc.study import bench

    if args.instances < 1:
        raise InputError(None, "--instances must be at least 1")
    robot = Robot.load(args.robot)
    choreo = choreography.load(args.choreo, robot)
    problems = ("cd", "wb") if args.problem is None else (args.problem,)
    out = output_folder(args.out)
    keys = None
    if args.keys is not None:
        try:
            keys = [int(k) for k in args.keys.split(",")]
        except ValueError:
            raise InputError(None, f"--keys must be key frame numbers separated by commas, not {args.keys!r}") from None
        if min(keys) < 0 or max(keys) > choreo.n_keyframes - 2:
            raise InputError(None, f"--keys: key frames must lie in 0 .. {choreo.n_keyframes - 2}")
    result = bench.bench_solvers(robot, choreo, problems=problems, instances=args.instances, out=out,
                                 cd_start=args.cd_start, keys=keys)
    return result, bench.solvers_text(result)


def _bench_mpc(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc import choreography
    from hmpc.robot.model import Robot
    from hmpc.study import bench

    if args.seconds is not None and not args.seconds > 0:
        raise InputError(None, "--seconds must be a positive number of seconds")
    robot = Robot.load(args.robot)
    choreo = choreography.load(args.choreo, robot)
    result = bench.bench_mpc(robot, choreo, seconds=args.seconds, out=output_folder(args.out))
    return result, bench.mpc_text(result)


def _bench_loop(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc import choreography
    from hmpc.robot.model import Robot
    from hmpc.study import bench

    if not args.seconds > 0:
        raise InputError(None, "--seconds must be a positive number of seconds")
    robot = Robot.load(args.robot)
    result = bench.bench_loop(robot, choreography.load(args.choreo, robot), seconds=args.seconds)
    return result, bench.loop_text(result)


def _bench_peers(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc.study import bench, peers

    if args.repeat < 1:
        raise InputError(None, "--repeat must be at least 1")
    result = peers.bench_peers(repeat=args.repeat)
    result["machine"] = bench.machine_info()
    return result, peers.peers_text(result)


def _bench_reference(args: argparse.Namespace) -> tuple[dict, str]:
    from hmpc import choreography
    from hmpc.robot.model import Robot
    from hmpc.study import bench

    if args.repeat < 1:
        raise InputError(None, "--repeat must be at least 1")
    robot = Robot.load(args.robot)
    choreo = choreography.load(args.choreo, robot)
    r = bench.bench_reference(robot, choreo, repeat=args.repeat)
    text = (f"reference of {choreo.name} at 1 kHz: {r['samples']} samples over {r['duration_s']:.1f} s\n"
            f"  whole body {r['whole_body_ms']['median']:.0f} ms (max {r['whole_body_ms']['max']:.0f}), "
            f"centroidal {r['centroidal_ms']['median']:.0f} ms (max {r['centroidal_ms']['max']:.0f}), "
            f"total {r['total_ms']['median']:.0f} ms (max {r['total_ms']['max']:.0f}); median of {r['repeat']}, "
            f"load average {', '.join(f'{x:.1f}' for x in r['machine']['load_average'] or [])}")
    return r, text


def _add_choreo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("choreo", nargs="?", default=None, metavar="CHOREO",
                   help="built-in name, hmpc YAML or Choreonoid .pseq (default: the built-in dance)")
    p.add_argument("--robot", default=None, metavar="ROBOT", help="robot name or path (default: humanoid32)")


def _add_tempo_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tempo", default="1", metavar="X",
                   help="play the choreography X times as fast: key times divided by X (0.5 = half speed; default 1)")


def _add_import_args(p: argparse.ArgumentParser, feet_default: str) -> None:
    """The output and options of the robot importers."""
    p.add_argument("-o", "--out", required=True, metavar="OUT.xml", help="MJCF to write (metadata goes beside it)")
    p.add_argument("--feet", metavar="LEFT,RIGHT", help=f"foot link names (default: {feet_default})")
    p.add_argument("--knee-bend", type=float, default=0.0, metavar="DEG",
                   help="bend the nominal posture's knees by DEG degrees, the hips and ankles keeping the soles flat "
                        "(default 0: the file's posture)")


def _add_robot_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("robot", nargs="?", default=None, metavar="ROBOT",
                   help="registered name, MJCF path or .robot.yaml metadata path (default: humanoid32)")


def _add_video_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--video", action="store_true",
                   help="render DIR/dance.mp4 offscreen (camera following the robot, footsteps, CoM and ZMP drawn) "
                        "and DIR/strip.png, a strip of stills")
    p.add_argument("--fps", type=int, default=30, help="video frames per second (default 30)")
    p.add_argument("--watch", action="store_true", help="replay the run in MuJoCo's viewer (needs a display)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmpc", description="Humanoid optimal control with CasADi: robots, choreography, hybrid MPC dance.",
        epilog="example:\n  hmpc robot info --json", formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    robot = sub.add_parser("robot", help="inspect, check and import robot models",
                           description="Inspect, check and import robot models.")
    rsub = robot.add_subparsers(dest="robot_command", required=True, metavar="SUBCOMMAND")

    def command(parent, name: str, full: str, func: Callable, help_text: str) -> argparse.ArgumentParser:
        p = parent.add_parser(name, help=help_text, description=help_text, epilog="example:\n  " + EXAMPLES[full],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.set_defaults(func=func)
        return p

    p = command(rsub, "info", "robot info", _robot_info, "Name, joints, mass and per-limb mass ratios, feet.")
    _add_robot_arg(p)
    p = command(rsub, "check", "robot check", _robot_check,
                "Self-check: symbolic kinematics vs pinocchio vs MuJoCo at random states (CoM, foot poses and "
                "velocities, composite inertia, centroidal and local angular momentum, Jacobians). Exit 1 if any "
                "error exceeds --tol.")
    _add_robot_arg(p)
    p.add_argument("--samples", type=int, default=20, help="random states to compare (default 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--tol", type=float, default=1e-8, help="largest accepted absolute error (default 1e-8)")
    p = command(rsub, "import-body", "robot import-body", _robot_import_body,
                "Convert a Choreonoid .body file (format 1.0 or 2.0) to MJCF plus hmpc robot metadata.")
    p.add_argument("body", metavar="FILE.body", help="Choreonoid body file")
    _add_import_args(p, "footLinks or the lowest links")
    p = command(rsub, "import-urdf", "robot import-urdf", _robot_import_urdf,
                "Convert a URDF file (read by pinocchio) to MJCF plus hmpc robot metadata, as import-body does.")
    p.add_argument("urdf", metavar="FILE.urdf", help="URDF file")
    _add_import_args(p, "the lowest links")

    p = command(sub, "dance", "dance", _dance,
                "Dance a choreography in MuJoCo under the hybrid MPC (CD-MPC + staggered WB-MPC + inverse "
                "dynamics); writes OUT/summary.json, OUT/log.npz, the figures and timing.md / timing.csv.")
    _add_choreo_args(p)
    _add_tempo_arg(p)
    p.add_argument("--out", default="runs/dance", metavar="DIR", help="run folder (default runs/dance)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="seconds to dance (default: all)")
    p.add_argument("--mode", choices=("sim", "realtime"), default="sim",
                   help="sim: latency emulated in simulation time, reproducible (default); realtime: wall clock")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="realtime mode: simulation time runs at X times the wall clock (default 1; below 1 gives "
                        "the solves more wall time per simulated second)")
    p.add_argument("--debug", action="store_true", help="one WB-MPC thread, zero latency")
    p.add_argument("--weights", default=None, metavar="FILE",
                   help="YAML weight profile {cd: {name: value}, wb: {name: value}} overriding the MPCs' weights by "
                        "name (docs/weights.md); summary.json records the weights used")
    g = p.add_argument_group("perturbations (docs/scenarios.md)")
    g.add_argument("--scenario", default=None, metavar="FILE",
                   help="YAML scenario file: pushes, model error, noise, latency, friction, torque scale, faults")
    g.add_argument("--push", action="append", default=[], metavar="TIME:IMPULSE:DIRECTION",
                   help="a push on the base link for 0.1 s: TIME s (or random), IMPULSE N s, DIRECTION deg from "
                        "the world x axis (90: +y, or random); repeatable, added to the scenario's")
    g.add_argument("--mass-scale", type=float, default=None, metavar="X",
                   help="the simulated robot's link masses x X (the MPCs keep the nominal model)")
    g.add_argument("--extra-latency-ms", type=float, default=None, metavar="MS",
                   help="every WB-MPC solve released MS ms later")
    g.add_argument("--friction", type=float, default=None, metavar="MU", help="floor friction (default 1.0)")
    g.add_argument("--seed", type=int, default=None, metavar="N", help="seed of the perturbations' draws (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="skip the figures and timing tables")
    _add_video_args(p)

    p = command(sub, "plot", "plot", _plot,
                "Re-draw a run's figures (footsteps, CoM/ZMP, angular momentum, joint tracking, solve times) and "
                "its timing.md / timing.csv from DIR/log.npz alone; optionally its video.")
    p.add_argument("run", metavar="DIR", help="run folder written by `hmpc dance --out DIR`")
    p.add_argument("--robot", default=None, metavar="ROBOT", help="robot name or path (default: the run's)")
    _add_video_args(p)

    p = command(sub, "reproduce", "reproduce", _reproduce,
                "Run the paper's study on the built-in dance and rewrite OUT: both parts danced (figures of Figs. "
                "8 and 9, Table II timing, a strip of stills), the solver comparison, the MPC timing, and "
                "OUT/README.md with the machine, the command and our figures beside the paper's.")
    p.add_argument("--out", default="results", metavar="DIR", help="folder to rewrite (default results)")
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help="dance only the first S seconds of each part (default: all)")
    p.add_argument("--instances", type=int, default=5, metavar="N", help="solver comparison instances (default 5)")
    p.add_argument("--no-strip", action="store_true", help="no strip of stills (no offscreen rendering)")
    p.add_argument("--video", action="store_true", help="also an MP4 of each part")
    p.add_argument("--robots", action="store_true",
                   help="also dance every robot and sequence (humanoid32, SR1 from ../shared, G1 from "
                        "example-robot-data, where present) into OUT/robots/ and a table of OUT/README.md")
    p.add_argument("--robustness", action="store_true",
                   help="also the robustness grid (hmpc/study/robustness.yaml: 411 whole dances, hours on 2 cores; "
                        "the study extra) into OUT/robustness/ and a section of OUT/README.md; a rerun skips the "
                        "finished runs")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")

    p = command(sub, "study", "study", _study,
                "Run a study (docs/studies.md): every run of the study file's choreographies x robots x scenarios x "
                "weights x seeds a Ray task dancing in simulation mode; writes DIR/table.csv (one row a run, kept "
                "as runs finish, resumed on a rerun) and the figures its inputs allow.")
    _add_ray_args(p)
    p.add_argument("--retry-failed", action="store_true", help="rerun the failed rows of an earlier run too")
    p = command(sub, "tune", "tune", _tune,
                "Tune MPC weights with Optuna (TPE, seeded) on the file's training runs through the study engine, "
                "then judge the best and the default weights on its validation runs; writes DIR/best_weights.yaml "
                "(for hmpc dance --weights), DIR/trials.csv, DIR/optuna.db (a rerun resumes).")
    _add_ray_args(p)
    p.add_argument("--trials", type=int, default=None, metavar="N", help="trials in all (default: the file's, else 20)")

    p = command(sub, "codegen", "codegen", _codegen,
                "Write a self-contained C tree of the robot's CD-MPC and WB-MPC model functions and the DDP solver, "
                "the CD-MPC's solve at a key frame switch, and the WB-MPC's problems from a CD-MPC plan, their warm "
                "start and solve in C (generated sources, hmpc_models.h, cd_step.c, gather.c, wb_problem.c, "
                "wb_step.c, a Makefile whose `make test` checks them, a DDP solve and the controller's CD-MPC and "
                "WB-MPC solves against Python's values without Python; `make bench` times them), then build and "
                "check it; an unchanged tree is not rebuilt (compile_s 0).")
    p.add_argument("--robot", default=None, metavar="ROBOT", help="robot name or path (default: humanoid32)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory of the tree: new, empty or an earlier tree")
    p.add_argument("--include", default="cd,wb", metavar="FAMILIES", help="cd, wb or cd,wb (default cd,wb)")
    p.add_argument("--no-check", action="store_true", help="write the tree only; do not run `make test`")
    p.add_argument("--bench", action="store_true",
                   help="then `make bench` (C only, 200 runs each: every function, every DDP solve of the "
                        "checks, the CD-MPC steps, the WB-MPC problem built and solved) and the same CD-MPC switch "
                        "and WB-MPC problem in the controller from Python (cd_switch_ms; problem_ms, solve_ms); "
                        "JSON: bench, controller")

    choreo = sub.add_parser("choreo", help="inspect, check and import key-pose choreographies",
                            description="Inspect, check and import key-pose choreographies.")
    csub = choreo.add_subparsers(dest="choreo_command", required=True, metavar="SUBCOMMAND")
    p = command(csub, "info", "choreo info", _choreo_info,
                "Key frames, duration, foot lift-offs, peak joint speed and contact phases of a choreography.")
    _add_choreo_args(p)
    _add_tempo_arg(p)
    p = command(csub, "check", "choreo check", _choreo_check, "Validate a choreography against a robot.")
    _add_choreo_args(p)
    _add_tempo_arg(p)
    p = command(csub, "import", "choreo import", _choreo_import,
                "Convert a Choreonoid pose sequence (.pseq) to an hmpc choreography YAML.")
    p.add_argument("pseq", metavar="FILE.pseq", help="Choreonoid pose sequence")
    p.add_argument("--robot", default=None, metavar="ROBOT", help="robot name or path (default: humanoid32)")
    p.add_argument("-o", "--out", required=True, metavar="OUT.yaml", help="choreography YAML to write")

    bench_p = sub.add_parser("bench", help="benchmark the solvers and the MPCs on the dance",
                             description="Benchmark the solvers and the MPCs on the dance.")
    bsub = bench_p.add_subparsers(dest="bench_command", required=True, metavar="SUBCOMMAND")
    p = command(bsub, "solvers", "bench solvers", _bench_solvers,
                "Solve CD-MPC and WB-MPC instances of the dance with ddp, cddp, ipopt and fatrop to tolerance, with "
                "the MPCs' constraints (problems cd, wb) and without (cd-unconstrained, wb-unconstrained); per "
                "problem and solver: time, iterations, cost gap to the best, defects, constraint violation, active "
                "rows. Writes DIR/solvers.json, solvers.md and solvers.png. Exit 1 if the solvers disagree (gap > "
                "1e-4, defect > 1e-6, violation > 1e-6).")
    _add_choreo_args(p)
    p.add_argument("--problem", choices=("cd", "wb"), default=None,
                   help="only CD-MPC or WB-MPC instances (default both)")
    p.add_argument("--instances", type=int, default=5, metavar="N", help="instances per problem (default 5)")
    p.add_argument("--keys", default=None, metavar="K,K",
                   help="the instances' key frames (comma-separated) instead of --instances spread over the dance")
    p.add_argument("--out", default="runs/bench", metavar="DIR", help="output folder (default runs/bench)")
    p.add_argument("--cd-start", choices=("mpc", "reference"), default="mpc",
                   help="initial state of the CD windows: the CD-MPC's own along the dance (default) or the "
                        "reference state")
    p = command(bsub, "mpc", "bench mpc", _bench_mpc,
                "Time the CD-MPC (15 intervals, 20 iterations) and the WB-MPC (10 steps, 2 iterations) warm-started "
                "along the dance, where the time goes, and the two-thread speed-up; writes DIR/mpc.json.")
    _add_choreo_args(p)
    p.add_argument("--seconds", type=float, default=None, metavar="S", help="seconds of the dance (default: all)")
    p.add_argument("--out", default="runs/bench", metavar="DIR", help="output folder (default runs/bench)")
    p = command(bsub, "loop", "bench loop", _bench_loop,
                "Time the 1 kHz control cycle (MuJoCo state, the native cycle, the log record, MuJoCo's substeps) "
                "in closed loop over the first seconds of the dance, real WB-MPC solutions applied.")
    _add_choreo_args(p)
    p.add_argument("--seconds", type=float, default=2.0, metavar="S", help="seconds of the dance (default 2)")
    p = command(bsub, "peers", "bench peers", _bench_peers,
                "hmpc's C DDP against Crocoddyl's SolverDDP and SolverFDDP (the optional extra peers) on problems "
                "both state: Crocoddyl's unicycle (N = 20, 100, 1000) and a dense LQ of the WB-MPC's size (nx 76, "
                "nu 44, N 10); medians and maxima over the repeats, the same optimum checked, the ratios, and the "
                "dense LQ against its flop bound at numpy's GEMM rate.")
    p.add_argument("--repeat", type=int, default=20, metavar="N",
                   help="timed solves per problem and solver (default 20; a tenth, at least 3, for N = 1000)")
    p = command(bsub, "reference", "bench reference", _bench_reference,
                "Time sampling the reference motion of a choreography at 1 kHz (interpolation, leg IK and joint "
                "rates, then the centroidal references), warm; median and max of --repeat runs.")
    _add_choreo_args(p)
    p.add_argument("--repeat", type=int, default=5, metavar="N", help="timed runs (default 5)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with stop.on_signals():  # Ctrl-C and SIGTERM: a dance stops and keeps its log
            info, text = args.func(args)
    except InputError as exc:
        print(f"hmpc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hmpc: interrupted", file=sys.stderr)
        return stop.exit_code()
    except Exception as exc:  # an internal failure: one line, the traceback on request
        if os.environ.get("HMPC_DEBUG"):
            traceback.print_exc()
        print(f"hmpc: internal error: {type(exc).__name__}: {exc} (set HMPC_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return 1
    print(json.dumps(info, indent=2, default=_jsonable) if args.json else text)
    if info.get("interrupted"):
        return stop.exit_code()
    return 1 if info.get("passed") is False else 0


def _jsonable(obj):
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


if __name__ == "__main__":
    sys.exit(main())
