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
the shared recording.  What the child reports (its failure, its steps) comes through a pipe
in two frames: ``"loop"`` before teardown and ``"end"`` after it, so a crash in teardown still leaves
a complete result; each message an FMU logs is streamed as it is logged, so a crash keeps the last words.  POSIX only (``os.fork``).
"""

from __future__ import annotations

import ctypes
import logging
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

from ..errors import CosimError
from ..fmi import RAW_NAMES, FmuUnreadable, LogSink, extracted_fmu
from .recording import Result

__all__ = ["Board", "SharedHalt", "Supervised", "supervise", "run_supervised", "available", "batch_call_timeout",
           "BATCH_CALL_TIMEOUT", "CALLS", "GRACE", "LOAD", "INIT",
           "LOOP", "TEARDOWN", "DONE"]

log = logging.getLogger(__name__)

#: Seconds a stop request (SIGINT/SIGTERM) waits for the child to stop at a step boundary before
#: the child is killed inside the call it is stuck in.
GRACE = 2.0
#: Seconds between two looks of the parent at the child.
POLL = 0.05
#: Calls the board can name, per component (the code is ``unit index * len(CALLS) + position``).
_FMI3_TYPES = ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
               "Boolean", "String")
CALLS = ("call", "load", "fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
         "fmi2ExitInitializationMode", "fmi2SetString", *RAW_NAMES, "fmi2Terminate", "fmi2FreeInstance",
         "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
         "fmi3InstantiateCoSimulation", "fmi3EnterInitializationMode", "fmi3ExitInitializationMode",
         "fmi3EnterStepMode", "fmi3DoStep", *(f"fmi3Get{t}" for t in _FMI3_TYPES),
         *(f"fmi3Set{t}" for t in _FMI3_TYPES), "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
         "fmi3Terminate", "fmi3FreeInstance")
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
        #: the same integers through a memoryview, whose store is cheaper than the ctypes array's
        #: (about 30 ns of the publishing wrapper's 170 ns, on every FMI call of the loop)
        self._codes = memoryview(self._mm).cast("q")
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
        ints = self._codes

        def wrap(f: Callable[..., int], code: int) -> Callable[..., int]:
            def call(*a, _f=f, _c=code, _i=ints):
                _i[0] = _c
                return _f(*a)

            # what the generated loop inlines instead of calling the wrapper (codegen.published)
            call.published = (f, code, ints)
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
    #: ``(instance name, LogMessage)`` of every message the child's FMUs logged, in order, as streamed
    logs: list = field(default_factory=list)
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


class _Frames:
    """The frames read so far from the child's pipe, parsed as they complete: the last frame of each
    kind, and every ``"log"`` frame (one FMU message each, streamed so that a crash keeps them)."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.at = 0
        self.last: dict[str, Any] = {}
        self.logs: list[tuple[str, Any]] = []
        self.broken = False

    def feed(self, chunk: bytes) -> list[tuple[str, Any]]:
        """Add ``chunk``; the frames it completed, in order."""
        self.buf += chunk
        new = []
        while not self.broken and self.at + 8 <= len(self.buf):
            (n,) = struct.unpack_from("<Q", self.buf, self.at)
            if self.at + 8 + n > len(self.buf):
                break  # not complete yet (or the child died while writing it)
            try:
                kind, payload = pickle.loads(self.buf[self.at + 8:self.at + 8 + n])
            except Exception:  # a frame the parent cannot read is as good as none, and so is what follows
                self.broken = True
                break
            self.at += 8 + n
            if kind == "log":
                self.logs.append(payload)
            else:
                self.last[kind] = payload
                new.append((kind, payload))
        if self.at > 1 << 20:  # keep the buffer small when many messages stream through
            del self.buf[:self.at]
            self.at = 0
        return new


def _die_with_parent() -> None:
    """Linux: the child gets SIGKILL when the parent dies, so a spinning FMU is never orphaned."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def supervise(board: Board, halt: Any, call_timeout: float | None,
              child: Callable[[Callable[[str, Any], None]], None],
              on_frame: Callable[[str, Any], None] | None = None) -> Supervised:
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
    on_frame
        Called in this process as ``on_frame(kind, payload)`` with each frame as soon as it has
        arrived, while the child goes on (the master writes a run's files before the child's
        teardown); it must not raise.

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
    frames = _Frames()
    last = None
    since = time.monotonic()
    asked = None
    seen: set[str] = set()
    status: int | None = None
    try:
        while status is None:
            ready, _, _ = select.select([r], [], [], POLL)
            if ready:
                chunk = os.read(r, 1 << 16)
                if chunk:
                    for kind, payload in frames.feed(chunk):
                        if on_frame is not None and kind not in seen:
                            seen.add(kind)
                            on_frame(kind, payload)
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
            frames.feed(chunk)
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
    out.frames, out.logs = frames.last, frames.logs
    if on_frame is not None:
        for kind, payload in out.frames.items():
            if kind not in seen:
                on_frame(kind, payload)
    return out


def _snapshot(out: Supervised, board: Board) -> None:
    where = board.in_progress()
    if where is not None:
        out.component, out.call = where
    out.time = board.tv.value
    out.phase = board.phase


def _pack(exc: BaseException | None) -> Any:
    """An exception of the child as something the parent can unpickle."""
    if exc is None:
        return None
    if isinstance(exc, CosimError):
        return ("cosim", (exc.component, exc.call, exc.time, exc.status, exc.detail))
    try:
        pickle.dumps(exc)
        return ("exc", exc)
    except Exception:
        return ("exc", RuntimeError(f"{type(exc).__name__}: {exc}"))


def _unpack(packed: Any, messages: dict) -> BaseException | None:
    if packed is None:
        return None
    kind, val = packed
    if kind == "cosim":
        comp, call, t, status, detail = val
        return CosimError(comp, call, t, status, messages.get(comp, []), detail)
    return val


def run_supervised(plan: Any, make_master: Callable[..., Any], halt: Any, progress: Any, wall0: float,
                   call_timeout: float | None, deliver: Callable[[Result], None]):
    """The run of ``plan`` with its FMUs in a supervised child: ``(result, error, teardown error,
    delivered)``; ``make_master(sink, halt, board, unzipped)`` is the child's
    :class:`~cosim.engine.master.Master`.  ``deliver`` (the files and ``finished``) is called in this process with the result of a
    run that ended normally as soon as the child reports its loop, while the child tears down: a crash or
    a hang in teardown then costs no file."""
    unzipped: dict[str, str] = {}
    for u in plan.units:  # extracted here, so that this process removes the folders whatever the child does
        try:
            unzipped[u.name] = extracted_fmu(u.path)
        except FmuUnreadable:
            pass  # the child fails on it with the in-process message
    plan.recording.share()
    board = Board([u.name for u in plan.units])
    board.tv.value = plan.t0

    def child(send: Callable[[str, Any], None]) -> None:
        timings: dict[str, float] = {}
        with LogSink() as sink:
            add = sink.add

            def streamed(name: str, msg: Any, _add=add) -> None:  # each message reaches the parent at once
                _add(name, msg)
                try:
                    send("log", (name, msg))
                except Exception:  # noqa: BLE001 - the pipe is gone: the parent is, too
                    pass

            sink.add = streamed
            master = make_master(sink, SharedHalt(board), board, unzipped)
            error: BaseException | None = None
            try:
                master.load()
                board.phase = INIT
                master.build_loop(progress, wall0)
                master.initialize()
                t1 = time.perf_counter()
                timings["setup"] = t1 - wall0
                board.phase = LOOP
                master.loop(progress, wall0)
                timings["loop"] = time.perf_counter() - t1
                master.read_final()
            except BaseException as exc:
                error = exc
            timings.setdefault("setup", time.perf_counter() - wall0)

            def messages() -> dict:
                return {u.name: sink.of(u.name) for u in plan.units}

            send("loop", {"rows": master.recorder.rows if master.recorder is not None else 0,
                          "steps": master.steps_done, "interrupted": master.interrupted, "final": master.final,
                          "ended": master.ended, "iterations": {n: it.stats() for n, it in master.iterators.items()},
                          "error": _pack(error), "messages": messages(), "timings": dict(timings)})
            board.phase = TEARDOWN
            t2 = time.perf_counter()
            term_error = master.teardown(normal=error is None)
            timings["teardown"] = time.perf_counter() - t2
            board.ints[0] = -1
            board.phase = DONE
            send("end", {"error": _pack(term_error), "messages": messages(), "timings": timings})

    warnings = list(plan.warnings)

    def result_of(loop: dict, messages: dict, timings: dict, in_call: dict | None = None) -> Result:
        data = plan.recording.rows(loop["rows"], plan.t0, plan.h, plan.m)
        return Result(plan.system, data, time.perf_counter() - wall0, loop["steps"], messages, warnings, timings,
                      list(plan.order), interrupted=loop["interrupted"], final=loop.get("final"),
                      ended=loop.get("ended"), iterations=loop.get("iterations") or {}, in_call=in_call)

    delivery: dict[str, Any] = {"done": False, "error": None}

    def on_frame(kind: str, payload: Any) -> None:
        if kind != "loop" or payload["error"] is not None:
            return
        try:
            deliver(result_of(payload, payload["messages"], dict(payload["timings"])))
            delivery["done"] = True
        except BaseException as exc:  # the run's error, raised after the child is gone
            delivery["error"] = exc

    sv = supervise(board, halt, call_timeout, child, on_frame)
    loop, end = sv.frames.get("loop"), sv.frames.get("end")
    error: BaseException | None = None
    term_error: BaseException | None = None
    interrupted, in_call = None, None
    if loop is not None:  # the run itself ended normally (done, failed or stopped); teardown maybe not
        messages, timings = loop["messages"], loop["timings"]
        error = _unpack(loop["error"], messages) or delivery["error"]
        if end is not None:
            messages, timings = end["messages"], end["timings"]
            term_error = _unpack(end["error"], messages)
        if not sv.clean:
            kept = "the results are complete" if error is None and interrupted is None else \
                "the rows recorded are kept"
            text = (f"{sv.component or 'an FMU'}: {sv.call or 'teardown'} at the end of the run: {sv.how()}; "
                    f"{kept}")
            log.warning("%s", text)
            warnings.append(text)
    else:  # the child ended, or was killed, inside load, initialization or the loop: its log as streamed
        kept = LogSink()
        for name, msg in sv.logs:
            kept.add(name, msg)
        messages = {u.name: kept.of(u.name) for u in plan.units if kept.of(u.name)}
        timings = {"setup": time.perf_counter() - wall0}
        steps = rows = 0
        interrupted = None
        t = plan.t0
        if sv.phase >= LOOP:
            steps = max(0, int(round((sv.time - plan.t0) / plan.h)))
            rows = min(steps // plan.m + 1, plan.n_rows)
            t = sv.time
        comp = sv.component or plan.units[0].name
        call = sv.call or "load"
        if sv.killed == "halt":
            interrupted = getattr(halt, "reason", None) or "halt"
            in_call = {"component": comp, "call": call, "time": t}
        else:
            error = CosimError(comp, call, t, None, messages.get(comp, []), sv.how())
            error.crash = {"signal": sv.signal_name, "exit_code": sv.exit_code, "killed": sv.killed,
                           "call_timeout": call_timeout if sv.killed == "timeout" else None}
        loop = {"rows": rows, "steps": steps, "interrupted": interrupted}
    return result_of(loop, messages, timings, in_call), error, term_error, delivery["done"]
