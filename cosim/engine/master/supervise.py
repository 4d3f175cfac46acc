"""Running a run's FMUs in a supervised child process, so that foreign code that hangs or crashes
(a spin, SIGSEGV, ``abort()``, ``exit()``) cannot take the caller with it.

The parent builds the plan, extracts the FMUs and moves the recording into shared memory
(:meth:`~.recording.Recording.share`), then forks.  The child loads, initializes, steps and tears
down, as in process; before every FMI call it publishes which call is in progress in a small shared
record, the :class:`Board` (one store of an integer per call; the current communication point is the
loop's own ``c_double``, placed on the board).  The parent only watches: it forwards a stop request
(a signal it received) to the child through the board, kills the child when it does not come back
within :data:`GRACE` seconds (a call that never returns) or when a call takes longer than
``call_timeout``, and after the child has ended, however it ended, reads the rows it recorded from
the shared recording.  What the child reports (its log, its failure, its steps) comes through a pipe
in two frames: ``"loop"`` before teardown and ``"end"`` after it, so a crash in teardown still leaves
a complete result.  POSIX only (``os.fork``).
"""

from __future__ import annotations

import ctypes
import mmap
import os
import pickle
import select
import signal
import struct
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from ..fmi import RAW_NAMES

__all__ = ["Board", "SharedHalt", "Supervised", "supervise", "available", "batch_call_timeout",
           "BATCH_CALL_TIMEOUT", "CALLS", "GRACE", "LOAD", "INIT",
           "LOOP", "TEARDOWN", "DONE"]

#: Seconds a stop request (SIGINT/SIGTERM) waits for the child to stop at a step boundary before
#: the child is killed inside the call it is stuck in.
GRACE = 2.0
#: Seconds between two looks of the parent at the child.
POLL = 0.05
#: Calls the board can name, per component (the code is ``unit index * len(CALLS) + position``).
CALLS = ("call", "load", "fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
         "fmi2ExitInitializationMode", "fmi2SetString", *RAW_NAMES, "fmi2Terminate", "fmi2FreeInstance")
_CALL = {c: i for i, c in enumerate(CALLS)}
#: Phases of the child, as published on the board.
LOAD, INIT, LOOP, TEARDOWN, DONE = range(5)
_SIGNALS = {int(signal.SIGINT): "SIGINT", int(signal.SIGTERM): "SIGTERM"}


#: Call timeout [s] of batch runs (campaign, compare, verify): generous, since the slowest call of
#: the project's FMUs takes milliseconds; it is there so that one hung FMU cannot hold a study forever.
BATCH_CALL_TIMEOUT = 600.0


def batch_call_timeout() -> float | None:
    """:data:`BATCH_CALL_TIMEOUT`, or ``COSIM_CALL_TIMEOUT`` [s] from the environment (0: no limit).

    Raises
    ------
    ValueError
        If the variable is set to something that is not a number of seconds >= 0.
    """
    text = os.environ.get("COSIM_CALL_TIMEOUT", "").strip()
    if not text:
        return BATCH_CALL_TIMEOUT
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not (v >= 0 and v != float("inf")):
        raise ValueError(f"COSIM_CALL_TIMEOUT = {text!r} must be a number of seconds (0: no limit)")
    return v or None


def available() -> bool:
    """Whether this platform can supervise (it needs ``os.fork``)."""
    return hasattr(os, "fork")


class Board:
    """The shared record of what the child is doing, in an anonymous shared memory page.

    Integers: ``code`` (the call in progress, -1 none), ``phase``, ``halt`` (the signal number
    asked to stop with, 0 none); ``tv`` is the current communication point [s], written by the
    loop itself.
    """

    def __init__(self, units: Sequence[str]):
        self.units = list(units)
        self._mm = mmap.mmap(-1, mmap.PAGESIZE)
        self.ints = (ctypes.c_int64 * 4).from_buffer(self._mm)
        self.tv = ctypes.c_double.from_buffer(self._mm, 32)
        self.ints[0] = -1

    def code(self, unit: int, call: str) -> int:
        """The code of ``call`` on unit number ``unit``."""
        return unit * len(CALLS) + _CALL.get(call, 0)

    def publish(self, unit: int, call: str) -> None:
        self.ints[0] = unit * len(CALLS) + _CALL.get(call, 0)

    @property
    def phase(self) -> int:
        return int(self.ints[1])

    @phase.setter
    def phase(self, value: int) -> None:
        self.ints[1] = value

    def in_progress(self) -> tuple[str, str] | None:
        """``(component, call)`` last published, None if none was."""
        c = int(self.ints[0])
        if c < 0:
            return None
        return self.units[c // len(CALLS)], CALLS[c % len(CALLS)]

    def publishing(self, unit: int, functions: dict[str, Callable[..., int]]) -> dict[str, Callable[..., int]]:
        """``functions`` (the raw FMI functions of the loop), each publishing its code first."""
        ints = self.ints

        def wrap(f: Callable[..., int], code: int) -> Callable[..., int]:
            def call(*a, _f=f, _c=code, _i=ints):
                _i[0] = _c
                return _f(*a)

            return call

        return {name: wrap(f, self.code(unit, name)) for name, f in functions.items()}


class SharedHalt:
    """The child's view of a stop request: :attr:`reason` reads the board (duck-types :class:`~.halt.Halt`)."""

    __slots__ = ("_ints",)

    def __init__(self, board: Board):
        self._ints = board.ints

    @property
    def reason(self) -> str | None:
        s = self._ints[2]
        return _SIGNALS.get(int(s), f"signal {s}") if s else None

    def request(self, reason: str) -> None:
        if not self._ints[2]:
            self._ints[2] = getattr(signal, reason, 0) or -1

    def __bool__(self) -> bool:
        return bool(self._ints[2])


@dataclass
class Supervised:
    """How the child ended, as the parent saw it.

    Attributes
    ----------
    frames
        What the child reported: ``{"loop": {...}, "end": {...}}``, each present only if sent.
    exit_code, signal_name
        The child's exit status, or the name of the signal that ended it.
    killed
        None, ``"halt"`` (killed inside a call after a stop request) or ``"timeout"``.
    component, call, time, phase
        The call in progress when the child ended or was killed, the communication point [s]
        and the phase; ``component`` is None if no call was published.
    waited
        For ``killed == "timeout"``: the call timeout that ran out [s].
    """

    frames: dict[str, Any] = field(default_factory=dict)
    exit_code: int | None = None
    signal_name: str | None = None
    killed: str | None = None
    component: str | None = None
    call: str | None = None
    time: float = 0.0
    phase: int = LOAD
    waited: float = 0.0

    @property
    def clean(self) -> bool:
        """The child sent both frames and exited 0 by itself."""
        return self.killed is None and self.exit_code == 0 and "end" in self.frames

    def how(self) -> str:
        """How the child ended, in words."""
        if self.killed == "timeout":
            return f"did not return within {self.waited:g} s (call timeout); the process running the FMUs was killed"
        if self.killed == "halt":
            return "did not return after the stop request; the process running the FMUs was killed"
        if self.signal_name is not None:
            return f"the process running the FMUs was killed by {self.signal_name}"
        return f"the process running the FMUs exited with status {self.exit_code}"


def _send(fd: int, kind: str, payload: Any) -> None:
    data = pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)
    data = struct.pack("<Q", len(data)) + data
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _frames(buf: bytes) -> dict[str, Any]:
    out: dict[str, Any] = {}
    i = 0
    while i + 8 <= len(buf):
        (n,) = struct.unpack_from("<Q", buf, i)
        if i + 8 + n > len(buf):
            break  # the child died while writing this one
        try:
            kind, payload = pickle.loads(buf[i + 8:i + 8 + n])
        except Exception:  # a frame the parent cannot read is as good as none
            break
        out[kind] = payload
        i += 8 + n
    return out


def _die_with_parent() -> None:
    """Linux: the child gets SIGKILL when the parent dies, so a spinning FMU is never orphaned."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def supervise(board: Board, halt: Any, call_timeout: float | None,
              child: Callable[[Callable[[str, Any], None]], None]) -> Supervised:
    """Run ``child(send)`` in a forked process, watched as the module docstring says.

    Parameters
    ----------
    board
        The shared record the child publishes to (created before the fork).
    halt
        The parent's stop request (:class:`~.halt.Halt`); once it has a reason, the child is asked to stop.
    call_timeout
        Seconds a call may take before the child is killed; None: no limit.
    child
        The child's work; ``send(kind, payload)`` reports a picklable payload to the parent.

    Returns
    -------
    Supervised
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()  # else the child would write the parent's pending output a second time
        except (OSError, ValueError):
            pass
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code
        code = 0
        try:
            os.close(r)
            # the parent decides about stopping; Ctrl-C reaches the whole process group
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            _die_with_parent()
            child(lambda kind, payload: _send(w, kind, payload))
        except BaseException:  # noqa: BLE001 - reported by the missing frame and the status
            code = 70
        finally:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(code)
    os.close(w)
    out = Supervised()
    buf = bytearray()
    last = None
    since = time.monotonic()
    asked = None
    status: int | None = None
    try:
        while status is None:
            ready, _, _ = select.select([r], [], [], POLL)
            if ready:
                chunk = os.read(r, 1 << 16)
                if chunk:
                    buf += chunk
                    continue
            # EOF, or nothing for a while: look at the child itself (a process the FMU started may
            # hold the pipe open after the child is gone)
            wpid, st = os.waitpid(pid, 0 if ready else os.WNOHANG)
            if wpid == pid:
                status = st
                break
            now = time.monotonic()
            if halt is not None and getattr(halt, "reason", None) and asked is None:
                board.ints[2] = int(getattr(signal, str(halt.reason), 0)) or -1
                asked = now
            state = (int(board.ints[0]), int(board.ints[1]), board.tv.value)
            if state != last:
                last, since = state, now
            if out.killed is None:
                if asked is not None and now - asked > GRACE:
                    out.killed = "halt"
                elif call_timeout is not None and board.phase < DONE and now - since > call_timeout:
                    out.killed, out.waited = "timeout", call_timeout
                if out.killed is not None:
                    _snapshot(out, board)
                    os.kill(pid, signal.SIGKILL)
        while True:  # what the child wrote just before it ended
            ready, _, _ = select.select([r], [], [], 0)
            chunk = os.read(r, 1 << 16) if ready else b""
            if not chunk:
                break
            buf += chunk
    except BaseException:  # e.g. KeyboardInterrupt of a caller that passed no halt: the child goes too
        if status is None:
            os.kill(pid, signal.SIGKILL)
        raise
    finally:
        os.close(r)
        if status is None:
            _, status = os.waitpid(pid, 0)
    if out.component is None and out.killed is None:
        _snapshot(out, board)
    if os.WIFSIGNALED(status):
        try:
            out.signal_name = signal.Signals(os.WTERMSIG(status)).name
        except ValueError:
            out.signal_name = f"signal {os.WTERMSIG(status)}"
    else:
        out.exit_code = os.WEXITSTATUS(status)
    out.frames = _frames(bytes(buf))
    return out


def _snapshot(out: Supervised, board: Board) -> None:
    where = board.in_progress()
    if where is not None:
        out.component, out.call = where
    out.time = board.tv.value
    out.phase = board.phase
