"""Run the `hmpc` command line from the tests.

`hmpc(*args)` runs `hmpc.cli.main` in the test process (no new interpreter re-importing casadi, pinocchio and
MuJoCo, about 1-2 s a call): what a command prints, its JSON and its exit code are what a user gets, for the
process boundary is not what those tests check. `hmpc_process(*args)` runs `python -m hmpc` in a subprocess as a
user does; use it where the process *is* the subject: the entry point itself, signals (Ctrl-C, SIGTERM), that no
traceback reaches the terminal, behaviour that depends on the environment the process starts with, and commands
that change process-global state the in-process runner does not restore.

The in-process runner captures at the file-descriptor level (output of C libraries on fd 1 / 2 is caught too, as
a subprocess's pipe would), and restores after every call: the working directory, the environment variables, the
SIGINT / SIGTERM handlers, the thread switch interval and the root logger's handlers and level. It fails the test
if a command switched matplotlib's backend or left a non-daemon thread running (a process would not exit): such a
test belongs in `hmpc_process`. Module-level caches (loaded robots, compiled C) persist between calls, as they do
between the calls of a script.
"""

from __future__ import annotations

import ctypes
import io
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from typing import BinaryIO

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_LIBC = ctypes.CDLL(None)  # this process's C library (fflush)


@dataclass
class Result:
    """What a command run left: its exit code and everything it printed on stdout and stderr."""

    code: int
    stdout: str
    stderr: str

    @property
    def json(self) -> dict:
        return json.loads(self.stdout)


def hmpc(*args: object, cwd: str | os.PathLike | None = None) -> Result:
    """`hmpc ARGS` (each argument str()-ed) in this process, from `cwd` if given: `hmpc.cli.main`'s return value,
    or the code of a SystemExit (argparse's --help and usage errors), with fd-level stdout and stderr."""
    from hmpc.cli import main  # imported before the state is saved: its import-time defaults (MUJOCO_GL) stay

    argv = [str(a) for a in args]
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        with _process_state_restored(), ExitStack() as fds:
            fds.enter_context(_fd_captured(1, "stdout", out))
            fds.enter_context(_fd_captured(2, "stderr", err))
            if cwd is not None:
                os.chdir(cwd)
            try:
                code = main(argv)
            except SystemExit as exc:
                code = _exit_code(exc)
        return Result(code, _read(out), _read(err))


def hmpc_process(*args: object, timeout: float = 600.0, cwd: str | os.PathLike | None = None,
                 env: dict[str, str] | None = None) -> Result:
    """`python -m hmpc ARGS` in a subprocess (this interpreter), with `env` as its whole environment if given."""
    proc = subprocess.run(_command(args), capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)
    return Result(proc.returncode, proc.stdout, proc.stderr)


def hmpc_signalled(sig: int, after: str, *args: object, timeout: float = 600.0) -> Result:
    """`python -m hmpc ARGS` in a subprocess, sent signal `sig` once a line of its stderr contains `after`; killed
    after `timeout` seconds."""
    with subprocess.Popen(_command(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        watchdog = threading.Timer(timeout, proc.kill)
        watchdog.start()
        try:
            seen = []
            for line in proc.stderr:
                seen.append(line)
                if after in line:
                    proc.send_signal(sig)
                    break
            out, err = proc.communicate(timeout=timeout)
        finally:
            watchdog.cancel()
            proc.kill()  # no-op after it exited
    return Result(proc.returncode, out, "".join(seen) + err)


def assert_bad_input(result: Result, *fragments: str) -> None:
    """Exit code 2, one line on stderr naming what is wrong, no traceback."""
    assert result.code == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def _command(args: tuple) -> list[str]:
    return [sys.executable, "-m", "hmpc", *map(str, args)]


def _exit_code(exc: SystemExit) -> int:
    """The status a process exiting with `exc` reports: None is 0, a message is printed and gives 1."""
    if exc.code is None or isinstance(exc.code, int):
        return exc.code or 0
    print(exc.code, file=sys.stderr)
    return 1


def _read(file: BinaryIO) -> str:
    file.seek(0)
    return file.read().decode("utf-8", errors="replace")


@contextmanager
def _fd_captured(fd: int, name: str, file: BinaryIO) -> Iterator[None]:
    """Point file descriptor `fd` and sys.<name> (unbuffered, on that descriptor: Python's and C's writes keep
    their order) at `file`; put both back afterwards."""
    previous = getattr(sys, name)
    previous.flush()
    saved = os.dup(fd)
    os.dup2(file.fileno(), fd)
    stream = io.TextIOWrapper(open(fd, "wb", buffering=0, closefd=False), encoding="utf-8", errors="replace",
                              write_through=True)
    setattr(sys, name, stream)
    try:
        yield
    finally:
        stream.flush()
        _LIBC.fflush(None)  # C stdio buffers, which a process would flush at exit
        setattr(sys, name, previous)
        os.dup2(saved, fd)
        os.close(saved)


@contextmanager
def _process_state_restored() -> Iterator[None]:
    """Restore what a command may change in the process (see the module docstring), and fail where it changed
    what cannot be put back here."""
    cwd, environ = os.getcwd(), dict(os.environ)
    handlers = {s: signal.getsignal(s) for s in SIGNALS}
    switch = sys.getswitchinterval()
    root = logging.getLogger()
    log_handlers, log_level = list(root.handlers), root.level
    backend = _matplotlib_backend()
    threads = set(threading.enumerate())
    try:
        yield
    finally:
        os.chdir(cwd)
        for key in set(os.environ) - set(environ):
            del os.environ[key]
        os.environ.update(environ)
        for s, handler in handlers.items():
            signal.signal(s, handler)
        sys.setswitchinterval(switch)
        root.handlers[:] = log_handlers
        root.setLevel(log_level)
    expected = _matplotlib_backend(original=True) if backend is None else backend  # imported by the command
    assert _matplotlib_backend() == expected, "the command switched matplotlib's backend: run it by hmpc_process"
    left = [t.name for t in threading.enumerate() if t not in threads and t.is_alive() and not t.daemon]
    assert not left, f"the command left threads running ({left}): a process would not exit; use hmpc_process"


def _matplotlib_backend(original: bool = False) -> object:
    """matplotlib's backend setting as it stands (a raw read: an automatic one is not resolved), or with
    `original` as its import left it; None before matplotlib is imported."""
    mpl = sys.modules.get("matplotlib")
    if mpl is None:
        return None
    return dict.__getitem__(mpl.rcParamsOrig if original else mpl.rcParams, "backend")
