"""`hmpc study FILE.yaml`: batch studies of dances on Ray (DESIGN §11, docs/studies.md).

A study file lists choreographies, robots, perturbation scenarios, weight profiles and seeds; the runs are
their product (or a seeded random sample of it). Every run is one Ray task in a fresh worker process
(`max_calls=1`) that dances in simulation mode, without figures, and returns one row: every input and every
figure. Rows go to OUT/table.csv as they finish (appended and flushed, so a stop from outside or a killed
worker keeps every finished row); when the study ends, or is stopped, the table is rewritten in the study's
run order. A run has a stable id, a hash of its inputs (choreography and robot as written, the scenario's
fields, the weight values, the seed, the duration): rerunning a study into the same OUT skips the runs whose
rows are there (resume).

Reliability: a run that raises is a row with `status` "error" and its error text; a worker that dies (killed,
out of memory, a crash in native code) is retried once by Ray (`max_retries=1`) and, if it dies again, is a
row with `status` "crashed". A stop (Ctrl-C, SIGTERM: `hmpc.stop`) cancels the runs not finished, keeps the
rows and ends the study with `interrupted`. Dances in simulation mode are reproducible bit for bit, so the
same study file gives the same table, except the columns of `WALL_COLUMNS` (wall-clock timings and where a
run ran), which come last.

Ray is imported only here, when a study runs: `import hmpc` does not pay for it.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from hmpc import stop
from hmpc.choreography.files import read_yaml
from hmpc.errors import InputError
from hmpc.loop.perturb import Scenario, body_names, load_scenario, parse_scenario

TOP_KEYS = ("choreographies", "robots", "scenarios", "scenario_grid", "weights", "seeds", "duration", "sample",
            "sample_seed", "out", "logs")
TABLE_NAME = "table.csv"
CHOREO_SUFFIXES = (".yaml", ".yml", ".pseq")
ROBOT_SUFFIXES = (".xml", ".yaml", ".yml")
INPUT_COLUMNS = ("run_id", "index", "choreography", "robot", "weights", "scenario", "seed", "duration",
                 "push_impulse", "push_direction", "mass_scale")
FIGURE_COLUMNS = ("status", "error", "fell", "fall_time", "push_time", "sim_time", "com_rms_err", "com_rms_err_cd",
                  "base_rot_rms_err", "com_peak_dev", "zmp_margin_min", "recovery_s", "recovery_s_max",
                  "zmp_in_support", "L_peak_reference", "L_peak_cd", "L_peak_wb", "L_peak_measured", "n_cd_solves",
                  "n_wb_solves", "solve_failures", "torque_saturation_share")
# measured on the wall clock (deadline misses: WB-MPC solves over their deadline in wall time, which a simulation-mode
# dance counts without waiting for them), or where the run ran: not reproducible, left out of a comparison of tables
WALL_COLUMNS = ("deadline_misses", "cd_mean_ms", "cd_max_ms", "wb_mean_ms", "wb_max_ms", "wall_time", "startup_s",
                "task_s", "node")
FAILED = ("error", "crashed")  # the statuses of failed rows


# ---- the study file ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One run of a study: a dance of `choreography` by `robot` (as the study file names them; `choreography_spec`
    and `robot_spec` as loaded) under `scenario` with the weight profile `weights` ({"cd": {...}, "wb": {...}},
    empty: the defaults; `weights_label` names it) for `duration` s (None: to the end)."""

    index: int
    choreography: str
    robot: str
    scenario_label: str
    scenario: Scenario
    weights_label: str = "default"
    weights: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    duration: float | None = None
    choreography_spec: str | None = None
    robot_spec: str | None = None

    @property
    def scenario_fields(self) -> dict[str, Any]:
        """The scenario's fields flattened in the scenario file's keys (push.0.impulse, model_error.mass_scale, ...)
        without its seed; absent perturbations have no key."""
        return scenario_fields(self.scenario)

    @property
    def id(self) -> str:
        """A stable id: the first 12 hex digits of the SHA-256 of the run's inputs (not of its index or labels)."""
        key = {"choreography": self.choreography, "robot": self.robot, "scenario": self.scenario_fields,
               "seed": self.scenario.seed, "weights": {k: dict(v) for k, v in self.weights.items() if v},
               "duration": self.duration}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]

    def inputs(self) -> dict[str, Any]:
        """The row's input columns: `INPUT_COLUMNS` and the scenario's fields."""
        push = max(self.scenario.pushes, key=lambda p: p.impulse, default=None)
        me = self.scenario.model_error
        return {"run_id": self.id, "index": self.index, "choreography": self.choreography, "robot": self.robot,
                "weights": self.weights_label, "scenario": self.scenario_label, "seed": self.scenario.seed,
                "duration": self.duration, "push_impulse": 0.0 if push is None else push.impulse,
                "push_direction": None if push is None else "random" if push.direction is None else push.direction,
                "mass_scale": 1.0 if me is None else me.mass_scale} | self.scenario_fields


@dataclass(frozen=True)
class Study:
    """The runs of a study file (`path`), its default output folder `out` (None: runs/<file stem>) and whether each
    run keeps its log and summary (`logs`: OUT/runs/RUN_ID/)."""

    runs: tuple[Run, ...]
    path: Path | None = None
    out: Path | None = None
    logs: bool = False

    @property
    def columns(self) -> list[str]:
        """The table's columns: inputs (the scenario fields of every run, in order of appearance), figures, wall."""
        scenario_cols: dict[str, None] = {}
        for run in self.runs:
            scenario_cols |= dict.fromkeys(run.scenario_fields)
        return [*INPUT_COLUMNS, *scenario_cols, *FIGURE_COLUMNS, *WALL_COLUMNS]


def scenario_fields(scenario: Scenario) -> dict[str, Any]:
    """A Scenario's perturbations as flat columns in the scenario file's keys; a random push time or direction is
    "random"."""
    out: dict[str, Any] = {}
    for f in fields(scenario):
        if f.name != "seed":
            _flatten(getattr(scenario, f.name), "push" if f.name == "pushes" else f.name, out)
    for i, push in enumerate(scenario.pushes):
        for name in ("time", "direction"):
            if getattr(push, name) is None:
                out[f"push.{i}.{name}"] = "random"
    return out


def _flatten(value: Any, key: str, out: dict[str, Any]) -> None:
    if value is None or value == ():
        return
    if is_dataclass(value):
        for f in fields(value):
            _flatten(getattr(value, f.name), f"{key}.{f.name}", out)
    elif isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(v, f"{key}.{k}", out)
    elif isinstance(value, tuple) and value and is_dataclass(value[0]):
        for i, v in enumerate(value):
            _flatten(v, f"{key}.{i}", out)
    elif isinstance(value, tuple):
        out[key] = json.dumps([float(v) for v in value])
    else:
        out[key] = value


class StudyReader:
    """Reads the keys of a study (or tune) file: every problem an InputError naming the file and the key;
    relative paths are relative to the file's folder."""

    def __init__(self, path: Path | None):
        self.path = path
        self.base = path.parent if path is not None else Path.cwd()

    def fail(self, key: str, problem: str) -> InputError:
        return InputError(self.path, f"{key}: {problem}")

    def mapping(self, data: Any, allowed: Sequence[str], key: str = "") -> Mapping:
        if not isinstance(data, Mapping):
            raise InputError(self.path, f"{key + ': ' if key else ''}expected a mapping with keys {', '.join(allowed)}")
        unknown = [str(k) for k in data if k not in allowed]
        if unknown:
            raise self.fail(f"{key}.{unknown[0]}" if key else unknown[0],
                            f"unknown key (expected {', '.join(allowed)})")
        return data

    def items(self, value: Any, key: str, default: list) -> list:
        """A list (a single value: a list of one); missing or null: `default`; empty: an error."""
        if value is None:
            return list(default)
        items = value if isinstance(value, list) else [value]
        if not items:
            raise self.fail(key, "an empty list (omit the key for the default)")
        return items

    def resolve(self, text: str) -> str:
        path = Path(text).expanduser()
        return str(path if path.is_absolute() else self.base / path)

    def choreographies(self, value: Any, key: str = "choreographies") -> list[tuple[str, str]]:
        """(as written, as loaded) of each choreography: a built-in name or a .yaml / .pseq path."""
        from hmpc.choreography.loading import builtin_choreographies

        out = []
        for i, item in enumerate(self.items(value, key, ["dance"])):
            k = f"{key}[{i}]"
            if not isinstance(item, str) or not item:
                raise self.fail(k, f"expected a built-in name or a .yaml / .pseq path, not {item!r}")
            if item.endswith(CHOREO_SUFFIXES) or "/" in item:
                spec = self.resolve(item)
                if not Path(spec).is_file():
                    raise self.fail(k, f"no such choreography file {spec}")
            elif item not in builtin_choreographies():
                raise self.fail(k, f"unknown choreography {item!r} (built-in: {', '.join(builtin_choreographies())})")
            else:
                spec = item
            out.append((item, spec))
        return out

    def robots(self, value: Any) -> list[tuple[str, str]]:
        """(as written, as loaded) of each robot: a registered name, an MJCF or a metadata path."""
        from hmpc.robot.model import DEFAULT_ROBOT

        out = []
        for i, item in enumerate(self.items(value, "robots", [DEFAULT_ROBOT])):
            if not isinstance(item, str) or not item:
                raise self.fail(f"robots[{i}]", f"expected a robot name or path, not {item!r}")
            spec = self.resolve(item) if item.endswith(ROBOT_SUFFIXES) or "/" in item else item
            if spec != item and not Path(spec).is_file():
                raise self.fail(f"robots[{i}]", f"no such robot file {spec}")
            out.append((item, spec))
        return out

    def scenarios(self, value: Any, grid: Any, key: str = "scenarios") -> list[tuple[str, Scenario]]:
        """(label, Scenario) of each scenario (an inline mapping, a scenario file path or null: none) and of each
        combination of `scenario_grid`."""
        items = [] if value is None and grid is not None else self.items(value, key, [None])
        out = []
        for i, item in enumerate(items):
            k = f"{key}[{i}]"
            if isinstance(item, str):
                out.append((item, load_scenario(self.resolve(item))))  # its errors name the scenario file
            elif item is None or isinstance(item, Mapping):
                out.append(("none" if not item else k, self.scenario(item, k)))
            else:
                raise self.fail(k, f"expected a scenario mapping or a scenario file path, not {item!r}")
        for g, one in enumerate(self.items(grid, "scenario_grid", []) if grid is not None else []):
            out += self.grid(one, f"scenario_grid[{g}]" if isinstance(grid, list) else "scenario_grid")
        return out

    def scenario(self, data: Any, key: str) -> Scenario:
        try:
            return parse_scenario(data, None)
        except InputError as exc:
            raise self.fail(f"{key}.{exc.problem.split(':', 1)[0]}",
                            exc.problem.split(":", 1)[1].strip() if ":" in exc.problem else exc.problem) from None

    def grid(self, data: Any, key: str) -> list[tuple[str, Scenario]]:
        """The scenarios of a grid {dotted scenario key: [values]} (push.impulse: [5, 10], ...), their product."""
        if not isinstance(data, Mapping) or not data:
            raise self.fail(key, "expected a mapping {scenario key: [values]}, e.g. {push.impulse: [5, 10]}")
        axes = []
        for name, values in data.items():
            values = values if isinstance(values, list) else [values]
            if not values:
                raise self.fail(f"{key}.{name}", "an empty list of values")
            axes.append([(str(name), v) for v in values])
        out = []
        for j, combo in enumerate(product(*axes)):
            mapping: dict = {}
            for name, v in combo:
                node = mapping
                *parents, leaf = name.split(".")
                for p in parents:
                    node = node.setdefault(p, {})
                    if not isinstance(node, dict):
                        raise self.fail(f"{key}.{name}", "a key below a value")
                node[leaf] = v
            out.append((f"{key}[{j}]", self.scenario(mapping, key)))
        return out

    def weights(self, value: Any) -> list[tuple[str, dict]]:
        """(label, profile) of each weight profile path; null: the defaults."""
        from hmpc.mpc.weights import load_weight_profile

        out = []
        for i, item in enumerate(self.items(value, "weights", [None])):
            if item is None:
                out.append(("default", {}))
            elif isinstance(item, str):
                out.append((item, load_weight_profile(self.resolve(item))))  # its errors name the profile
            else:
                raise self.fail(f"weights[{i}]", f"expected a weight profile path or null, not {item!r}")
        return out

    def integer(self, value: Any, key: str, low: int = 0) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise self.fail(key, f"expected an integer >= {low}, not {value!r}")
        return int(value)

    def seeds(self, value: Any) -> list[int | None]:
        """A count n (seeds 0 .. n-1) or a list; missing: each scenario's own seed."""
        if value is None:
            return [None]
        if isinstance(value, int) and not isinstance(value, bool):
            return list(range(self.integer(value, "seeds", 1)))
        seeds = [self.integer(s, f"seeds[{i}]") for i, s in enumerate(self.items(value, "seeds", []))]
        if len(set(seeds)) != len(seeds):
            raise self.fail("seeds", "a seed repeats")
        return seeds

    def duration(self, value: Any, key: str = "duration") -> float | None:
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise self.fail(key, f"expected a positive number of seconds, not {value!r}")
        return float(value)

    def flag(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, not {value!r}")
        return value


def runs_of(choreographies: Sequence[tuple[str, str]], robots: Sequence[tuple[str, str]],
            scenarios: Sequence[tuple[str, Scenario]], weights: Sequence[tuple[str, Mapping]],
            seeds: Sequence[int | None], duration: float | None, where: Path | None = None) -> list[Run]:
    """The product of the lists, in this order (choreography slowest, seed fastest), indexed from 0; InputError
    naming `where` if two runs have the same inputs."""
    runs, seen = [], {}
    for (c, c_spec), (r, r_spec), (s_label, s), (w_label, w), seed in product(choreographies, robots, scenarios,
                                                                                 weights, seeds):
        scenario = s if seed is None else replace(s, seed=seed)
        run = Run(len(runs), c, r, s_label, scenario, w_label, w, duration, c_spec, r_spec)
        if run.id in seen:
            raise InputError(where, f"runs {seen[run.id]} and {run.index} have the same inputs "
                                    f"({c}, {r}, {s_label}, {w_label}, seed {scenario.seed})")
        seen[run.id] = run.index
        runs.append(run)
    return runs


def parse_study(data: Any, path: Path | None = None) -> Study:
    """A Study from a study file's mapping (docs/studies.md); InputError naming the file and the key."""
    rd = StudyReader(path)
    data = rd.mapping(data, TOP_KEYS)
    runs = runs_of(rd.choreographies(data.get("choreographies")), rd.robots(data.get("robots")),
                   rd.scenarios(data.get("scenarios"), data.get("scenario_grid")), rd.weights(data.get("weights")),
                   rd.seeds(data.get("seeds")), rd.duration(data.get("duration")), path)
    if data.get("sample") is not None:
        k = rd.integer(data["sample"], "sample", 1)
        seed = rd.integer(data.get("sample_seed", 0), "sample_seed")
        if k < len(runs):
            keep = np.sort(np.random.default_rng(seed).choice(len(runs), size=k, replace=False))
            runs = [replace(runs[int(i)], index=j) for j, i in enumerate(keep)]
    elif "sample_seed" in data:
        raise rd.fail("sample_seed", "without `sample`")
    out = data.get("out")
    if out is not None and (not isinstance(out, str) or not out):
        raise rd.fail("out", f"expected a folder path, not {out!r}")
    return Study(tuple(runs), path, None if out is None else Path(rd.resolve(out)),
                 rd.flag(data.get("logs", False), "logs"))


def load_study(path: str | Path) -> Study:
    """The Study of a study file (YAML, docs/studies.md); InputError naming the file and the key."""
    path = Path(path)
    return parse_study(read_yaml(path, "study"), path)


def check_runs(runs: Sequence[Run], where: Path | None) -> None:
    """Load every robot and choreography of `runs` once and check the bodies their scenarios name: a problem is an
    InputError naming `where` and the input, before any run starts."""
    from hmpc import choreography
    from hmpc.robot.model import Robot

    robots = {}
    for run in runs:
        try:
            if run.robot not in robots:
                robots[run.robot] = (Robot.load(run.robot_spec or run.robot), set())
            robot, choreos = robots[run.robot]
            if run.choreography not in choreos:
                choreography.load(run.choreography_spec or run.choreography, robot)
                choreos.add(run.choreography)
        except InputError as exc:
            raise InputError(where, f"{run.choreography} on {run.robot}: {exc}") from None
        bodies = {robot.mj_model.body(i).name for i in range(robot.mj_model.nbody)}
        unknown = body_names(run.scenario) - bodies
        if unknown:
            raise InputError(where, f"scenario {run.scenario_label}: {sorted(unknown)[0]!r} is not a body of "
                                    f"{run.robot}")


# ---- one run ---------------------------------------------------------------------------------------------


def run_dance(run: Run, log_dir: str | None = None) -> dict[str, Any]:
    """Dance one run in simulation mode, without figures (its log and summary into `log_dir` if given), and return
    its figure and wall columns (`figures_of`)."""
    from hmpc import choreography
    from hmpc.loop.dance import dance
    from hmpc.loop.hybrid import HybridOptions
    from hmpc.mpc.weights import with_weights
    from hmpc.robot.model import Robot

    robot = Robot.load(run.robot_spec or run.robot)
    choreo = choreography.load(run.choreography_spec or run.choreography, robot)
    options = with_weights(HybridOptions(), run.weights) if run.weights else HybridOptions()
    result = dance(robot, choreo, None if log_dir is None else Path(log_dir), duration=run.duration,
                   options=options, progress=False, mode="sim", scenario=run.scenario)
    return figures_of(result.summary)


def figures_of(summary: Mapping[str, Any]) -> dict[str, Any]:
    """A dance summary's figure and wall columns (`FIGURE_COLUMNS`, `WALL_COLUMNS`), "interrupted" if it was."""
    r = summary.get("robustness") or {}
    recovery = list(r.get("recovery_s") or [])
    pushes = (summary.get("perturbations") or {}).get("push") or []
    largest = max(pushes, key=lambda p: p["impulse"]) if pushes else {}
    peak = summary.get("L_peak") or {}
    timing = summary.get("timing") or {}
    return {
        "status": "ok", "error": "", "fell": bool(summary["fell"]), "fall_time": summary.get("fall_time"),
        "push_time": largest.get("time"), "push_direction": largest.get("direction"),
        "sim_time": summary["sim_time"], "com_rms_err": summary.get("com_rms_err"),
        "com_rms_err_cd": summary.get("com_rms_err_cd"), "base_rot_rms_err": summary.get("base_rot_rms_err"),
        "com_peak_dev": r.get("com_peak_dev"),
        "zmp_margin_min": r.get("zmp_margin_min"), "recovery_s": json.dumps(recovery),
        "recovery_s_max": None if not recovery or None in recovery else max(recovery),
        "zmp_in_support": summary.get("zmp_in_support"),
        **{f"L_peak_{k}": peak.get(k) for k in ("reference", "cd", "wb", "measured")},
        **{k: summary.get(k) for k in ("n_cd_solves", "n_wb_solves", "solve_failures", "torque_saturation_share",
                                       "deadline_misses")},
        **{f"{mpc}_{stat}_ms": (timing.get(mpc) or {}).get(f"{stat}_ms") for mpc in ("cd", "wb")
           for stat in ("mean", "max")},
        "wall_time": summary.get("wall_time"), "startup_s": summary.get("startup_s"),
        "interrupted": bool(summary.get("interrupted")),
    }


Runner = Callable[[Run, "str | None"], dict]


def _task(runner: Runner, run: Run, log_dir: str | None) -> dict[str, Any]:
    """The body of a run's Ray task: `runner`'s columns, or an "error" row with the exception's text."""
    t0 = time.perf_counter()
    try:
        row = dict(runner(run, log_dir))
    except Exception as exc:  # a run that raises is a row, not a lost study
        row = {"status": "error", "error": _one_line(f"{type(exc).__name__}: {exc}")}
    return row | {"task_s": time.perf_counter() - t0, "node": socket.gethostname()}


def _one_line(text: str, limit: int = 500) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


# ---- the table ---------------------------------------------------------------------------------------------


class RunTable:
    """OUT/table.csv: a header, then one row a finished run, appended and flushed as runs finish; `rewrite` puts
    the rows in run order. Cells: numbers as Python writes them (floats round-trip), True/False, empty for none,
    lists as JSON."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path, self.columns = path, list(columns)
        self.rows: dict[str, dict[str, str]] = {}  # by run id, as the cells are written

    def load(self) -> dict[str, dict[str, str]]:
        """The rows already in the file (a torn last line of a killed study skipped). A table of other columns (the
        study has grown new scenario fields since) takes this study's columns, then its own others, and is
        rewritten so at once; InputError if it is no study table."""
        if not self.path.is_file():
            return {}
        with self.path.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                return {}
            if header[:1] != ["run_id"]:
                raise InputError(self.path, "not a study table (no run_id column first): give another --out")
            for cells in reader:
                if len(cells) == len(header) and cells[0]:
                    self.rows[cells[0]] = dict(zip(header, cells))
        if header != self.columns:
            self.columns += [c for c in header if c not in self.columns]
            self.rows = {rid: {c: row.get(c, "") for c in self.columns} for rid, row in self.rows.items()}
            self.rewrite(list(self.rows))
        return self.rows

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row now (the header first if the file is new) and flush it to the file."""
        cells = {c: _cell(row.get(c)) for c in self.columns}
        new = not self.path.is_file() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(self.columns)
            w.writerow([cells[c] for c in self.columns])
            f.flush()
            os.fsync(f.fileno())
        self.rows[cells["run_id"]] = cells

    def rewrite(self, order: Sequence[str]) -> None:
        """Rewrite the file with its rows in `order` (run ids), rows of other ids after them; atomic."""
        rank = {rid: i for i, rid in enumerate(order)}
        rows = sorted(self.rows.values(), key=lambda r: rank.get(r["run_id"], len(rank)))
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            w.writerows([r[c] for c in self.columns] for r in rows)
        os.replace(tmp, self.path)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, np.generic):  # numpy's scalars print as np.float64(...)
        value = value.item()
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


TEXT_COLUMNS = ("run_id", "choreography", "robot", "weights", "scenario", "status", "error", "node")


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a study table with typed cells: numbers, True/False, None for empty cells, text otherwise (and
    always in `TEXT_COLUMNS`: a run id may be all digits)."""
    with Path(path).open(newline="") as f:
        return [{k: v if k in TEXT_COLUMNS else _typed(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _typed(text: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


# ---- Ray ---------------------------------------------------------------------------------------------------


class RaySession:
    """Ray, started on first use (`get`) and shut down by `close` (or the end of a `with` block): a local Ray with
    `num_cpus` workers (default one a core) or the cluster at `address`; quiet, without the dashboard. An already
    initialized Ray is used as it is and left running. Ray's driver installs its own SIGTERM handler: the one before
    it comes back at once (so `hmpc.stop` keeps the signal)."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        self.address, self.num_cpus = address, num_cpus
        self.ray: Any = None
        self.owned = False

    def get(self):
        """The ray module, initialized."""
        if self.ray is not None:
            return self.ray
        ray = require("ray")

        if not ray.is_initialized():
            _check_reachable(self.address)
            main = threading.current_thread() is threading.main_thread()
            term = signal.getsignal(signal.SIGTERM) if main else None
            kw = {"include_dashboard": False, "logging_level": logging.ERROR, "log_to_driver": False}
            try:
                if self.address:
                    ray.init(address=self.address, **kw)
                else:
                    ray.init(num_cpus=self.num_cpus or os.cpu_count(), **kw)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                if not self.address:
                    raise
                raise InputError(None, f"--address {self.address}: cannot join the Ray cluster: "
                                       f"{_one_line(exc, 200)}") from None
            finally:
                if main and term is not None:
                    signal.signal(signal.SIGTERM, term)
            self.owned = True
        self.ray = ray
        return ray

    def close(self) -> None:
        if self.owned:
            self.ray.shutdown()
        self.ray, self.owned = None, False

    def __enter__(self) -> RaySession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _fetch(ray, ref) -> dict[str, Any]:
    """The row of a finished task: its columns, or a failed row for a dead worker or a task that raised."""
    from ray import exceptions as rex

    try:
        return ray.get(ref)
    except (rex.WorkerCrashedError, rex.OutOfMemoryError, rex.NodeDiedError, rex.LocalRayletDiedError) as exc:
        return {"status": "crashed", "error": _one_line(f"{type(exc).__name__}: the worker died (retried once): {exc}")}
    except rex.RayTaskError as exc:
        cause = exc.cause if getattr(exc, "cause", None) is not None else exc
        return {"status": "error", "error": _one_line(f"{type(cause).__name__}: {cause}")}
    except rex.RayError as exc:
        return {"status": "error", "error": _one_line(f"{type(exc).__name__}: {exc}")}


class _Progress:
    """The study's progress on stderr: done/total, failures, running, ETA; a line redrawn in place on a terminal,
    a line a finished run elsewhere."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool):
        self.total, self.done, self.failed, self.enabled = total, done, failed, enabled
        self.start, self.new = time.perf_counter(), 0
        self.tty = sys.stderr.isatty()

    def update(self, row: Mapping[str, Any] | None, running: int) -> None:
        if row is not None:
            self.done, self.new = self.done + 1, self.new + 1
            self.failed += row.get("status") in FAILED
        if not self.enabled or (row is None and not self.tty):
            return
        left = self.total - self.done
        eta = "?" if not self.new else _duration((time.perf_counter() - self.start) / self.new * left)
        line = f"  study: {self.done}/{self.total} runs done, {self.failed} failed, {running} to go, ETA {eta}"
        print(f"\r{line}\033[K" if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def _duration(s: float) -> str:
    return f"{s / 3600:.1f} h" if s >= 3600 else f"{int(s // 60)} min {int(s % 60):02d} s" if s >= 60 else f"{s:.0f} s"


def _check_reachable(address: str | None, timeout: float = 3.0) -> None:
    """An InputError at once if `address` (HOST:PORT) does not accept a connection (Ray itself would wait minutes);
    None, `auto` and other schemes are left to Ray."""
    if not address or address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(None, f"--address {address}: expected HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise InputError(None, f"--address {address}: no Ray cluster answers there ({exc.strerror or exc})") from None


def require(module: str):
    """Import `module` of the `study` extra (ray, optuna); InputError saying how to install it where it is missing."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(None, f"studies need {module}, which is not installed: pip install 'hmpc[study]' (in the "
                               "repository: pip install -e '.[study]')") from None


# ---- the engine --------------------------------------------------------------------------------------------


def run_study(study: Study, out: Path, address: str | None = None, num_cpus: int | None = None,
              progress: bool = True, runner: Runner = run_dance, retry_failed: bool = False,
              draw: bool = True, session: RaySession | None = None) -> dict[str, Any]:
    """Run the study's runs not yet in OUT/table.csv (failed ones too with `retry_failed`) as Ray tasks (on
    `session`, else a local Ray with `num_cpus` workers or the cluster at `address`, started only if a run is to be
    done), `runner` dancing each (a test hook; it must be importable or pickled by value in the workers), then draw
    the figures (`hmpc.study.study_figures`).
    Returns the figures of DESIGN §11 (`runs`, `finished`, `failed`, `table`, `figures`) and `launched`,
    `resumed`, `interrupted`, `wall_s`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    table = RunTable(out / TABLE_NAME, study.columns)
    done = table.load()
    todo = [r for r in study.runs if r.id not in done or (retry_failed and done[r.id]["status"] in FAILED)]
    resumed = len(study.runs) - len(todo)
    ids = [r.id for r in study.runs]
    interrupted = False
    if todo:
        check_runs(todo, study.path)
        kept = [i for i in ids if i in done and i not in {r.id for r in todo}]
        bar = _Progress(len(ids), len(kept), sum(done[i]["status"] in FAILED for i in kept), progress)
        own = session is None
        session = session or RaySession(address, num_cpus)
        try:
            interrupted = _launch(todo, table, out if study.logs else None, session.get(), runner, bar)
        finally:
            table.rewrite(ids)
            if own:
                session.close()
    elif done and list(done) != [i for i in ids if i in done]:
        table.rewrite(ids)
    rows = [table.rows[i] for i in ids if i in table.rows]
    figures = []
    if draw and rows:
        from hmpc.study.study_figures import draw_study

        figures = draw_study(read_table(table.path), out)
    result = {"runs": len(study.runs), "finished": len(rows),
              "failed": sum(r["status"] in FAILED for r in rows), "table": str(table.path),
              "figures": [str(p) for p in figures], "launched": len(todo), "resumed": resumed,
              "interrupted": interrupted, "wall_s": time.perf_counter() - wall0, "out": str(out)}
    (out / "study.json").write_text(json.dumps(result | {"study": str(study.path) if study.path else None}, indent=2))
    return result


def _launch(todo: Sequence[Run], table: RunTable, logs: Path | None, ray, runner: Runner, bar: _Progress) -> bool:
    """Run `todo` on Ray, appending each row as it finishes; True if a stop (Ctrl-C, SIGTERM) ended it early, the
    runs not finished cancelled. A run that comes back interrupted (its worker got the Ctrl-C too) is no row: it is
    not finished."""
    task = ray.remote(num_cpus=1, max_calls=1, max_retries=1, retry_exceptions=False)(_task)
    pending = {task.remote(runner, run, None if logs is None else str(logs / "runs" / run.id)): run for run in todo}
    try:
        with stop.polling():  # a signal only requests the stop; taken between two waits
            while pending:
                stop.raise_if_requested()
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
                for ref in ready:
                    run = pending.pop(ref)
                    row = _fetch(ray, ref)
                    if row.pop("interrupted", False):
                        continue
                    row = run.inputs() | row
                    table.append(row)
                    bar.update(row, len(pending))
                if not ready:
                    bar.update(None, len(pending))
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        return True
    finally:
        bar.close()
    return False
