"""Fixed-step FMI 2.0 co-simulation master on fmpy's low-level ``FMU2Slave``.

Time is ``t_k = t0 + k*h`` from an integer counter ``k``; ``n = (stop - t0)/h``
macro-steps are taken.  The master knows FMI, not physics.  Its units:
:mod:`.schedule` (what one macro-step does, as data: Jacobi and Gauss-Seidel,
with per-component rates), :mod:`.plan` (orders, buffers, bounds, the
schedule; no FMU needed), :mod:`cosim.engine.fmi` (the FMI host layer), the two
executors of the schedule :mod:`.codegen` (generated, fast) and
:mod:`.execute` (plain; also the typed :class:`~.execute.Failure`),
:mod:`.observers` (recording, progress, halt), :mod:`.recording` (the
structured array and :class:`Result`), :mod:`.halt`; this module drives them.
``docs/architecture.md`` ("The schedule and its observers") defines the
algorithms; the README ("Master algorithms") says why Gauss-Seidel removes a
step of delay.

Initialization
--------------
All instances are instantiated (logging on), set up (``setupExperiment``), given
their parameters and put in initialization mode.  Then, in
:func:`initialization_order` (topological on "an output of ``b`` depends on an
input ``a`` drives"), each component gets its inputs from its sources' current
outputs and leaves initialization mode, so a controller sees the plant's real
initial pose.  After all have left it, all outputs are read, then all inputs
set (get all, then set all), and row 0 of the result is recorded at ``t0``.

Errors
------
A status worse than ``fmi2Warning`` stops the run with
:class:`cosim.engine.errors.CosimError`; the partial result is attached (and
written to ``out_dir``).  Outside the stepping loop (setup, parameters,
initialization) a message the FMU logs with status ``fmi2Error`` or
``fmi2Fatal`` during a call that returned OK counts as a failure of that call
too (status 3): an FMU made with pythonfmu 0.7.0 can return only OK or Fatal
there and reports its errors that way.  Inside the loop the statuses decide
(such an FMU refuses its next ``doStep`` with ``fmi2Discard``).  After
``fmi2Fatal`` no function at all is called on the instances of that FMU, not
even ``fmi2FreeInstance`` (see :meth:`Master.teardown`); after discard/error
an instance is freed without ``fmi2Terminate``; the others are terminated and
freed.

Bounds
------
Before anything is loaded, a run of more than ``max_steps`` macro-steps
(default 10^8, ``COSIM_MAX_STEPS``) or a recording of more than
``max_record_bytes`` (default 2 GiB, ``COSIM_MAX_RECORD_BYTES``) is refused
with a :class:`~cosim.engine.errors.SystemDescriptionError` naming what would fit.

Interrupts
----------
``run(..., halt=Halt())`` with :func:`stop_on_signals` (or any code calling
``halt.request(reason)``) ends the loop at the next macro-step; the instances
are terminated and freed, everything recorded so far is returned (and
written), and ``Result.interrupted`` holds the reason.  An interrupt is never
reported as an FMU failure.

Supervision
-----------
``run(..., supervise=True)`` (the CLI's ``run`` default) or a ``call_timeout``
runs the FMUs in a forked child (:mod:`.supervise`) that publishes the call in
progress before each FMI call and records into shared memory.  A crash of
foreign code (SIGSEGV, ``abort()``, ``exit()``) or a call longer than
``call_timeout`` becomes a :class:`CosimError` naming the component, the call,
the time and the signal or exit status (``.crash``), with the rows up to the
last completed step; a stop request that the child cannot honour because an
FMU never returns from its call kills the child after
:data:`.supervise.GRACE` seconds (``Result.in_call`` names the call).  A crash
in teardown after a complete run is a warning: the result is complete.  What
is lost with a crash: the FMUs' log messages of that run.  Batch runs
(campaign, compare, verify) use :func:`batch_call_timeout`.
"""

from __future__ import annotations

import logging
import math
import pickle
import time
from ctypes import c_double, c_int, c_uint, c_void_p
from pathlib import Path
from typing import Any, Callable, Union

from ..errors import CosimError
from ..io import DirectoryLock, check_writable, write_text
from ..system import System, dump_system
from .. import fmi
from .codegen import generate
from .execute import Failure, Stopped, interpret
from ..fmi import FmuUnreadable, LoadError, LogSink, extracted_fmu
from .halt import EXIT_STATUS, Halt, stop_on_signals
from .observers import HaltObserver, Observer, Progress, Recorder
from .plan import MAX_RECORD_BYTES, MAX_STEPS, Plan, Unit, execution_order, initialization_order, resolved
from .recording import Result
from . import supervise as _sup
from .supervise import BATCH_CALL_TIMEOUT, Board, SharedHalt, batch_call_timeout
from .schedule import Op, Schedule

__all__ = ["run", "Result", "CosimError", "execution_order", "initialization_order", "loop_source", "Halt",
           "stop_on_signals", "EXIT_STATUS", "MAX_STEPS", "MAX_RECORD_BYTES", "extracted_fmu", "OUTPUT_FILES",
           "Failure", "Stopped", "Observer", "Schedule", "Op", "EXECUTORS", "BATCH_CALL_TIMEOUT",
           "batch_call_timeout"]

log = logging.getLogger(__name__)

#: Steps between two looks at the wall clock for ``progress``.
PROGRESS_CHECK_STEPS = 1000
#: Seconds of wall time between two ``progress`` calls.
PROGRESS_INTERVAL = 0.5
#: The executors of the schedule :func:`run` offers.
EXECUTORS = ("generated", "plain")
#: Files :func:`run` writes into ``out_dir``.
OUTPUT_FILES = ("results.csv", "system.toml")


class Master:
    """One run: load, initialize, step, tear down (see the module docstring)."""

    def __init__(self, plan: Plan, sink: LogSink, halt: Any = None, executor: str = "generated",
                 board: Board | None = None, unzipped: dict[str, str] | None = None):
        if executor not in EXECUTORS:
            raise ValueError(f"executor = {executor!r} must be one of {', '.join(EXECUTORS)}")
        self.plan = plan
        self.board = board
        self.unzipped = unzipped or {}
        self.sink = sink
        self.halt = halt if halt is not None else Halt()
        self.executor = executor
        self.steps_done = 0
        self.interrupted: str | None = None
        self.run_fn = None
        self.recorder: Recorder | None = None
        self.observers: list[Observer] = []

    # -- FMI helpers (initialization and teardown; not the hot loop)

    def _fail(self, u: Unit, call: str, t: float, status: int | None, detail: str = "") -> CosimError:
        if status is not None and status > 1:
            u.failed = status
        return CosimError(u.name, call, t, status, self.sink.of(u.name), detail)

    def _call(self, u: Unit, call: str, t: float, *args) -> None:
        """``call`` on ``u`` at the checked level: a status worse than warning, or an error logged
        during it, fails."""
        if self.board is not None:
            self.board.publish(u.index, call)
        try:
            u.inst.checked_call(call, *args, time=t)
        except CosimError as exc:
            if exc.status is not None and exc.status > 1:
                u.failed = exc.status
            raise

    def load(self) -> None:
        board = self.board
        for u in self.plan.units:
            try:
                if board is not None:
                    board.publish(u.index, "load")
                lib = fmi.Library2(self.unzipped.get(u.name) or extracted_fmu(u.path), u.md)
                if board is not None:
                    board.publish(u.index, "fmi2Instantiate")
                u.inst = lib.instantiate(u.name, self.sink)
            except FmuUnreadable as exc:
                raise self._fail(u, "load", self.plan.t0, None, str(exc)) from exc
            except LoadError as exc:
                raise self._fail(u, exc.call, self.plan.t0, None, exc.detail) from exc

    def _set_parameters(self, u: Unit) -> None:
        comp = self.plan.system.component(u.name)
        if not comp.parameters:
            return
        import ctypes

        groups: dict[str, list[tuple[int, Any]]] = {}
        vars_ = self.plan.res.variables[u.name]
        for pname, value in comp.parameters.items():
            v = vars_[pname]
            groups.setdefault(v.type, []).append((v.valueReference, value))
        for typ, items in groups.items():
            n = len(items)
            vr = (c_uint * n)(*(i[0] for i in items))
            if typ == "Real":
                call, val = "fmi2SetReal", (c_double * n)(*(float(i[1]) for i in items))
            elif typ in ("Integer", "Enumeration"):
                call, val = "fmi2SetInteger", (c_int * n)(*(int(i[1]) for i in items))
            elif typ == "Boolean":
                call, val = "fmi2SetBoolean", (c_int * n)(*(1 if i[1] else 0 for i in items))
            else:
                call, val = "fmi2SetString", (ctypes.c_char_p * n)(*(str(i[1]).encode("utf-8") for i in items))
            self._call(u, call, self.plan.t0, vr, n, val)

    def _get(self, u: Unit, bufs: dict, t: float) -> None:
        for b in bufs.values():
            self._call(u, b.get_name, t, b.vr, b.nv, b.val)

    def _set_inputs(self, u: Unit, t: float) -> None:
        for d, s in u.copies:
            d[...] = s
        for b in u.inp.values():
            self._call(u, b.set_name, t, b.vr, b.nv, b.val)

    def _get_rec(self, u: Unit, t: float, inputs: bool) -> None:
        for kind, b in u.rec.items():
            pre = u.rec_pre[kind]
            lo, hi = (pre, b.n) if inputs else (0, pre)
            if hi > lo:
                vr, nv, val = b.part(lo, hi)
                self._call(u, b.get_name, t, vr, nv, val)

    def initialize(self) -> None:
        t0, stop = self.plan.t0, float(self.plan.system.stop_time)
        for u in self.plan.units:
            self._call(u, "fmi2SetupExperiment", t0, 0, 0.0, t0, 1, stop)
            self._set_parameters(u)
        for u in self.plan.units:
            self._call(u, "fmi2EnterInitializationMode", t0)
        for name in self.plan.init_order:
            u = self.plan.by_name[name]
            for s in u.sources:
                self._get(s, s.conn, t0)
            self._set_inputs(u, t0)
            self._call(u, "fmi2ExitInitializationMode", t0)
            u.exited = True
        for u in self.plan.units:  # get all ...
            self._get(u, u.conn, t0)
            self._get_rec(u, t0, inputs=False)
        for u in self.plan.units:  # ... then set all
            self._set_inputs(u, t0)
        for u in self.plan.units:
            self._get_rec(u, t0, inputs=True)
        for o in self.observers:
            fail = o.initialized(t0)
            if fail is not None:
                self._stop(fail)

    def build_loop(self, progress: Callable[[float, float], None] | None, wall0: float) -> None:
        """The executor of the plan's schedule, and the observers."""
        board = self.board
        if board is None:
            bindings = {u.name: (u.inst.ptr, u.inst.fn) for u in self.plan.units}
        else:  # every call of the loop publishes itself first (module docstring, "Supervision")
            bindings = {u.name: (u.inst.ptr, board.publishing(u.index, u.inst.fn)) for u in self.plan.units}
        tv = board.tv if board is not None else None
        self.recorder = Recorder(self.plan, bindings)
        self.observers = [self.recorder, HaltObserver(self.halt)]
        if progress is not None:
            self.observers.append(Progress(progress, self.plan.t0, self.plan.h, wall0, PROGRESS_CHECK_STEPS,
                                           PROGRESS_INTERVAL))
        if self.executor == "generated":
            self.run_fn = generate(self.plan, bindings, self.observers, tv).run
        else:
            self.run_fn = interpret(self.plan, bindings, self.observers, tv)

    # -- the loop driver

    def loop(self, progress: Callable[[float, float], None] | None, wall0: float) -> None:
        n = self.plan.n
        fail = self.run_fn(0, n)
        if fail is not None:
            self._stop(fail)
            return
        self.steps_done = n
        if progress is not None:
            progress(self.plan.t0 + n * self.plan.h, time.perf_counter() - wall0)

    def _stop(self, outcome: Failure | Stopped) -> None:
        self.steps_done = outcome.step
        if isinstance(outcome, Stopped):
            self.interrupted = outcome.reason
            return
        raise self._fail(self.plan.by_name[outcome.component], outcome.call, outcome.time, outcome.status,
                         outcome.message)

    # -- teardown and result

    def teardown(self, normal: bool) -> CosimError | None:
        """Terminate (if healthy and initialized) and free every instance; never raises.

        After ``fmi2Fatal`` no function at all is called on any instance of that
        FMU, not even ``fmi2FreeInstance`` (FMI 2.0: "it is not possible to call
        any other function for any of the FMU instances"); the instances are
        leaked.  pythonfmu 0.7.0 makes this necessary: its exception handler
        releases the instance's Python objects and its destructor releases them
        again, which corrupts the interpreter.
        """
        first: CosimError | None = None
        fatal = {u.path for u in self.plan.units if u.failed is not None and u.failed >= 4}
        for u in self.plan.units:
            inst = u.inst
            if inst is None:
                continue
            if u.path in fatal:
                if inst.ptr is not None:
                    log.warning("%s: not freed after fmi2Fatal of %s (leaked on purpose)", u.name, u.path.name)
                inst.leak()
                u.inst = None
                continue
            try:
                if self.board is not None:
                    self.board.publish(u.index, "fmi2Terminate")
                st = inst.terminate() if u.exited and u.failed is None else None
                if self.board is not None:
                    self.board.publish(u.index, "fmi2FreeInstance")
                inst.free()
                if st is not None and st > 1:
                    u.failed = st
                    if normal and first is None:
                        first = self._fail(u, "fmi2Terminate", self.plan.t0 + self.steps_done * self.plan.h, st)
            except Exception as exc:  # pragma: no cover - defensive
                log.warning("%s: teardown failed: %s", u.name, exc)
            u.inst = None
        return first

    def result(self, wall: float, timings: dict[str, float]) -> Result:
        p = self.plan
        rows = self.recorder.rows if self.recorder is not None else 0
        data = p.recording.rows(rows, p.t0, p.h, p.m)
        messages = {u.name: self.sink.of(u.name) for u in self.plan.units}
        return Result(p.system, data, wall, self.steps_done, messages, p.warnings, timings, list(p.order),
                      interrupted=self.interrupted)


def loop_source(system: System) -> str:
    """The Python source of the generated stepping loop (for inspection; no FMU is loaded)."""
    plan = Plan(resolved(system))

    def inert(*args) -> int:
        return 0

    bindings = {u.name: (c_void_p(0), {n: inert for n in fmi.RAW_NAMES}) for u in plan.units}
    return generate(plan, bindings, [Recorder(plan, bindings), HaltObserver(Halt())]).source


def write_outputs(result: Result, out_dir: Union[str, Path]) -> None:
    """``results.csv`` and ``system.toml`` of ``result``, each written atomically."""
    out = Path(out_dir)
    result.write_csv(out / "results.csv")
    write_text(out / "system.toml", dump_system(result.system))


def _in_process(plan: Plan, halt: Any, progress, wall0: float, executor: str):
    """The run in this process: ``(result, error, teardown error)``."""
    timings: dict[str, float] = {}
    with LogSink() as sink:
        master = Master(plan, sink, halt, executor)
        error: BaseException | None = None
        try:
            master.load()
            master.build_loop(progress, wall0)
            master.initialize()
            t1 = time.perf_counter()
            timings["setup"] = t1 - wall0
            master.loop(progress, wall0)
            timings["loop"] = time.perf_counter() - t1
        except BaseException as exc:
            error = exc
        t2 = time.perf_counter()
        term_error = master.teardown(normal=error is None)
        timings["teardown"] = time.perf_counter() - t2
        timings.setdefault("setup", t2 - wall0)
        result = master.result(time.perf_counter() - wall0, timings)
    return result, error, term_error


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


def _supervised(plan: Plan, halt: Any, progress, wall0: float, executor: str, call_timeout: float | None):
    """The run with its FMUs in a supervised child (:mod:`.supervise`): ``(result, error, teardown error)``."""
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
            master = Master(plan, sink, SharedHalt(board), executor, board, unzipped)
            error: BaseException | None = None
            try:
                master.load()
                board.phase = _sup.INIT
                master.build_loop(progress, wall0)
                master.initialize()
                t1 = time.perf_counter()
                timings["setup"] = t1 - wall0
                board.phase = _sup.LOOP
                master.loop(progress, wall0)
                timings["loop"] = time.perf_counter() - t1
            except BaseException as exc:
                error = exc
            timings.setdefault("setup", time.perf_counter() - wall0)

            def messages() -> dict:
                return {u.name: sink.of(u.name) for u in plan.units}

            send("loop", {"rows": master.recorder.rows if master.recorder is not None else 0, "steps": master.steps_done, "interrupted": master.interrupted,
                          "error": _pack(error), "messages": messages(), "timings": dict(timings)})
            board.phase = _sup.TEARDOWN
            t2 = time.perf_counter()
            term_error = master.teardown(normal=error is None)
            timings["teardown"] = time.perf_counter() - t2
            board.ints[0] = -1
            board.phase = _sup.DONE
            send("end", {"error": _pack(term_error), "messages": messages(), "timings": timings})

    sv = _sup.supervise(board, halt, call_timeout, child)
    warnings = list(plan.warnings)
    loop, end = sv.frames.get("loop"), sv.frames.get("end")
    error: BaseException | None = None
    term_error: BaseException | None = None
    interrupted, in_call = None, None
    if loop is not None:  # the run itself ended normally (done, failed or stopped); teardown maybe not
        rows, steps, interrupted = loop["rows"], loop["steps"], loop["interrupted"]
        messages, timings = loop["messages"], loop["timings"]
        error = _unpack(loop["error"], messages)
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
    else:  # the child ended, or was killed, inside load, initialization or the loop
        messages, timings = {}, {"setup": time.perf_counter() - wall0}
        steps = rows = 0
        t = plan.t0
        if sv.phase >= _sup.LOOP:
            steps = max(0, int(round((sv.time - plan.t0) / plan.h)))
            rows = min(steps // plan.m + 1, plan.n_rows)
            t = sv.time
        comp = sv.component or plan.units[0].name
        call = sv.call or "load"
        if sv.killed == "halt":
            interrupted = getattr(halt, "reason", None) or "halt"
            in_call = {"component": comp, "call": call, "time": t}
        else:
            error = CosimError(comp, call, t, None, [], sv.how())
            error.crash = {"signal": sv.signal_name, "exit_code": sv.exit_code, "killed": sv.killed,
                           "call_timeout": call_timeout if sv.killed == "timeout" else None}
    data = plan.recording.rows(rows, plan.t0, plan.h, plan.m)
    result = Result(plan.system, data, time.perf_counter() - wall0, steps, messages, warnings, timings,
                    list(plan.order), interrupted=interrupted, in_call=in_call)
    return result, error, term_error


def run(system: System, out_dir: Union[str, Path, None] = None,
        progress: Callable[[float, float], None] | None = None, *, halt: Halt | None = None,
        max_steps: int | None = None, max_record_bytes: int | None = None, executor: str = "generated",
        supervise: bool = False, call_timeout: float | None = None) -> Result:
    """Run a co-simulation.

    Parameters
    ----------
    system
        The system; validated first (:func:`cosim.engine.system.validate`).
    out_dir
        If given, it is checked to take ``results.csv`` and ``system.toml``
        before anything is loaded, locked against a second writer for the
        run, and the two files are written there atomically at the end, also
        after a failure or an interrupt (with the rows recorded so far).
    progress
        Called as ``progress(t_sim, t_wall)`` about every 0.5 s of wall time
        and at the end; ``t_sim`` [s] simulated, ``t_wall`` [s] elapsed.
    halt
        Looked at before every macro-step: once ``halt.request(reason)`` was
        called, the run stops there (``Result.interrupted``).  Supervised, a
        run whose FMU does not come back from its call within
        :data:`.supervise.GRACE` seconds is stopped inside it
        (``Result.in_call`` names the call).
    max_steps, max_record_bytes
        Bounds (module docstring); None: the environment or the defaults.
    executor
        ``"generated"`` (:mod:`.codegen`, the fast one) or ``"plain"``
        (:func:`.execute.interpret`): the same schedule, the same results to the bit.
    supervise
        Run the FMUs in a supervised child process (:mod:`.supervise`): a
        crash (SIGSEGV, abort, exit) of foreign code becomes a
        :class:`CosimError` naming the component, the call, the time and the
        signal or exit status, with the rows up to the last completed step.
    call_timeout
        Seconds an FMI call may take [s] before the run fails naming it
        (implies ``supervise``); None: no limit.

    Returns
    -------
    Result

    Raises
    ------
    SystemDescriptionError
        With every problem found before anything runs (bounds included).
    cosim.engine.io.OutputDirError
        If ``out_dir`` cannot be written, or another process writes there.
    CosimError
        If an FMU fails; ``.result`` holds the partial result.
    """
    if call_timeout is not None:
        if isinstance(call_timeout, bool) or not isinstance(call_timeout, (int, float)) or \
                not math.isfinite(call_timeout) or call_timeout <= 0:
            raise ValueError(f"call_timeout = {call_timeout!r} must be a positive number of seconds, or None")
        supervise = True
    if supervise and not _sup.available():
        if call_timeout is not None:
            raise ValueError("call_timeout needs a supervised run, which needs os.fork (POSIX); use call_timeout=None")
        supervise = False
    wall0 = time.perf_counter()
    res = resolved(system)
    plan = Plan(res, max_steps=max_steps, max_record_bytes=max_record_bytes)
    lock = None
    if out_dir is not None:
        check_writable(out_dir, OUTPUT_FILES)
        lock = DirectoryLock(out_dir, f"cosim run {system.name}").acquire()
    try:
        for w in plan.warnings:
            if w in plan.loops:
                log.warning("%s: %s", system.location, w)
            else:
                log.info("%s", w)
        if supervise:
            result, error, term_error = _supervised(plan, halt, progress, wall0, executor, call_timeout)
        else:
            result, error, term_error = _in_process(plan, halt, progress, wall0, executor)
        if out_dir is not None:
            write_outputs(result, out_dir)
    finally:
        if lock is not None:
            lock.release()
    if error is None:
        error = term_error
    if error is not None:
        if isinstance(error, CosimError):
            error.messages = result.messages.get(error.component, error.messages)
            error.result = result
        raise error
    return result
