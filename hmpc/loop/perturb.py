"""Perturbation scenarios of a dance (DESIGN §11): what they are, how they are read and checked, how they are
seeded, and their effects on what the controller measures and on the solves.

A `Scenario` lists perturbations, each optional (docs/scenarios.md gives the YAML):

* `Push`: an external force on a body (default the base link) for `duration` s (default 0.1): the force
  [N] is `impulse` [N s] / `duration`, horizontal, at `direction` [deg] from the world x axis (90: +y, to the
  robot's left) or in a random direction; at `time` [s] or at a random time in the danced window.
* `ModelError`: the simulated robot's link masses scaled by `mass_scale` (inertias with them) and its link
  CoMs moved by `com_offset` [m] (world axes at the nominal posture, so the whole robot's CoM moves by it),
  with optional per-link overrides (the offset then in the link's frame); the MPCs keep the nominal model.
* `Noise`: zero-mean Gaussian errors of standard deviations `joint_angle` [rad], `joint_rate` [rad/s],
  `base_orientation` [rad, per axis, a rotation vector applied in the world frame] and
  `base_angular_velocity` [rad/s] on what the controller measures; the simulation keeps the true state.
* `Latency`: every WB-MPC solve released `extra_ms` + U(0, `jitter_ms`) [ms] later than its delay.
* `friction`: the floor's sliding friction coefficient; `torque_scale`: the simulated torque limits scaled.
* `Faults`: each WB-MPC solve after the start-up one fails with probability `wb_fail_fraction` (not applied)
  or else arrives late with probability `wb_late_fraction` (released a second `delay` later, a deadline miss);
  the first CD-MPC solve at or after `cd_fail_at` [s] fails (its plan discarded, the previous one kept).

Seeding: one `seed` (default 0) seeds independent streams (push times, noise, latency, faults) through
`numpy.random.SeedSequence`; `noise.seed`, when given, seeds the noise alone. The same scenario and seed
give the same run bit for bit in simulation mode; with no perturbation nothing is drawn or changed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hmpc.choreography.files import read_yaml
from hmpc.errors import InputError
from hmpc.loop.log_schema import zmp_margins
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_exp, quat_multiply

PUSH_DURATION = 0.1  # s, default duration of a push
RECOVERY_THRESHOLD = 0.03  # m: recovered once the CoM stays this close to the CD-MPC plan ...
RECOVERY_HOLD = 1.0  # s: ... for this long (the unperturbed whole dance leaves it for moments: 0.2 s in all, 99 % of
# the time under 0.027 m)
STREAMS = ("push", "noise", "latency", "faults")  # the seeded random streams, in SeedSequence.spawn order
TOP_KEYS = ("seed", "push", "model_error", "noise", "latency", "friction", "torque_scale", "faults")


@dataclass(frozen=True)
class Push:
    """A horizontal push: `impulse` [N s] over `duration` [s] at `direction` [deg, world, from x towards y]
    on `body` (None: the base link), at `time` [s]; a time or direction of None is random, drawn by
    `Scenario.resolved`."""

    time: float | None
    impulse: float
    direction: float | None = 0.0
    body: str | None = None
    duration: float = PUSH_DURATION

    @property
    def force(self) -> np.ndarray:
        """The force [N] (3,), world, while the push lasts."""
        if self.direction is None:
            raise ValueError("the push's direction is random: draw it first (Scenario.resolved)")
        a = math.radians(self.direction)
        return self.impulse / self.duration * np.array([math.cos(a), math.sin(a), 0.0])

    def active(self, t: float) -> bool:
        """Whether the push acts at physics time t [s]: t in [time, time + duration), to 1e-9 s."""
        return self.time is not None and self.time - 1e-9 <= t < self.time + self.duration - 1e-9


@dataclass(frozen=True)
class LinkError:
    """One link's model error: mass (and inertia) scale and CoM offset [m] in the link's frame."""

    mass_scale: float = 1.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ModelError:
    """The simulated robot against the MPCs' model: every link's mass scaled, CoMs moved by `com_offset`
    [m, world axes at the nominal posture]; `links` override both per link (offset in the link frame)."""

    mass_scale: float = 1.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    links: Mapping[str, LinkError] = field(default_factory=dict)


@dataclass(frozen=True)
class Noise:
    """Standard deviations of the measurement noise: joint angles [rad], joint rates [rad/s], base orientation
    [rad per axis], base angular velocity [rad/s]; `seed` (None: the scenario's)."""

    joint_angle: float = 0.0
    joint_rate: float = 0.0
    base_orientation: float = 0.0
    base_angular_velocity: float = 0.0
    seed: int | None = None


@dataclass(frozen=True)
class Latency:
    """Extra release delay [ms] of every WB-MPC solve, plus a uniform jitter in [0, jitter_ms]."""

    extra_ms: float = 0.0
    jitter_ms: float = 0.0


@dataclass(frozen=True)
class Faults:
    """Fault injection: fractions of WB-MPC solves that fail or arrive late; the CD-MPC solve failing first at
    or after `cd_fail_at` [s] (None: none)."""

    wb_fail_fraction: float = 0.0
    wb_late_fraction: float = 0.0
    cd_fail_at: float | None = None


@dataclass(frozen=True)
class Scenario:
    """The perturbations of one run (None / empty: absent) and the seed of their random draws."""

    seed: int = 0
    pushes: tuple[Push, ...] = ()
    model_error: ModelError | None = None
    noise: Noise | None = None
    latency: Latency | None = None
    friction: float | None = None
    torque_scale: float | None = None
    faults: Faults | None = None

    @property
    def empty(self) -> bool:
        """No perturbation at all: the run is the unperturbed one, bit for bit."""
        return not self.pushes and all(v is None for v in (self.model_error, self.noise, self.latency,
                                                            self.friction, self.torque_scale, self.faults))

    def rng(self, stream: str) -> np.random.Generator:
        """The seeded generator of one of `STREAMS` (the noise's own seed where it has one)."""
        if stream == "noise" and self.noise is not None and self.noise.seed is not None:
            return np.random.default_rng(self.noise.seed)
        return np.random.default_rng(np.random.SeedSequence(self.seed).spawn(len(STREAMS))[STREAMS.index(stream)])

    def resolved(self, t0: float, t1: float) -> Scenario:
        """This scenario with its random push times drawn in [t0, t1 - duration] [s] and its random directions in
        [0, 360) deg, push by push, time first (its "push" stream)."""
        rng = self.rng("push")
        pushes = []
        for p in self.pushes:
            if p.time is None:
                p = replace(p, time=float(rng.uniform(t0, max(t0, t1 - p.duration))))
            if p.direction is None:
                p = replace(p, direction=float(rng.uniform(0.0, 360.0)))
            pushes.append(p)
        return replace(self, pushes=tuple(pushes))

    def as_applied(self, base_link: str) -> dict[str, Any]:
        """The perturbations as a JSON-able mapping in the scenario file's keys (push bodies named)."""
        out: dict[str, Any] = {"seed": self.seed}
        if self.pushes:
            out["push"] = [{"time": p.time, "impulse": p.impulse, "direction": p.direction,
                            "body": p.body or base_link, "duration": p.duration,
                            "force": p.force.tolist()} for p in self.pushes]
        if self.model_error is not None:
            m = self.model_error
            out["model_error"] = {"mass_scale": m.mass_scale, "com_offset": list(m.com_offset),
                                  "links": {k: {"mass_scale": v.mass_scale, "com_offset": list(v.com_offset)}
                                            for k, v in m.links.items()}}
        for name in ("noise", "latency", "faults"):
            value = getattr(self, name)
            if value is not None:
                out[name] = dict(value.__dict__)
        for name in ("friction", "torque_scale"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out


# ---- reading and checking ---------------------------------------------------------------------------------


class _Checker:
    """Validation of a scenario mapping: every problem an InputError naming `where` (a file or an option) and
    the key."""

    def __init__(self, where: str | Path | None):
        self.where = where

    def fail(self, key: str, problem: str) -> InputError:
        return InputError(self.where, f"{key}: {problem}")

    def mapping(self, value, key: str, allowed: tuple[str, ...]) -> Mapping:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a mapping with keys {', '.join(allowed)}")
        unknown = [str(k) for k in value if k not in allowed]
        if unknown:
            raise self.fail(f"{key}.{unknown[0]}" if key else unknown[0],
                            f"unknown key (expected {', '.join(allowed)})")
        return value

    def number(self, value, key: str, low: float | None = None, high: float | None = None,
               low_open: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(key, f"expected a finite number, not {value!r}")
        value = float(value)
        if low is not None and (value < low or (low_open and value == low)):
            raise self.fail(key, f"{value:g} must be {'>' if low_open else '>='} {low:g}")
        if high is not None and value > high:
            raise self.fail(key, f"{value:g} must be <= {high:g}")
        return value

    def integer(self, value, key: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise self.fail(key, f"expected a non-negative integer, not {value!r}")
        return int(value)

    def offset(self, value, key: str) -> tuple[float, float, float]:
        """A CoM offset [m]: a 3-vector, or a scalar along x."""
        if isinstance(value, (list, tuple)):
            if len(value) != 3:
                raise self.fail(key, f"expected 3 numbers [m] or one (along x), not {len(value)}")
            return tuple(self.number(v, key) for v in value)  # type: ignore[return-value]
        return (self.number(value, key), 0.0, 0.0)

    def fields(self, value, key: str, cls, spec: Mapping[str, dict]):
        """A dataclass `cls` from a mapping whose keys are `spec`'s, each checked as `number` with its bounds."""
        data = self.mapping(value, key, tuple(spec))
        return cls(**{k: self.number(v, f"{key}.{k}", **spec[k]) for k, v in data.items()})


NONNEG = {"low": 0.0}
FRACTION = {"low": 0.0, "high": 1.0}
POSITIVE = {"low": 0.0, "low_open": True}


def parse_scenario(data: Any, where: str | Path | None = None) -> Scenario:
    """A `Scenario` from a mapping in the scenario file's keys (docs/scenarios.md); InputError naming `where`
    and the key for anything else."""
    c = _Checker(where)
    if data is None:
        return Scenario()
    data = c.mapping(data, "", TOP_KEYS)
    kw: dict[str, Any] = {}
    if "seed" in data:
        kw["seed"] = c.integer(data["seed"], "seed")
    if "push" in data:
        items = data["push"] if isinstance(data["push"], list) else [data["push"]]
        kw["pushes"] = tuple(_push(c, p, f"push[{i}]" if isinstance(data["push"], list) else "push")
                             for i, p in enumerate(items))
    if "model_error" in data:
        kw["model_error"] = _model_error(c, data["model_error"])
    if "noise" in data:
        m = c.mapping(data["noise"], "noise", ("joint_angle", "joint_rate", "base_orientation",
                                               "base_angular_velocity", "seed"))
        kw["noise"] = Noise(**{k: c.integer(v, "noise.seed") if k == "seed" else c.number(v, f"noise.{k}", **NONNEG)
                               for k, v in m.items()})
    if "latency" in data:
        kw["latency"] = c.fields(data["latency"], "latency", Latency, {"extra_ms": NONNEG, "jitter_ms": NONNEG})
    if "friction" in data:
        kw["friction"] = c.number(data["friction"], "friction", **POSITIVE)
    if "torque_scale" in data:
        kw["torque_scale"] = c.number(data["torque_scale"], "torque_scale", **POSITIVE)
    if "faults" in data:
        kw["faults"] = c.fields(data["faults"], "faults", Faults,
                                {"wb_fail_fraction": FRACTION, "wb_late_fraction": FRACTION, "cd_fail_at": NONNEG})
    return Scenario(**kw)


def _push(c: _Checker, value, key: str) -> Push:
    m = c.mapping(value, key, ("time", "impulse", "direction", "body", "duration"))
    if "impulse" not in m:
        raise c.fail(f"{key}.impulse", "missing (the push's impulse in N s)")
    time = m.get("time", "random")
    if time != "random":
        time = c.number(time, f"{key}.time", **NONNEG)
    direction = m.get("direction", 0.0)
    if direction != "random":
        direction = c.number(direction, f"{key}.direction")
    body = m.get("body")
    if body is not None and (not isinstance(body, str) or not body):
        raise c.fail(f"{key}.body", f"expected a body name, not {body!r}")
    return Push(None if time == "random" else time, c.number(m["impulse"], f"{key}.impulse", **NONNEG),
                None if direction == "random" else direction, body,
                c.number(m.get("duration", PUSH_DURATION), f"{key}.duration", **POSITIVE))


def _model_error(c: _Checker, value) -> ModelError:
    m = c.mapping(value, "model_error", ("mass_scale", "com_offset", "links"))
    links = {}
    for name, link in c.mapping(m.get("links", {}), "model_error.links", tuple(m.get("links", {}) or ())).items():
        key = f"model_error.links.{name}"
        lm = c.mapping(link, key, ("mass_scale", "com_offset"))
        links[str(name)] = LinkError(c.number(lm.get("mass_scale", 1.0), f"{key}.mass_scale", **POSITIVE),
                                     c.offset(lm.get("com_offset", 0.0), f"{key}.com_offset"))
    return ModelError(c.number(m.get("mass_scale", 1.0), "model_error.mass_scale", **POSITIVE),
                      c.offset(m.get("com_offset", 0.0), "model_error.com_offset"), links)


def load_scenario(path: str | Path) -> Scenario:
    """The scenario of a YAML file (docs/scenarios.md); InputError naming the file and the key."""
    path = Path(path)
    return parse_scenario(read_yaml(path, "scenario"), path)


def parse_push_option(text: str) -> Push:
    """A push from the `--push TIME:IMPULSE:DIRECTION` option (s or "random", N s, deg or "random")."""
    parts = text.split(":")
    if len(parts) != 3:
        raise InputError("--push", f"{text!r}: expected TIME:IMPULSE:DIRECTION (s or random, N s, deg or random)")
    c = _Checker("--push")
    values: list[Any] = []
    for key, part in zip(("time", "impulse", "direction"), parts):
        if key != "impulse" and part == "random":
            values.append(None)
            continue
        try:
            values.append(float(part))
        except ValueError:
            raise c.fail(key, f"{part!r} is not a number") from None
    time, impulse, direction = values
    return Push(None if time is None else c.number(time, "time", **NONNEG), c.number(impulse, "impulse", **NONNEG),
                None if direction is None else c.number(direction, "direction"))


def body_names(scenario: Scenario) -> set[str]:
    """The bodies a scenario names (push bodies and model-error links), to check against a robot's."""
    names = {p.body for p in scenario.pushes if p.body}
    if scenario.model_error is not None:
        names |= set(scenario.model_error.links)
    return names


# ---- effects ------------------------------------------------------------------------------------------------


class Measurement:
    """What the controller measures: the true state with `noise` (None: the state itself, untouched)."""

    def __init__(self, scenario: Scenario):
        self.noise = scenario.noise
        self.rng = scenario.rng("noise") if self.noise is not None else None

    def __call__(self, state: RobotState) -> RobotState:
        """The measured state of the true `state` (a new RobotState under noise)."""
        n, rng = self.noise, self.rng
        if n is None:
            return state
        j = len(state.theta)
        quat = quat_multiply(quat_exp(n.base_orientation * rng.standard_normal(3)), state.quat)
        return RobotState(state.pos, quat, state.theta + n.joint_angle * rng.standard_normal(j), state.vel,
                          state.omega + n.base_angular_velocity * rng.standard_normal(3),
                          state.dtheta + n.joint_rate * rng.standard_normal(j))


class SolveFaults:
    """The draws of the schedule's perturbations: each WB-MPC solve's fate and extra release delay."""

    def __init__(self, scenario: Scenario):
        self.faults = scenario.faults or Faults()
        self.latency = scenario.latency or Latency()
        self.fault_rng, self.latency_rng = scenario.rng("faults"), scenario.rng("latency")
        self.cd_failed = False

    def wb(self) -> str:
        """The fate of one WB-MPC solve: "ok", "fail" or "late"."""
        f = self.faults
        if not (f.wb_fail_fraction or f.wb_late_fraction):
            return "ok"
        u = self.fault_rng.random()
        return "fail" if u < f.wb_fail_fraction else "late" if u < f.wb_fail_fraction + f.wb_late_fraction else "ok"

    def extra_delay(self) -> float:
        """The extra release delay [s] of one WB-MPC solve."""
        lat = self.latency
        jitter = self.latency_rng.uniform(0.0, lat.jitter_ms) if lat.jitter_ms else 0.0
        return 1e-3 * (lat.extra_ms + jitter)

    def cd_fails(self, start: float) -> bool:
        """Whether the CD-MPC solve started at `start` [s] fails (the first at or after `cd_fail_at`)."""
        at = self.faults.cd_fail_at
        if at is None or self.cd_failed or start < at - 1e-12:
            return False
        self.cd_failed = True
        return True


# ---- robustness figures -------------------------------------------------------------------------------------


def robustness(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple], pushes: tuple[Push, ...],
               threshold: float = RECOVERY_THRESHOLD, hold: float = RECOVERY_HOLD) -> dict[str, Any]:
    """The robustness figures of a run's signals (DESIGN §11): `com_peak_dev` [m], the peak distance of the
    measured CoM from the CD-MPC plan; `zmp_margin_min` [m], the smallest signed distance of the measured ZMP
    inside the support polygon (negative outside; flight rows skipped); `recovery_s` [s] per push: from its
    start to the first cycle from which the CoM deviation stays below `threshold` [m] for `hold` [s] (or until
    the next push or the run's end, when sooner), 0 if it stayed below from the push on, None if it had not come
    back before the next push or the end; `recovery_threshold_m`, `recovery_hold_s`."""
    t = np.asarray(log["t"], dtype=float)
    if not len(t):
        return {"com_peak_dev": None, "zmp_margin_min": None, "recovery_s": [None] * len(pushes),
                "recovery_threshold_m": threshold, "recovery_hold_s": hold}
    dev = np.linalg.norm(np.asarray(log["com"], dtype=float) - np.asarray(log["cd_com"], dtype=float), axis=1)
    margins = zmp_margins(log, soles)
    below = dev < threshold
    above = np.flatnonzero(~below)
    next_above = np.append(t[above], np.inf)[np.searchsorted(above, np.arange(len(t)))]  # [s] at or after each cycle
    starts = sorted(p.time for p in pushes)
    recovery = []
    for p in pushes:
        later = [s for s in starts if s > p.time]
        end = later[0] if later else np.inf
        window = np.flatnonzero((t >= p.time - 1e-9) & (t < end - 1e-9))
        # recovered at i: below from i for `hold`, or until the window ends (the next push or the run's end)
        clear = below[window] & (next_above[window] >= np.minimum(t[window] + hold, end))
        first = np.flatnonzero(clear)
        recovery.append(None if not first.size else 0.0 if first[0] == 0 else float(t[window[first[0]]] - p.time))
    finite = margins[np.isfinite(margins)]
    return {"com_peak_dev": float(dev.max()), "zmp_margin_min": float(finite.min()) if finite.size else None,
            "recovery_s": recovery, "recovery_threshold_m": threshold, "recovery_hold_s": hold}
