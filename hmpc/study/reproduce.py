"""`hmpc reproduce`: the paper's study on the built-in dance, rewritten into results/.

What it runs, in order, and where it writes (all under OUT, default results/):

* each part of the built-in dance (part1 ≈ the paper's Part 1, part2 ≈ Part 2) danced in
  simulation mode: OUT/<part>/ gets summary.json, log.npz, the figures (Fig. 8: footsteps,
  CoM and ZMP; Fig. 9: angular momentum; joint tracking; solve times) and timing.md / .csv
  (Table II), and a strip of stills (Fig. 1) when `strip` is set;
* the solver comparison (`hmpc bench solvers`): OUT/bench/solvers.{json,md,png};
* the MPC timing along the dance (`hmpc bench mpc`): OUT/bench/mpc.json;
* with `robots` (``--robots``): every robot and sequence danced, one table (`hmpc.study.robots_table`:
  OUT/robots/, and a section of OUT/README.md);
* with `robustness` (``--robustness``): the robustness grid `ROBUSTNESS_STUDY` (hmpc/study/robustness.yaml: 411
  whole dances under pushes, model error, noise, latency and failed solves) as an `hmpc study` on Ray into
  OUT/robustness/ (table.csv, the figures), and a section of OUT/README.md; a rerun skips the finished runs, so
  an interrupted grid resumes;
* OUT/README.md: the machine, the command, and our figures beside the paper's.

`seconds` limits every dance and the MPC timing (for a quick look; the committed results
use the whole parts). Nothing from ../shared/reference is read or written.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from hmpc import choreography
from hmpc.fmt import number
from hmpc.loop.dance import dance
from hmpc.robot.model import Robot
from hmpc.study import bench
from hmpc.study.report import draw_run, timing_table

PARTS = ("part1", "part2")
ROBUSTNESS_STUDY = Path(__file__).with_name("robustness.yaml")
# the paper's figures (Table II; §V: the dance is completed without a fall)
PAPER_TABLE_II = {"cd": {"mean_ms": 12.0, "max_ms": 14.0, "iterations": 20},
                  "wb": {"mean_ms": 14.0, "max_ms": 16.0, "iterations": 2}}


@dataclass(frozen=True)
class ReproduceOptions:
    parts: tuple[str, ...] = PARTS
    seconds: float | None = None  # per dance and for the MPC timing (None: all)
    instances: int = 5  # per problem in the solver comparison
    problems: tuple[str, ...] = ("cd", "wb")  # the solver comparison's problems (bench.bench_solvers)
    strip: bool = True  # a strip of stills per part (needs offscreen rendering)
    video: bool = False  # an MP4 per part
    robots: bool = False  # the table of every robot and sequence (hmpc.study.robots_table)
    robustness: bool = False  # the robustness grid (`robustness_study`) into OUT/robustness
    robustness_study: Path = ROBUSTNESS_STUDY


def reproduce(out: Path, options: ReproduceOptions | None = None, robot: Robot | None = None,
              progress: bool = True) -> dict:
    """Run the study of the module docstring into `out`; returns what README.md reports."""
    opt = options or ReproduceOptions()
    robot = robot or Robot.load(None)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    runs = {}
    for part in opt.parts:
        choreo = choreography.load(part, robot)
        _say(progress, f"dancing {part} ({choreo.duration:.1f} s of choreography)")
        result = dance(robot, choreo, out / part, duration=opt.seconds, progress=progress)
        draw_run(out / part, robot=robot.meta.path or robot.name)
        media = _media(out / part, robot, opt)
        log_rows = timing_table(dict(_load(result.log_path)))
        runs[part] = {"summary": result.summary, "timing": log_rows, **media}
    dance_choreo = choreography.load(None, robot)
    _say(progress, "comparing the solvers")
    solvers = bench.bench_solvers(robot, dance_choreo, problems=opt.problems, instances=opt.instances,
                                  out=out / "bench")
    _say(progress, "timing the MPCs along the dance")
    mpc = bench.bench_mpc(robot, dance_choreo, seconds=opt.seconds, out=out / "bench")
    table = None
    if opt.robots:
        from hmpc.study.robots_table import robots_table

        _say(progress, "dancing every robot and sequence")
        table = robots_table(out / "robots", progress, opt.seconds)
    grid = reproduce_robustness(out / "robustness", opt.robustness_study, progress) if opt.robustness else None
    study = {"command": _command(), "machine": bench.machine_info(), "wall_s": time.perf_counter() - wall0,
             "runs": runs, "solvers": solvers["rows"], "solvers_agree": solvers["passed"], "mpc": _mpc_figures(mpc),
             "robots": table, "robustness": grid}
    (out / "study.json").write_text(json.dumps(study, indent=2, default=str))
    (out / "README.md").write_text(readme(study))
    return study


def reproduce_robustness(out: Path, study_file: Path = ROBUSTNESS_STUDY, progress: bool = True) -> dict:
    """The robustness grid of `study_file` as an `hmpc study` into `out` (the runs not yet in its table); its
    result (`run_study`) and the rows of its table."""
    from hmpc.study.study import load_study, read_table, run_study

    study = load_study(study_file)
    _say(progress, f"the robustness grid: {len(study.runs)} runs into {out} (a rerun skips the finished ones)")
    result = run_study(study, out, progress=progress)
    return {"study": str(study_file), "result": result, "rows": read_table(result["table"])}


def robustness_markdown(grid: dict) -> str:
    """The README section's tables of a robustness grid (`reproduce_robustness`): the pushes survived per impulse
    and direction (of the push times), then every run without a push: fell or not, CoM RMS."""
    rows = [r for r in grid["rows"] if r["status"] == "ok"]
    res = grid["result"]
    lines = [f"{res['finished']} of {res['runs']} runs finished ({res['failed']} failed to run), from "
             f"`{Path(grid['study']).name}`; figures: " + ", ".join(f"`robustness/{Path(f).name}`"
                                                                  for f in res["figures"]), ""]
    pushed = [r for r in rows if r.get("push_impulse")]
    if pushed:
        impulses = sorted({r["push_impulse"] for r in pushed})
        directions = sorted({r["push_direction"] for r in pushed})
        lines += ["Pushes survived, of the push times (impulse [N s] down, direction [deg] across; 90: to the left):",
                  "", "| impulse | " + " | ".join(f"{d:g}" for d in directions) + " |",
                  "|---|" + "---|" * len(directions)]
        for j in impulses:
            cells = []
            for d in directions:
                these = [r for r in pushed if r["push_impulse"] == j and r["push_direction"] == d]
                cells.append(f"{sum(not r['fell'] for r in these)}/{len(these)}" if these else "")
            lines.append(f"| {j:g} | " + " | ".join(cells) + " |")
        lines.append("")
    others = [r for r in rows if not r.get("push_impulse")]
    if others:
        lines += ["| scenario | danced | CoM RMS [m] |", "|---|---|---|"]
        for r in others:
            danced = f"fell at {r['fall_time']:.1f} s" if r["fell"] else "to the end"
            lines.append(f"| {perturbation_text(r)} | {danced} | {number(r['com_rms_err'], 3)} |")
    return "\n".join(lines)


def perturbation_text(row: dict) -> str:
    """A study row's perturbations in words ("mass x 0.8", "+30 ms latency", ...), else its scenario label."""
    parts = []
    if row.get("noise.joint_angle") not in (None, ""):
        parts.append("sensor noise")
    if row.get("model_error.mass_scale") not in (None, ""):
        parts.append(f"mass x {float(row['model_error.mass_scale']):g}")
    if row.get("latency.extra_ms") not in (None, ""):
        parts.append(f"+{float(row['latency.extra_ms']):g} ms latency")
    if row.get("faults.wb_fail_fraction") not in (None, ""):
        parts.append(f"{100 * float(row['faults.wb_fail_fraction']):g} % failed WB-MPC solves")
    return ", ".join(parts) or str(row.get("scenario", ""))


def _say(enabled: bool, text: str) -> None:
    if enabled:
        print(f"hmpc reproduce: {text}", file=sys.stderr, flush=True)


def _load(path: Path):
    import numpy as np

    with np.load(path) as log:
        return {k: log[k] for k in log.files}


def _media(run: Path, robot: Robot, opt: ReproduceOptions) -> dict:
    if not (opt.strip or opt.video):
        return {}
    from hmpc.study.video import render_video

    if opt.video:
        video = render_video(run, robot)
        return {"video": str(video["video"]), "strip": str(video["strip"])}
    video = render_video(run, robot, out=run / ".strip_frames.mp4", fps=25, width=480, height=360, strip=8)
    Path(video["video"]).unlink(missing_ok=True)  # the strip is what is kept
    strip = run / "strip.png"
    Path(video["strip"]).replace(strip)
    return {"strip": str(strip)}


def _command() -> str:
    return "hmpc " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["reproduce"] \
        else "hmpc reproduce"


def _mpc_figures(mpc: dict) -> dict:
    return {"cd": mpc["cd"], "wb": mpc["wb"], "threads_speedup": mpc["threads_speedup"],
            "seconds": mpc["seconds"], "dominant": mpc["breakdown"]["summary"]}


def readme(study: dict) -> str:
    """results/README.md: what was run where, and our figures beside the paper's."""
    m = study["machine"]
    lines = [
        "# Reproduced study",
        "",
        "Made by `hmpc reproduce` (hmpc/study/reproduce.py); rerun it to rewrite this folder:",
        "",
        f"    {study['command']}",
        "",
        f"Machine: {m.get('cpu')}, {m.get('usable_cores')} usable cores, Python {m.get('python')}, "
        f"CasADi {m.get('casadi')}, NumPy {m.get('numpy')}; load average at the end "
        f"{', '.join(f'{x:.1f}' for x in m.get('load_average') or [])}. The study took "
        f"{study['wall_s'] / 60:.1f} min.",
        "",
        "## The dances (paper §V, Figs. 8 and 9)",
        "",
        "| part | danced | sim time [s] | real-time factor | CoM RMS [m] | ZMP in support | "
        "|L| peak ref / CD / WB / measured [kg m²/s] | CD peak / ref | WB peak < ref |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for part, run in study["runs"].items():
        s = run["summary"]
        peak = s["L_peak"]
        ref, cd, wb = peak["reference"], peak["cd"], peak["wb"]
        lines.append(
            f"| {part} | {'fell: ' + s['fall'] if s['fell'] else 'to the end'} | {s['sim_time']:.2f} | "
            f"{number(s['rtf'], 3)} | {number(s['com_rms_err'], 3)} | "
            f"{number(100 * (s['zmp_in_support'] or 0), 1)} % | "
            f"{number(ref, 1)} / {number(cd, 1)} / {number(wb, 1)} / {number(peak['measured'], 1)} | "
            f"{number(cd / ref if ref else None, 2)} (paper: attenuated) | {'yes' if ref and wb < ref else 'no'} |")
    lines += ["", "Figures per part: `<part>/footsteps.png`, `<part>/com_zmp.png` (Fig. 8), "
              "`<part>/angular_momentum.png` (Fig. 9), `<part>/joint_tracking.png`, `<part>/solve_times.png`, "
              "`<part>/strip.png` (Fig. 1). Each part's `log.npz` (every signal at 1 kHz, tens of MB) is written "
              "by the run but not committed; `hmpc plot results/<part>` redraws the figures from it after a rerun.",
              "",
              "## Computation time (paper Table II)", "",
              "In the closed loop (every solve of the runs above, problem building included for WB-MPC):", "",
              "| MPC | iterations | ours mean / max [ms] | paper mean / max [ms] |", "|---|---|---|---|"]
    for kind, label in (("cd", "CD-MPC"), ("wb", "WB-MPC")):
        paper = PAPER_TABLE_II[kind]
        rows = [r for run in study["runs"].values() for r in run["timing"] if r["mpc"].startswith(label[:2])]
        means = [r["mean_ms"] for r in rows if r["mean_ms"] is not None]
        maxes = [r["max_ms"] for r in rows if r["max_ms"] is not None]
        ours = f"{number(sum(means) / len(means) if means else None)} / {number(max(maxes) if maxes else None)}"
        lines.append(f"| {label} | {paper['iterations']} | {ours} | {paper['mean_ms']:.0f} / {paper['max_ms']:.0f} |")
    mpc = study["mpc"]
    if "cd" in mpc and "wb" in mpc:
        lines += ["", "Warm-started along the dance on an otherwise idle loop (`bench/mpc.json`):", "",
                  f"- CD-MPC: mean {number(mpc['cd'].get('mean_ms'))} ms, max {number(mpc['cd'].get('max_ms'))} ms",
                  f"- WB-MPC: mean {number(mpc['wb'].get('mean_ms'))} ms, max {number(mpc['wb'].get('max_ms'))} ms",
                  f"- two solves on two threads: {number(mpc.get('threads_speedup'), 2)}x faster than in turn",
                  f"- where the time goes: {mpc['dominant']}"]
    if study.get("robots"):
        from hmpc.study.robots_table import table_markdown

        lines += ["", "## Every robot and sequence", "",
                  "`hmpc reproduce --robots` (robots/README.md: the robots and how they are imported); simulation "
                  "mode, defaults:", "", table_markdown(study["robots"])]
    if study.get("robustness"):
        lines += ["", "## Robustness", "",
                  "`hmpc reproduce --robustness`: the whole built-in dance under the grid of "
                  "hmpc/study/robustness.yaml, each run an `hmpc study` task in simulation mode (docs/studies.md). ",
                  robustness_markdown(study["robustness"])]
    lines += ["", "## Solver comparison", "",
              "`bench/solvers.md` and `bench/solvers.png`: the same CD-MPC and WB-MPC instances solved to "
              "tolerance by our DDP (Python and C), Ipopt and FATROP; "
              f"{'they reach the same optimum' if study['solvers_agree'] else 'they DISAGREE (see the table)'}.", "",
              "| problem | solver | median / max [ms] | iterations | cost gap | max defect |",
              "|---|---|---|---|---|---|"]
    for r in study["solvers"]:
        lines.append(f"| {r['problem']} | {r['solver']} | {number(r['time_ms_median'])} / {number(r['time_ms_max'])} | "
                     f"{number(r['iterations_median'], 0)} | {r['cost_rel_gap']:.1e} | {r['max_defect']:.1e} |")
    lines.append("")
    return "\n".join(lines)
