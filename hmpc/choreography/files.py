"""Reading a user's choreography file: YAML parsed with one-line errors, and the validation helpers
(numbers, vectors, rotation matrices) every reader of a choreography format shares."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from hmpc.errors import InputError
from hmpc.rotations import rotation_error

ROTATION_TOL = 1e-6


def read_yaml(path: Path, what: str):
    """YAML of a user file, with every failure as one-line InputError."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, f"no such {what} file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from None
    if not data.strip():
        raise InputError(path, "the file is empty")
    if b"\0" in data:
        raise InputError(path, "not a text file (binary data)")
    try:
        return yaml.safe_load(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (not UTF-8)") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or "syntax error"
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise InputError(path, f"YAML syntax error: {problem}{where}") from None


class FileReader:
    """Validation of a user file for a robot: every problem is an InputError naming the file
    and where in it (`where`, e.g. "key frame 3 (t = 1.2 s): ")."""

    def __init__(self, path: Path, robot):
        self.path, self.robot = path, robot
        self.where = ""

    def fail(self, problem: str) -> InputError:
        return InputError(self.path, f"{self.where}{problem}")

    def number(self, value, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{what} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(f"{what} is {value} (NaN or inf)")
        return float(value)

    def vector(self, value, n: int, what: str) -> np.ndarray:
        if not isinstance(value, (list, tuple)):
            raise self.fail(f"{what} must be a list of {n} numbers")
        if len(value) != n:
            raise self.fail(f"{what} has {len(value)} numbers, expected {n}")
        return np.array([self.number(v, what) for v in value])

    def rotation_matrix(self, value, what: str) -> np.ndarray:
        """A 3x3 rotation from 9 numbers, row-major, within ROTATION_TOL."""
        rot = self.vector(value, 9, what).reshape(3, 3)
        err = float(rotation_error(rot))
        if err > ROTATION_TOL:
            raise self.fail(f"{what} is not a rotation matrix (error {err:.3g}, tolerance 1e-6)")
        return rot


