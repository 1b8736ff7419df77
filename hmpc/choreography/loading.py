"""A CHOREO argument to a Choreography: a built-in name, one of our YAML files (key frames, or parts
played in turn) or a Choreonoid .pseq.

A file of parts lists choreography files (relative to it: our YAML, .pseq, or parts files in turn),
each a file name or a mapping, after the way the author's controller lists its ``pseq_file``
entries::

    parts:
      - part1.yaml                 # continues where the previous part ends (`gap` after it)
      - file: steps.pseq           # (or `filename`)
        time_offset: 12.0          # s: where it starts on the whole's clock (absolute placement)
        play_speed: 2.0            # time scaling: played twice as fast
        initial_phase: 3.0         # s of its own clock: played from there on
    gap: 1.0                       # s between a continuing part and the one before

A part's start is its initial phase (default: its first key frame); played at speed v, its time
tau is at start_whole + (tau - phase) / v. With `time_offset` the start is at that time and the
part keeps its own world poses (parts made to follow each other, as Choreonoid sequences cut
from one motion); it must not start before the previous part ends, and where it starts exactly
then its first key frame replaces the previous part's last. Without it, the first part starts
where its own first key frame is, and a later part `gap` seconds after the previous one ends,
turned and shifted in the ground plane to stand where the dancer is (model.placed_after).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hmpc.choreography.files import FileReader, read_yaml
from hmpc.choreography.model import Choreography, concatenate
from hmpc.choreography.pseq import SAME_TIME, import_pseq
from hmpc.choreography.yaml_format import YamlReader
from hmpc.errors import InputError
from hmpc.rotations import slerp

BUILTIN_DANCE = "dance"
PART_KEYS = ("file", "filename", "time_offset", "play_speed", "initial_phase")
ARRAYS = ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat", "contact", "kind",
          "surface_point", "surface_normal", "friction")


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
    return _load(resolve_choreography(spec), robot, ())


def _load(path: Path, robot, within: tuple[Path, ...]) -> Choreography:
    """Load a choreography file that is a part of the parts files `within` (outermost first)."""
    if path.suffix == ".pseq":
        return import_pseq(path, robot)
    raw = read_yaml(path, "choreography")
    if isinstance(raw, dict) and "parts" in raw:
        return _load_parts(path, raw, robot, within + (path.resolve(),))
    return YamlReader(path, robot).choreography(raw)


@dataclass
class _Part:
    """One entry of `parts`: its file, where it starts [s] (None: continuing), its play speed and
    the time of its own [s] it is played from (None: its first key frame)."""

    path: Path
    time_offset: float | None = None
    play_speed: float = 1.0
    initial_phase: float | None = None


def _load_parts(path: Path, raw: dict, robot, within: tuple[Path, ...]) -> Choreography:
    """The parts of a parts file played in turn (see the module docstring)."""
    reader = FileReader(path, robot)
    parts = raw["parts"]
    if not isinstance(parts, list) or not parts:
        raise reader.fail("'parts' must list choreography files")
    gap = reader.number(raw.get("gap", 1.0), "'gap'")
    if not gap > 0:
        raise reader.fail(f"'gap' must be a positive number of seconds, got {gap!r}")
    whole: Choreography | None = None
    for i, entry in enumerate(parts):
        part = _part_entry(reader, i, entry)
        try:
            resolved, is_file = part.path.resolve(), part.path.is_file()
        except (OSError, ValueError) as exc:  # a NUL character, a name too long
            raise reader.fail(f"not a usable file name ({exc})") from None
        if resolved in within:
            raise reader.fail("a part cannot be the file itself" if resolved == within[-1] else
                              "it includes a file that includes it (a cycle of parts)")
        if not is_file:
            raise reader.fail(f"no such choreography file {str(part.path)!r}")
        loaded = _load(part.path, robot, within)
        own_start = loaded.times[0]
        if part.initial_phase is not None:
            loaded = _from_phase(loaded, part.initial_phase, reader)
        if part.time_offset is None:
            loaded = _scaled(loaded, part.play_speed, loaded.times[0] if whole else own_start)
            whole = loaded if whole is None else concatenate([whole, loaded], gap, name=whole.name)
        else:
            loaded = _scaled(loaded, part.play_speed, part.time_offset)
            whole = loaded if whole is None else _after(whole, loaded, reader)
    return replace(whole, name=str(raw.get("name") or path.stem), source=path)


def _part_entry(reader: FileReader, i: int, entry) -> _Part:
    """A `parts` entry, validated: a file name, or a mapping of PART_KEYS (reader.where names it)."""
    folder = reader.path.parent
    reader.where = f"part {i}: "
    if isinstance(entry, str) and entry:
        reader.where = f"part {i} ({entry}): "
        return _Part(folder / entry)
    if not isinstance(entry, dict):
        raise reader.fail("must be a file name or a mapping with 'file'")
    unknown = [k for k in entry if k not in PART_KEYS]
    if unknown:
        raise reader.fail(f"unknown key {unknown[0]!r} (expected {', '.join(PART_KEYS)})")
    names = [entry[k] for k in ("file", "filename") if k in entry]
    if len(names) != 1 or not isinstance(names[0], str) or not names[0]:
        raise reader.fail("needs one file name ('file' or 'filename')")
    reader.where = f"part {i} ({names[0]}): "

    def seconds(key: str) -> float | None:
        return reader.number(entry[key], key) if key in entry else None

    speed = seconds("play_speed")
    if speed is not None and not speed > 0:
        raise reader.fail(f"play_speed must be positive, got {speed:g}")
    return _Part(folder / names[0], seconds("time_offset"), 1.0 if speed is None else speed, seconds("initial_phase"))


def _rows(c: Choreography, rows) -> Choreography:
    return replace(c, **{a: getattr(c, a)[rows] for a in ARRAYS})


def _from_phase(c: Choreography, phase: float, reader: FileReader) -> Choreography:
    """`c` from time `phase` [s] on: the key frames after it, after the pose at `phase` (a key frame
    added there, interpolated as the reference motion interpolates) unless a key frame is there."""
    if not c.times[0] <= phase < c.times[-1]:
        raise reader.fail(f"initial_phase {phase:g} s is outside its key frames ({c.times[0]:g} to "
                          f"{c.times[-1]:g} s, the last excluded)")
    k = int(np.searchsorted(c.times, phase, side="right")) - 1  # times[k] <= phase < times[k + 1]
    out = _rows(c, slice(k, None))
    transition = np.concatenate([[0.0], out.transition[1:]])  # a copy: `out` shares c's arrays
    if phase > c.times[k]:
        length = c.transition[k + 1]
        s = float(np.clip((phase - (c.times[k + 1] - length)) / length, 0.0, 1.0))
        transition[1] = min(length, c.times[k + 1] - phase)

        def at_phase(a: str) -> np.ndarray:
            v = getattr(c, a)
            return slerp(v[k], v[k + 1], s)[0] if a.endswith("quat") else v[k] + s * (v[k + 1] - v[k])

        cut = {a: at_phase(a) for a in ("base_pos", "base_quat", "joints", "foot_pos", "foot_quat")}
        cut["times"] = phase
        kinds = c.interval_kinds()[k]  # the contact over the interval, at a time inside it
        cut["contact"] = c.contact[k] if s == 0.0 else kinds != "free"  # still at key frame k, or moving
        cut["kind"] = c.kind[k] if s == 0.0 else kinds
        for a in ("surface_point", "surface_normal", "friction"):
            cut[a] = getattr(c, a)[k]
        out = replace(out, **{a: np.concatenate([[v], getattr(out, a)[1:]]) for a, v in cut.items()})
    return replace(out, transition=transition, notes=out.notes + [f"{reader.where}played from its t = {phase:g} s"])


def _scaled(c: Choreography, speed: float, start: float) -> Choreography:
    """`c` played at `speed`, its first key frame at time `start` [s]."""
    if speed == 1.0 and start == c.times[0]:
        return c
    return replace(c, times=start + (c.times - c.times[0]) / speed, transition=c.transition / speed)


def _after(whole: Choreography, part: Choreography, reader: FileReader) -> Choreography:
    """`part`, at its own times and world poses, after `whole`: one interpolated interval between
    them, or, where it starts when `whole` ends, its first key frame in place of whole's last."""
    end = whole.times[-1]
    if part.times[0] < end - SAME_TIME:
        raise reader.fail(f"starts at {part.times[0]:g} s, before the parts before it end ({end:g} s)")
    notes = whole.notes + part.notes
    if part.times[0] <= end + SAME_TIME:
        into = min(whole.transition[-1], part.times[0] - whole.times[-2])  # within the interval it now ends
        whole = _rows(whole, slice(None, -1))
        notes.append(f"{reader.where}starts where the parts before it end ({end:g} s): its first key frame replaces "
                     "their last")
    else:
        into = part.times[0] - end
    part = replace(part, transition=np.concatenate([[into], part.transition[1:]]))
    return replace(whole, notes=notes, **{a: np.concatenate([getattr(whole, a), getattr(part, a)]) for a in ARRAYS})
