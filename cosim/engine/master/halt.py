"""Stopping a run early, on request: :class:`Halt` and :func:`stop_on_signals`.

The generated loop looks at ``halt.reason`` before every macro-step; a
signal handler (or another thread) sets it, and the run ends at the next step
with everything recorded so far (``Result.interrupted`` holds the reason).
"""

from __future__ import annotations

import contextlib
import signal
from typing import Iterator, Sequence

__all__ = ["Halt", "stop_on_signals", "EXIT_STATUS"]

#: Exit status of a process stopped by a signal, by convention 128 + signal number.
EXIT_STATUS = {"SIGINT": 128 + signal.SIGINT, "SIGTERM": 128 + signal.SIGTERM}


class Halt:
    """A request to stop: ``reason`` is None until :meth:`request` is called."""

    __slots__ = ("reason",)

    def __init__(self):
        self.reason: str | None = None

    def request(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason

    def __bool__(self) -> bool:
        return self.reason is not None


@contextlib.contextmanager
def stop_on_signals(halt: Halt, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[Halt]:
    """While inside, SIGINT and SIGTERM request ``halt`` instead of killing the process.

    The previous handlers come back on exit.  Only the main thread can set
    signal handlers; elsewhere this does nothing.
    """
    old = {}
    try:
        for s in signals:
            old[s] = signal.signal(s, lambda num, frame: halt.request(signal.Signals(num).name))
    except ValueError:  # not the main thread
        pass
    try:
        yield halt
    finally:
        for s, h in old.items():
            signal.signal(s, h)
