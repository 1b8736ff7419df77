"""Reading a user's choreography file: YAML parsed with one-line errors, and the validation helpers
(numbers, vectors, rotation matrices) every reader of a choreography format shares.

Rotation matrices: within ROTATION_TOL (1e-6) of a rotation they are taken as they are; within
ROTATION_PROJECT_TOL (1e-3), as written with few significant digits, they are replaced by the
nearest rotation (the orthogonal polar factor, det +1), with a note; beyond that they are refused."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from hmpc.errors import InputError
from hmpc.rotations import rotation_error

ROTATION_TOL = 1e-6  # a rotation matrix or quaternion this close to one is taken as it is
ROTATION_PROJECT_TOL = 1e-3  # a rotation matrix this close to one is projected onto the nearest rotation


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
    except RecursionError:
        raise InputError(path, "YAML error: nested too deeply") from None
    except (ValueError, TypeError, AttributeError, OverflowError) as exc:  # PyYAML's constructors, e.g. a date
        raise InputError(path, f"YAML error: a value cannot be read ({exc})") from None  # 2001-13-01 or !!int x


class FileReader:
    """Validation of a user file for a robot: every problem is an InputError naming the file
    and where in it (`where`, e.g. "key frame 3 (t = 1.2 s): ")."""

    def __init__(self, path: Path, robot):
        self.path, self.robot = path, robot
        self.where = ""
        self.notes: list[str] = []
        self.projected: list[float] = []  # errors of the rotation matrices projected onto rotations

    def fail(self, problem: str) -> InputError:
        return InputError(self.path, f"{self.where}{problem}")

    def number(self, value, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{what} must be a number, got {short_repr(value)}")
        if isinstance(value, int) and not -1e300 < value < 1e300:
            raise self.fail(f"{what} is too large ({short_repr(value)})")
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
        """A 3x3 rotation from 9 numbers, row-major: as given within ROTATION_TOL, projected onto
        the nearest rotation within ROTATION_PROJECT_TOL (counted in `projected`)."""
        rot = self.vector(value, 9, what).reshape(3, 3)
        with np.errstate(all="ignore"):
            err = float(rotation_error(rot))
        if err <= ROTATION_TOL:
            return rot
        if not err <= ROTATION_PROJECT_TOL:  # NaN too (overflow of huge entries)
            raise self.fail(f"{what} is not a rotation matrix (error {err:.3g}, tolerance {ROTATION_PROJECT_TOL:g})")
        self.projected.append(err)
        return nearest_rotation(rot)

    def projection_note(self) -> list[str]:
        """The note on the rotation matrices projected onto rotations, if any."""
        if not self.projected:
            return []
        return [f"{len(self.projected)} rotation matrices off orthonormal by {ROTATION_TOL:g} to "
                f"{ROTATION_PROJECT_TOL:g} (largest error {max(self.projected):.3g}): projected onto the nearest "
                "rotation"]


def short_repr(value, limit: int = 60) -> str:
    """repr of a value of a user file, cut to `limit` characters (an error message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def nearest_rotation(rot: np.ndarray) -> np.ndarray:
    """The rotation nearest to a 3x3 matrix in the Frobenius norm: U diag(1, 1, det(U V^T)) V^T of its
    singular value decomposition U S V^T (the orthogonal polar factor, with det +1)."""
    u, _, vt = np.linalg.svd(rot)
    d = np.ones(3)
    d[2] = np.sign(np.linalg.det(u @ vt)) or 1.0
    return (u * d) @ vt
