"""Robot metadata: what an MJCF file does not say about a humanoid.

The metadata file (``<stem>.robot.yaml`` beside the MJCF) names the base link, the
feet (a site at each sole centre and the sole rectangle in that site's frame, m), the
limb groups, each joint's Choreonoid joint id, a nominal standing posture (joint angles
in rad; base height in m with both soles on the ground) and, for imported robots, the
joint roles (role -> joint, vocabulary in hmpc.robot.roles) and joint velocity limits (rad/s),
and optionally the CD-MPC length scale (``scales: {cd_length: l}`` [m]; absent: the nominal CoM height).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from hmpc.errors import InputError

SIDES = ("left", "right")
METADATA_SUFFIX = ".robot.yaml"


@dataclass
class Foot:
    """A foot: the sole-centre site, the link carrying it and the sole rectangle [m]
    (x_min, x_max, y_min, y_max) in the site frame (x forward, z up out of the sole)."""

    frame: str
    link: str
    sole: tuple[float, float, float, float]


@dataclass
class RobotMeta:
    name: str
    mjcf: Path
    base_link: str
    feet: dict[str, Foot]
    torso: list[str]
    head: list[str]
    arms: dict[str, list[str]]
    legs: dict[str, list[str]]  # hip to ankle
    choreonoid_ids: dict[str, int]
    nominal_joints: dict[str, float]
    nominal_base_height: float
    path: Path | None = None
    notes: list[str] = field(default_factory=list)
    roles: dict[str, str] = field(default_factory=dict)  # role -> joint; empty: the joint names are the roles
    velocity_limits: dict[str, float] = field(default_factory=dict)  # joint -> [rad/s], where known
    cd_length_scale: float | None = None  # CD-MPC length scale l [m]; None: the nominal CoM height

    @property
    def role_joints(self) -> dict[str, str]:
        """role -> joint: the metadata's roles, or where it names none (humanoid32, whose joint names
        are roles) every grouped joint as its own role."""
        if self.roles:
            return dict(self.roles)
        return {j: j for joints in self.groups.values() for j in joints}

    @property
    def groups(self) -> dict[str, list[str]]:
        """Every limb group by a flat name: torso, head, left_arm, ..."""
        out = {"torso": list(self.torso), "head": list(self.head)}
        for side in SIDES:
            out[f"{side}_arm"] = list(self.arms[side])
            out[f"{side}_leg"] = list(self.legs[side])
        return out

    def to_dict(self) -> dict:
        mjcf = self.mjcf
        if mjcf.is_absolute() and self.path is not None:
            mjcf = Path(os.path.relpath(mjcf, self.path.resolve().parent))
        return {
            "name": self.name,
            "mjcf": mjcf.as_posix(),
            "base_link": self.base_link,
            "feet": {
                side: {"frame": f.frame, "link": f.link, "sole": [float(v) for v in f.sole]}
                for side, f in self.feet.items()
            },
            "groups": {
                "torso": self.torso,
                "head": self.head,
                "arms": {s: self.arms[s] for s in SIDES},
                "legs": {s: self.legs[s] for s in SIDES},
            },
            "choreonoid_ids": dict(self.choreonoid_ids),
            "nominal": {
                "base_height": float(self.nominal_base_height),
                "joints": {k: float(v) for k, v in self.nominal_joints.items()},
            },
            **({"roles": dict(self.roles)} if self.roles else {}),
            **({"velocity_limits": {k: float(v) for k, v in self.velocity_limits.items()}}
               if self.velocity_limits else {}),
            **({"scales": {"cd_length": float(self.cd_length_scale)}} if self.cd_length_scale is not None else {}),
        }

    def save(self, path: str | Path) -> None:
        path = Path(path)
        self.path = path
        header = "# hmpc robot metadata (see hmpc/robot_meta.py). Angles rad, lengths m.\n"
        path.write_text(header + yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None))

    @classmethod
    def load(cls, path: str | Path) -> RobotMeta:
        path = Path(path)
        try:
            raw = yaml.safe_load(path.read_text())
        except FileNotFoundError:
            raise InputError(path, "no such robot metadata file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(path, f"cannot read: {exc}") from None
        except yaml.YAMLError as exc:
            raise InputError(path, f"YAML syntax error: {yaml_where(exc)}") from None
        try:
            return cls._from_dict(raw, path)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(path, f"malformed robot metadata: {_describe(exc)}") from None

    @classmethod
    def _from_dict(cls, raw: dict, path: Path) -> RobotMeta:
        if not isinstance(raw, dict):
            raise ValueError("top level must be a mapping")
        groups = raw["groups"]
        feet = {}
        for side in SIDES:
            f = raw["feet"][side]
            sole = tuple(float(v) for v in f["sole"])
            if len(sole) != 4 or not (sole[0] < sole[1] and sole[2] < sole[3]):
                raise ValueError(f"feet.{side}.sole must be [x_min, x_max, y_min, y_max] with min < max")
            feet[side] = Foot(frame=str(f["frame"]), link=str(f["link"]), sole=sole)
        nominal = raw["nominal"]
        return cls(
            name=str(raw["name"]),
            mjcf=(path.parent / str(raw["mjcf"])).resolve(),
            base_link=str(raw["base_link"]),
            feet=feet,
            torso=[str(j) for j in groups.get("torso", [])],
            head=[str(j) for j in groups.get("head", [])],
            arms={s: [str(j) for j in groups["arms"][s]] for s in SIDES},
            legs={s: [str(j) for j in groups["legs"][s]] for s in SIDES},
            choreonoid_ids={str(k): int(v) for k, v in (raw.get("choreonoid_ids") or {}).items()},
            nominal_joints={str(k): float(v) for k, v in (nominal.get("joints") or {}).items()},
            nominal_base_height=float(nominal["base_height"]),
            path=path,
            roles=_roles(raw.get("roles")),
            velocity_limits={str(k): float(v)
                             for k, v in _mapping(raw.get("velocity_limits"), "velocity_limits").items()},
            cd_length_scale=_length_scale(_mapping(raw.get("scales"), "scales").get("cd_length")),
        )


def _roles(raw) -> dict[str, str]:
    """role -> joint, each joint given at most one role."""
    roles = {str(k): str(v) for k, v in _mapping(raw, "roles").items()}
    if len(set(roles.values())) != len(roles):
        raise ValueError("roles: a joint has two roles")
    return roles


def _length_scale(raw) -> float | None:
    """scales.cd_length: a length > 0 [m], or absent (None)."""
    if raw is None:
        return None
    value = float(raw)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"scales.cd_length must be a length > 0 m, not {raw!r}")
    return value


def _mapping(raw, key: str) -> dict:
    """An optional mapping of the metadata (absent: empty)."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ValueError(f"{key} must be a mapping")
    return raw


def metadata_path_for(mjcf: str | Path) -> Path:
    """Where the metadata of an MJCF file lives: ``<stem>.robot.yaml`` beside it."""
    mjcf = Path(mjcf)
    return mjcf.with_name(mjcf.stem + METADATA_SUFFIX)


def _describe(exc: Exception) -> str:
    if isinstance(exc, KeyError):
        return f"missing key {exc.args[0]!r}"
    return str(exc)


def yaml_where(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if mark is not None:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    return problem
