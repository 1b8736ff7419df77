"""`hmpc tune FILE.yaml`: MPC weights searched by Optuna on the study engine (DESIGN §11, docs/studies.md).

A tune file has the study file's shape with a `train` and a `validation` set (each choreographies x scenarios,
robots, seeds and duration shared) and the weight `ranges` to search ({"wb.com_position": [low, high]}: a weight
of a CD-MPC (cd.) or WB-MPC (wb.) profile, docs/weights.md; log-uniform unless `log: false`). Optuna's TPE sampler
(seeded by `seed`) proposes weights; each trial dances the training runs with them through `run_study` (Ray, one
task a run) and is scored by `score`. The first trial is the starting profile (`weights`, default: the hand-tuned
defaults) clipped to the ranges, so the best is never worse than it on the training set. The best trial's weights
and the starting ones are then danced on the validation runs, which no trial saw, and both scores reported.

Writes OUT/best_weights.yaml (a profile for `hmpc dance --weights`), OUT/trials.csv (every trial's weights and
figures), OUT/tune.json, each trial's study under OUT/trials/NNN/ and the validation study under OUT/validation/;
the Optuna study is stored in OUT/optuna.db (SQLite), so a rerun into the same OUT resumes: finished trials are
kept (TPE's own random state is not stored, so a resumed search need not propose what an unbroken one would).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from hmpc.choreography.files import read_yaml
from hmpc.errors import InputError
from hmpc.study.study import (
    FAILED,
    RaySession,
    Run,
    Study,
    StudyReader,
    read_table,
    require,
    run_dance,
    run_study,
    runs_of,
)

TOP_KEYS = ("train", "validation", "robots", "seeds", "duration", "weights", "ranges", "trials", "seed", "out")
SET_KEYS = ("choreographies", "scenarios", "scenario_grid")
FALL_PENALTY = 100.0  # score per unit of fall rate: one fall in n runs costs 100 / n
COM_SCALE = 0.01  # m: a CoM RMS error of 1 cm costs 1
L_SCALE = 10.0  # kg m^2/s: a measured |L| peak of 10 kg m^2/s costs 1
ROT_SCALE = 0.05  # rad: a base rotation RMS error of 0.05 rad (2.9 degrees) costs 1
STUDY_NAME = "hmpc-tune"


@dataclass(frozen=True)
class Range:
    """A weight's search range: `mpc` ("cd" or "wb"), its `name`, bounds (> 0 when `log`), log-uniform or not."""

    mpc: str
    name: str
    low: float
    high: float
    log: bool = True

    @property
    def key(self) -> str:
        return f"{self.mpc}.{self.name}"


@dataclass(frozen=True)
class TuneSpec:
    """A tune file: training and validation runs (default weights), the ranges, the starting profile `base`,
    the number of trials and the sampler's seed."""

    train: tuple[Run, ...]
    validation: tuple[Run, ...]
    ranges: tuple[Range, ...]
    base: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    trials: int = 20
    seed: int = 0
    path: Path | None = None
    out: Path | None = None

    def fingerprint(self) -> str:
        """What a stored Optuna study must have been made with to be resumed: the ranges and the training runs."""
        key = {"ranges": [vars(r) for r in self.ranges], "train": [r.id for r in self.train],
               "base": {k: dict(v) for k, v in self.base.items()}}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def parse_tune(data: Any, path: Path | None = None) -> TuneSpec:
    """A TuneSpec from a tune file's mapping (docs/studies.md); InputError naming the file and the key."""
    rd = StudyReader(path)
    data = rd.mapping(data, TOP_KEYS)
    for key in ("train", "validation", "ranges"):
        if key not in data:
            raise rd.fail(key, "missing")
    robots, seeds = rd.robots(data.get("robots")), rd.seeds(data.get("seeds"))
    duration = rd.duration(data.get("duration"))
    sets = {}
    for key in ("train", "validation"):
        m = rd.mapping(data[key], SET_KEYS, key)
        sets[key] = tuple(runs_of(rd.choreographies(m.get("choreographies"), f"{key}.choreographies"), robots,
                                  rd.scenarios(m.get("scenarios"), m.get("scenario_grid"), f"{key}.scenarios"),
                                  [("default", {})], seeds, duration, path))
    base = rd.weights(data.get("weights"))
    if len(base) != 1:
        raise rd.fail("weights", "one starting profile (a path), not a list")
    trials = rd.integer(data.get("trials", 20), "trials", 1)
    out = data.get("out")
    if out is not None and (not isinstance(out, str) or not out):
        raise rd.fail("out", f"expected a folder path, not {out!r}")
    return TuneSpec(sets["train"], sets["validation"], _ranges(rd, data["ranges"]), base[0][1], trials,
                    rd.integer(data.get("seed", 0), "seed"), path, None if out is None else Path(rd.resolve(out)))


def _ranges(rd: StudyReader, data: Any) -> tuple[Range, ...]:
    from hmpc.mpc.weights import LABELS, TABLES

    if not isinstance(data, Mapping) or not data:
        raise rd.fail("ranges", "expected a mapping {cd.NAME or wb.NAME: [low, high]}")
    out = []
    for key, value in data.items():
        k = f"ranges.{key}"
        mpc, _, name = str(key).partition(".")
        if mpc not in TABLES or name not in TABLES[mpc]:
            known = "; ".join(f"{m}.: {', '.join(TABLES[m])}" for m in TABLES)
            raise rd.fail(k, f"not a weight (cd.NAME for the {LABELS['cd']}, wb.NAME for the {LABELS['wb']}: {known})")
        log = True
        if isinstance(value, Mapping):
            value = rd.mapping(value, ("low", "high", "log"), k)
            log = rd.flag(value.get("log", True), f"{k}.log")
            value = [value.get("low"), value.get("high")]
        if not (isinstance(value, list) and len(value) == 2):
            raise rd.fail(k, "expected [low, high] or {low, high, log}")
        low, high = (_number(rd, v, f"{k}.{b}") for v, b in zip(value, ("low", "high")))
        if not (low < high) or low < 0 or (log and low <= 0):
            raise rd.fail(k, f"expected {'0 < ' if log else '0 <= '}low < high, not [{low:g}, {high:g}]")
        out.append(Range(mpc, name, low, high, log))
    return tuple(out)


def _number(rd: StudyReader, value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise rd.fail(key, f"expected a finite number, not {value!r} (write 1.0e+3, not 1e3, which YAML reads as text)")
    return float(value)


def load_tune(path: str | Path) -> TuneSpec:
    """The TuneSpec of a tune file (YAML); InputError naming the file and the key."""
    path = Path(path)
    return parse_tune(read_yaml(path, "tune"), path)


def score(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The objective of a set of runs (lower is better): `FALL_PENALTY` x the fall rate (a failed run counts as a
    fall) + the mean CoM RMS error (from the choreography's CoM) / `COM_SCALE` + the mean measured |L| peak (about
    the CoM) / `L_SCALE` + the mean base rotation RMS error (from the choreography's base orientation) /
    `ROT_SCALE`; with its parts. Falls come first: one in the set outweighs any tracking error. A set with no
    figure of a kind (every run failed; a table of an older hmpc without base_rot_rms_err) scores 10 for it."""
    n = len(rows)
    ok = [r for r in rows if r.get("status") not in FAILED]
    falls = sum(bool(r.get("fell")) for r in ok) + (n - len(ok))

    def mean(key: str) -> float | None:
        values = [r[key] for r in ok if r.get(key) is not None]
        return sum(values) / len(values) if values else None

    com_mean, l_mean, rot_mean = mean("com_rms_err"), mean("L_peak_measured"), mean("base_rot_rms_err")
    value = FALL_PENALTY * falls / max(n, 1) + sum(10.0 if m is None else m / scale for m, scale in (
        (com_mean, COM_SCALE), (l_mean, L_SCALE), (rot_mean, ROT_SCALE)))
    return {"score": value, "runs": n, "falls": falls, "failed": n - len(ok), "fall_rate": falls / max(n, 1),
            "com_rms_err": com_mean, "L_peak": l_mean, "base_rot_rms_err": rot_mean}


def _profile(base: Mapping[str, Mapping[str, float]], params: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """`base` with the trial's parameters ({"wb.com_position": value}) over it."""
    out = {mpc: dict(v) for mpc, v in base.items() if v}
    for key, value in params.items():
        mpc, _, name = key.partition(".")
        out.setdefault(mpc, {})[name] = float(value)
    return out


def _evaluate(runs: Sequence[Run], profiles: Mapping[str, Mapping], out: Path, where: Path | None, runner,
              progress: bool, session: RaySession) -> tuple[dict[str, dict], bool]:
    """Dance `runs` with each profile (label: profile) as one study in `out`; the score of each label and whether
    it was interrupted. Runs whose inputs coincide (equal profiles) are danced once."""
    sets, all_runs = {}, {}
    for label, profile in profiles.items():
        these = [replace(r, weights=profile, weights_label=label) for r in runs]
        sets[label] = [r.id for r in these]
        for r in these:
            all_runs.setdefault(r.id, r)
    study = Study(tuple(replace(r, index=i) for i, r in enumerate(all_runs.values())), where)
    res = run_study(study, out, progress=progress, runner=runner, draw=False, session=session)
    rows = {r["run_id"]: r for r in read_table(res["table"])}
    return {label: score([rows[i] for i in ids if i in rows]) for label, ids in sets.items()}, res["interrupted"]


def tune(spec: TuneSpec, out: Path, trials: int | None = None, address: str | None = None,
         num_cpus: int | None = None, progress: bool = True, runner=run_dance) -> dict[str, Any]:
    """Run the search of `spec` to `trials` finished trials in all (default the file's), then the validation; see
    the module docstring. Returns `best` {`trial`, `weights`, `train`, `validation`}, `baseline` (the same for the
    starting weights), `trials` (finished), `beats_baseline` (on validation), the paths written, `interrupted`."""
    optuna = require("optuna")
    from optuna.distributions import FloatDistribution
    from optuna.trial import TrialState

    out = Path(out)
    trials = trials or spec.trials
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = f"sqlite:///{(out / 'optuna.db').resolve()}"
    study = optuna.create_study(storage=storage, study_name=STUDY_NAME, direction="minimize", load_if_exists=True,
                                sampler=optuna.samplers.TPESampler(seed=spec.seed))
    made_by = study.user_attrs.get("fingerprint")
    if made_by is None:
        study.set_user_attr("fingerprint", spec.fingerprint())
    elif made_by != spec.fingerprint():
        raise InputError(out / "optuna.db", "a search of other ranges or training runs: give another --out or remove "
                                            "the folder")
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(t.number, state=TrialState.FAIL)  # a trial of a search stopped from outside
    dists = {r.key: FloatDistribution(r.low, r.high, log=r.log) for r in spec.ranges}
    if not study.trials:
        from hmpc.mpc.weights import default_weights

        start = {r.key: min(max(spec.base.get(r.mpc, {}).get(r.name, default_weights(r.mpc)[r.name]), r.low), r.high)
                 for r in spec.ranges}
        study.enqueue_trial(start, user_attrs={"baseline": True})
    interrupted = False

    def done() -> list:
        return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))

    with RaySession(address, num_cpus) as session:
        while len(done()) < trials and not interrupted:
            trial = study.ask(dists)
            profile = _profile(spec.base, trial.params)
            scores, interrupted = _evaluate(spec.train, {f"trial {trial.number}": profile},
                                            out / "trials" / f"{trial.number:03d}", spec.path, runner, False, session)
            if interrupted:
                study.tell(trial, state=TrialState.FAIL)
                break
            s = next(iter(scores.values()))
            for k, v in s.items():
                trial.set_user_attr(k, v)
            study.tell(trial, s["score"])
            if progress:
                best = study.best_trial
                print(f"  tune: trial {trial.number} ({len(done())}/{trials}): score {s['score']:.3f} (falls "
                      f"{s['falls']}/{s['runs']}, CoM RMS {_m(s['com_rms_err'])}); best {best.value:.3f} (trial "
                      f"{best.number})", file=sys.stderr, flush=True)
        result: dict[str, Any] = {"trials": len(done()), "interrupted": interrupted, "storage": str(out / "optuna.db")}
        if done() and not interrupted:
            result |= _judge(spec, study, out, runner, progress, session)
            interrupted = result["interrupted"]
    result["trials_table"] = str(_write_trials(study, out / "trials.csv"))
    (out / "tune.json").write_text(json.dumps(result, indent=2))
    return result


def _judge(spec: TuneSpec, study, out: Path, runner, progress: bool, session: RaySession) -> dict[str, Any]:
    """The best and the baseline trial on the validation runs; the best profile written."""
    best = study.best_trial
    base_trial = next((t for t in study.trials if t.user_attrs.get("baseline")), None)
    best_w, base_w = _profile(spec.base, best.params), {mpc: dict(v) for mpc, v in spec.base.items() if v}
    scores, interrupted = _evaluate(spec.validation, {"best": best_w, "baseline": base_w}, out / "validation",
                                    spec.path, runner, progress, session)
    profile = out / "best_weights.yaml"
    header = (f"# hmpc tune {spec.path or ''}: trial {best.number} of {len(study.trials)}, training score "
              f"{best.value:.4f}, validation score {scores['best']['score']:.4f} (the starting weights: "
              f"{scores['baseline']['score']:.4f})\n# hmpc dance --weights {profile.name}\n")
    profile.write_text(header + yaml.safe_dump(best_w, sort_keys=True))
    train_attrs = ("score", "runs", "falls", "failed", "fall_rate", "com_rms_err", "L_peak", "base_rot_rms_err")
    return {
        "best": {"trial": best.number, "weights": best_w, "train": {k: best.user_attrs.get(k) for k in train_attrs},
                 "validation": scores["best"]},
        "baseline": {"weights": base_w or "default",
                     "train": None if base_trial is None else {k: base_trial.user_attrs.get(k) for k in train_attrs},
                     "validation": scores["baseline"]},
        "beats_baseline": scores["best"]["score"] < scores["baseline"]["score"],
        "profile": str(profile), "interrupted": interrupted,
    }


def _write_trials(study, path: Path) -> Path:
    """Every trial: number, state, score and its parts, the weights tried."""
    keys = sorted({k for t in study.trials for k in t.params})
    cols = ["number", "state", "score", "falls", "runs", "fall_rate", "com_rms_err", "L_peak", "base_rot_rms_err",
            *keys]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for t in study.trials:
            a = t.user_attrs
            w.writerow([t.number, t.state.name, "" if t.value is None else repr(t.value),
                        *("" if a.get(k) is None else a.get(k) for k in cols[3:9]),
                        *(repr(t.params[k]) if k in t.params else "" for k in keys)])
    return path


def _m(value: float | None) -> str:
    return "-" if value is None else f"{value:.4f} m"


def tune_text(r: Mapping[str, Any]) -> str:
    """The result of `tune` in a few lines."""
    if "best" not in r:
        return f"tune: {'interrupted' if r['interrupted'] else 'no trial finished'} after {r['trials']} trials"
    b, base = r["best"], r["baseline"]

    def line(name: str, s: Mapping | None) -> str:
        if not s:
            return f"    {name}: -"
        rot = s.get("base_rot_rms_err")
        return (f"    {name}: score {s['score']:.3f} (falls {s['falls']}/{s['runs']}, CoM RMS {_m(s['com_rms_err'])}, "
                f"|L| peak {'-' if s['L_peak'] is None else round(s['L_peak'], 2)} kg m^2/s, base rotation RMS "
                f"{'-' if rot is None else f'{rot:.4f} rad'})")

    return "\n".join([
        f"tune: {r['trials']} trials{' (interrupted)' if r['interrupted'] else ''}; best trial {b['trial']}, "
        f"{'better' if r['beats_baseline'] else 'not better'} than the starting weights on validation",
        "  best:", line("train", b["train"]), line("validation", b["validation"]),
        "  starting weights:", line("train", base["train"]), line("validation", base["validation"]),
        f"  wrote {r['profile']} (hmpc dance --weights {r['profile']}) and {r['trials_table']}"])
