"""Errors that the command line reports as bad input (exit code 2)."""

from __future__ import annotations

import os
from pathlib import Path


class InputError(Exception):
    """Bad user input: a file that is missing, malformed or physically impossible.

    Its text is one line naming the file (when there is one) and the problem.
    """

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else str(path)
        self.problem = " ".join(str(problem).split())
        super().__init__(f"{self.path}: {self.problem}" if self.path else self.problem)


def output_folder(path: str | Path) -> Path:
    """`path` as a folder a command writes into, created where missing: checked before the work starts,
    so a bad --out costs nothing. An InputError names it where it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(path, "exists and is not a folder") from None
    except OSError as exc:
        raise InputError(path, f"cannot create the output folder: {exc.strerror}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(path, "the output folder is not writable")
    return path
