"""Stopping on a signal (Ctrl-C, SIGTERM) at a safe point.

A signal handler that raises KeyboardInterrupt can fire anywhere, including inside a CasADi call,
whose argument conversion then loses the exception or turns it into a SystemError. So a long loop
(the dance) declares itself with `polling()`: while it runs, a signal only records the request, and
the loop calls `raise_if_requested` once a cycle, where an interrupt stops it cleanly and it keeps
what it logged. Outside such a loop a signal raises KeyboardInterrupt at once, as Python's own
handler does."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

_requested = threading.Event()
_polling = [0]  # how many polling loops are running
_last_signal = [int(signal.SIGINT)]  # the signal of the latest request (Ctrl-C when none came)


def raise_if_requested() -> None:
    """Raise KeyboardInterrupt if a stop was requested since the last one was taken."""
    if _requested.is_set():
        _requested.clear()
        raise KeyboardInterrupt


def exit_code() -> int:
    """The shell's exit code of a command stopped by the latest signal: 128 + its number (130 for Ctrl-C,
    143 for SIGTERM)."""
    return 128 + _last_signal[0]


@contextlib.contextmanager
def polling() -> Iterator[None]:
    """While inside, a signal only requests a stop: the caller polls `raise_if_requested` at safe points."""
    _polling[0] += 1
    try:
        yield
    finally:
        _polling[0] -= 1


@contextlib.contextmanager
def on_signals(*signums: int) -> Iterator[None]:
    """While inside: each of `signums` (default SIGINT and SIGTERM) requests a stop, and raises
    KeyboardInterrupt unless a polling loop runs. Main thread only (elsewhere a no-op); the previous
    handlers come back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def request(signum, frame):
        _last_signal[0] = int(signum)
        _requested.set()
        if not _polling[0]:
            raise KeyboardInterrupt

    signums = signums or (signal.SIGINT, signal.SIGTERM)
    _last_signal[0] = int(signal.SIGINT)
    _requested.clear()
    previous = {s: signal.signal(s, request) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _requested.clear()
