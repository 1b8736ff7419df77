"""Errors that the command line reports as bad input (exit code 2)."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input: a file that is missing, malformed or physically impossible.

    Its text is one line naming the file (when there is one) and the problem.
    """

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else str(path)
        self.problem = " ".join(str(problem).split())
        super().__init__(f"{self.path}: {self.problem}" if self.path else self.problem)
