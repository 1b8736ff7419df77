"""Stopping on a signal (Ctrl-C, SIGTERM) at a safe point.

A signal handler that raises KeyboardInterrupt can fire anywhere, including inside a CasADi call,
whose argument conversion swallows Python exceptions: the interrupt is then lost. So the handler
also records the request, and long loops (the dance) poll `raise_if_requested` once a cycle, where
an interrupt stops them cleanly and they keep what they logged."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

_requested = threading.Event()
_last_signal: list[int] = [signal.SIGINT]  # the signal of the latest request (Ctrl-C when none came)


def raise_if_requested() -> None:
    """Raise KeyboardInterrupt if a stop was requested since the last one was taken."""
    if _requested.is_set():
        _requested.clear()
        raise KeyboardInterrupt


def exit_code() -> int:
    """The shell's exit code of a command stopped by the latest signal: 128 + its number (130 for Ctrl-C,
    143 for SIGTERM)."""
    return 128 + int(_last_signal[0])


def taken() -> None:
    """The caller has handled an interrupt: forget a request it raised."""
    _requested.clear()


@contextlib.contextmanager
def on_signals(*signums: int) -> Iterator[None]:
    """While inside: each of `signums` (default SIGINT and SIGTERM) requests a stop and raises
    KeyboardInterrupt. Main thread only (elsewhere a no-op); the previous handlers come back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def request(signum, frame):
        _last_signal[0] = signum
        _requested.set()
        raise KeyboardInterrupt

    signums = signums or (signal.SIGINT, signal.SIGTERM)
    _last_signal[0] = signal.SIGINT
    previous = {s: signal.signal(s, request) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _requested.clear()
