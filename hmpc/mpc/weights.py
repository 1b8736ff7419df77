"""The effective weights of the two MPCs, complete and in one place (paper Table I(b), I(c); DESIGN §7, §8).

Each MPC minimizes 1/2 Σ |w ⊙ (y − y_ref)|² over outputs y normalized by physical scales
(`formulations.common.Scales`: length l, time √(l/g), mass m), so a weight is dimensionless and applies to every
entry of its output. `CD_WEIGHTS` (the CD-MPC) and `WB_WEIGHTS` (the WB-MPC) give every weight name of the
formulation's table, with its value and, where it departs from the paper's (`PAPER_WEIGHTS`: formulations'
TABLE_1B_WEIGHTS and TABLE_1C_WEIGHTS), why. The paper does not give its normalization, so its values need not
suit ours; ours were tuned on the built-in dance and the shared Choreonoid sequences.

The options carry these values (`CDMPCOptions.weights`, `WBMPCOptions.weights`: `default_weights`);
`effective_weights` reads them back from a HybridOptions as summary.json records them; a weight profile
(`hmpc dance --weights FILE`: `load_weight_profile`, `with_weights`) overrides them by name. docs/weights.md
lists every weight with its meaning.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from difflib import get_close_matches
from pathlib import Path
from types import MappingProxyType
from typing import Protocol, TypeVar

from formulations.centroidal import TABLE_1B_WEIGHTS
from formulations.whole_body import TABLE_1C_WEIGHTS
from hmpc.choreography.files import FileReader, read_yaml
from hmpc.errors import InputError


@dataclass(frozen=True)
class Weight:
    """One effective weight (on a normalized output, dimensionless) and why it departs from the paper's."""

    value: float
    why: str = ""  # one line; empty where the value is the paper's


_TUNED = "tuned on the built-in dance and the shared sequences: "
CD_WEIGHTS: Mapping[str, Weight] = MappingProxyType({
    "com_position": Weight(10.0),
    "com_velocity": Weight(10.0),
    "base_rotation": Weight(5.0, "with 10 the base turned after the key poses so closely (Part 1: 2.8 deg from them "
                                 "at the median) that L peaked at 53 % of the reference's; 40 % with 5"),
    "angular_momentum": Weight(10.0),
    "time": Weight(1.0),
    "foot_position": Weight(10.0),
    "foot_rotation": Weight(1.0),
    "duration": Weight(1.0),
    "foot_velocity": Weight(1.0),
    "foot_angular_velocity": Weight(1.0),
    "foot_stiffness": Weight(1.0),
    "foot_cmp_offset": Weight(100.0),
    "foot_moment": Weight(100.0),
})
WB_WEIGHTS: Mapping[str, Weight] = MappingProxyType({
    "com_position": Weight(1000.0, "with the paper's 5 the wrenches (the paper's 200) dominate the CoM and the robot "
                                   "drifts and falls within 3 s"),
    "com_velocity": Weight(200.0, _TUNED + "the CoM weighs more than the wrenches, as its position"),
    "base_rotation": Weight(100.0, _TUNED + "the base weighs more, with the CoM"),
    "base_angular_velocity": Weight(20.0, _TUNED + "the base weighs more, with the CoM"),
    "angular_momentum": Weight(1000.0, "as the CoM position, as in the paper: with 5 the WB-MPC balanced boxstep's "
                                       "knee bends with 8.7 kg m^2/s (reference 3.2); the dance fell with 2000"),
    "foot_position": Weight(300.0, "a swing foot that lags its cycloid lands late"),
    "foot_rotation": Weight(100.0, _TUNED + "the feet weigh more, with the CoM"),
    "foot_velocity": Weight(20.0, "a swing foot that lags its cycloid lands late"),
    "foot_angular_velocity": Weight(5.0),
    "foot_force": Weight(60.0, "constraints keep the wrenches physical, the weight only pulls them to the "
                               "CD-MPC's: CoM 1.8 cm (200) vs 0.35 cm (60) off its plan in part 2; 20: 0.14 cm "
                               "but 2x the WB ZMP's 2-5 Hz"),
    "foot_moment": Weight(60.0, "as foot_force"),
    "leg_joint_angle": Weight(10.0, "the legs keep a pull towards the key poses' IK (the paper's 0 leaves them to "
                                    "the feet)"),
    "leg_joint_velocity": Weight(0.0),
    "other_joint_angle": Weight(10.0),
    "other_joint_velocity": Weight(10.0),
    "joint_acceleration": Weight(1.0, "with the paper's 100 the joint accelerations dominate the joint angles (10) "
                                      "and the robot drifts and falls"),
    "joint_limit": Weight(2000.0, "ours (the paper has no joint limits): without it the knees ran past full "
                                  "stretch into the second IK branch and the robot fell"),
})

MPCS = ("cd", "wb")
TABLES: Mapping[str, Mapping[str, Weight]] = MappingProxyType({"cd": CD_WEIGHTS, "wb": WB_WEIGHTS})
PAPER_WEIGHTS: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {"cd": MappingProxyType(TABLE_1B_WEIGHTS), "wb": MappingProxyType(TABLE_1C_WEIGHTS)})
LABELS = {"cd": "CD-MPC", "wb": "WB-MPC"}

WeightsByMPC = dict[str, dict[str, float]]  # {"cd": {name: value}, "wb": {name: value}}


def default_weights(mpc: str) -> dict[str, float]:
    """The effective weights of `mpc` ("cd" or "wb") by name, complete: a new dict (the options' default)."""
    return {name: w.value for name, w in TABLES[mpc].items()}


class _Weighted(Protocol):
    @property
    def weights(self) -> Mapping[str, float]: ...


class HybridWeights(Protocol):
    """What `effective_weights` and `with_weights` read: a HybridOptions (its cd and wb options)."""

    @property
    def cd(self) -> _Weighted: ...

    @property
    def wb(self) -> _Weighted: ...


H = TypeVar("H", bound=HybridWeights)


def effective_weights(options: HybridWeights) -> WeightsByMPC:
    """The weights of a HybridOptions' two MPCs by name, as plain floats: {"cd": {...}, "wb": {...}} (the values
    its models are built with; summary.json's `weights`)."""
    return {mpc: {name: float(v) for name, v in getattr(options, mpc).weights.items()} for mpc in MPCS}


def with_weights(options: H, profile: Mapping[str, Mapping[str, float]]) -> H:
    """`options` (a HybridOptions) with the weights of `profile` ({"cd": {...}, "wb": {...}}, either optional)
    replacing its MPCs' by name; the others keep their values. The models reject unknown names (ValueError)."""
    changed = {mpc: replace(getattr(options, mpc), weights={**getattr(options, mpc).weights, **profile[mpc]})
               for mpc in MPCS if profile.get(mpc)}
    return replace(options, **changed)


def load_weight_profile(path: str | Path) -> WeightsByMPC:
    """The weights a profile file overrides: YAML {cd: {name: value}, wb: {name: value}} (either section optional;
    docs/weights.md). InputError naming the file and the problem: unreadable, not YAML, not that shape, an unknown
    name, a value that is not a finite number or is negative."""
    path = Path(path)
    doc = read_yaml(path, "weight profile")
    shape = "a weight profile is a mapping {cd: {name: value}, wb: {name: value}}"
    if not isinstance(doc, dict):
        raise InputError(path, f"{shape}, got {type(doc).__name__}")
    if unknown := [str(k) for k in doc if k not in MPCS]:
        raise InputError(path, f"unknown section(s) {', '.join(unknown)}: {shape}")
    reader = FileReader(path, None)
    out: WeightsByMPC = {}
    for mpc in MPCS:
        section = doc.get(mpc) or {}
        if not isinstance(section, dict):
            raise InputError(path, f"{mpc} must be a mapping of weight names to numbers, got {type(section).__name__}")
        out[mpc] = {}
        for name, value in section.items():
            if name not in TABLES[mpc]:
                close = get_close_matches(str(name), TABLES[mpc], n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise InputError(path, f"{mpc}.{name}: unknown {LABELS[mpc]} weight{hint}; known: "
                                       f"{', '.join(TABLES[mpc])}")
            value = reader.number(value, f"{mpc}.{name}")
            if value < 0:
                raise InputError(path, f"{mpc}.{name} is {value:g}: a weight must be >= 0")
            out[mpc][name] = value
    return out
