"""A CHOREO argument to a Choreography: a built-in name, one of our YAML files (key frames, or parts
played in turn) or a Choreonoid .pseq."""

from __future__ import annotations

from pathlib import Path

from hmpc.choreography.files import read_yaml
from hmpc.choreography.model import Choreography, concatenate
from hmpc.choreography.pseq import import_pseq
from hmpc.choreography.yaml_format import YamlReader
from hmpc.errors import InputError

BUILTIN_DANCE = "dance"


def choreography_dir() -> Path:
    """The folder of the built-in choreographies (the `choreography` package data)."""
    from importlib import resources

    return Path(str(resources.files("choreography")))


def builtin_choreographies() -> list[str]:
    return sorted(p.stem for p in choreography_dir().glob("*.yaml"))


def resolve_choreography(spec: str | Path | None) -> Path:
    """The file of a CHOREO argument: a built-in name, a project YAML or a Choreonoid .pseq."""
    text = BUILTIN_DANCE if spec is None else str(spec)
    path = Path(text)
    if spec is not None and (path.suffix in (".yaml", ".yml", ".pseq") or path.is_file()):
        if not path.is_file():
            raise InputError(path, "no such choreography file")
        return path
    builtin = choreography_dir() / f"{text}.yaml"
    if builtin.is_file():  # a built-in name, also where a folder of that name is in the working directory
        return builtin
    if path.is_dir():
        raise InputError(path, "a folder, not a choreography file")
    raise InputError(None, f"unknown choreography {text!r} (built-in: {', '.join(builtin_choreographies())}; "
                           "or give a .yaml or .pseq file)")


def load(spec: str | Path | None, robot) -> Choreography:
    """Load a CHOREO argument for `robot`: our YAML (key frames, or parts played in turn) or a .pseq."""
    path = resolve_choreography(spec)
    if path.suffix == ".pseq":
        return import_pseq(path, robot)
    raw = read_yaml(path, "choreography")
    if isinstance(raw, dict) and "parts" in raw:
        return _load_parts(path, raw, robot)
    return YamlReader(path, robot).choreography(raw)


def _load_parts(path: Path, raw: dict, robot) -> Choreography:
    """A sequence of parts (files relative to this one), each starting `gap` seconds after
    the previous part's last key frame (the time between them is one interpolated interval)."""
    parts = raw["parts"]
    if not isinstance(parts, list) or not parts or not all(isinstance(p, str) for p in parts):
        raise InputError(path, "'parts' must list choreography files")
    gap = raw.get("gap", 1.0)
    if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not gap > 0:
        raise InputError(path, f"'gap' must be a positive number of seconds, got {gap!r}")
    loaded = []
    for name in parts:
        part_path = path.parent / name
        if part_path.resolve() == path.resolve():
            raise InputError(path, "a part cannot be the file itself")
        loaded.append(load(part_path, robot))
    return concatenate(loaded, float(gap), name=str(raw.get("name") or path.stem), source=path)


