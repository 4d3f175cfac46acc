"""Fixed-step FMI 2.0 co-simulation master on fmpy's low-level ``FMU2Slave``.

Time is ``t_k = t0 + k*h`` from an integer counter ``k``; ``n = (stop - t0)/h``
macro-steps are taken.  The master knows FMI, not physics.

Algorithms
----------
Jacobi
    Every step: set all inputs from the outputs at ``t_k``, ``doStep`` all
    components over ``[t_k, t_k + h]``, get all outputs (now at ``t_{k+1}``).
Gauss-Seidel
    Components step one after the other in :func:`execution_order`; each
    one's inputs are set, just before its ``doStep``, from the outputs as they
    are at that moment, so outputs already advanced in this macro-step are used.

Why Gauss-Seidel removes a step of delay.  An FMI 2.0 output may not be read
after its component's inputs were set and before its next ``doStep``; so a
controller FMU (like the project's) computes its command inside ``doStep``
from the inputs at ``t_k`` and holds it as output.  Under Jacobi the plant
integrates ``[t_k, t_k + h]`` with the command read at ``t_k``, which the
controller computed at ``t_{k-1}``: one step late.  Under Gauss-Seidel with the
controller first, the controller steps from the plant state at ``t_k``, and the
plant then integrates ``[t_k, t_k + h]`` with the command of ``t_k``: the
sample-and-hold loop of a digital controller, without the extra delay.

Derived Gauss-Seidel order (when ``System.order`` is None).  For each
connection ``a.y -> b.u``: if ``y`` depends on an input of ``a`` (declared in
``ModelStructure/Outputs``; no ``dependencies`` attribute counts as "depends on
all inputs", and a component without inputs never has feedthrough), ``a`` steps
before ``b`` (``b`` uses what ``a`` just computed from its inputs at ``t_k``);
otherwise ``y`` is a state or a source signal and ``b`` steps first, so it sees
``y(t_k)``.  Ties keep the declaration order; a cycle is broken at the
component with the fewest unmet predecessors, with a warning.  For the paper's
system this gives controller, plant, disturbance, reference.

Initialization
--------------
All instances are instantiated (logging on), set up (``setupExperiment``), given
their parameters and put in initialization mode.  Then, in
:func:`initialization_order` (topological on "an output of ``b`` depends on an
input ``a`` drives"), each component gets its inputs from its sources' current
outputs and leaves initialization mode, so a controller sees the plant's real
initial pose.  After all have left it, all outputs are read, then all inputs
set (get all, then set all), and row 0 of the result is recorded at ``t0``.

Recording
---------
Into a preallocated numpy structured array: ``time``, then one column per
recorded ``"component.variable"`` (float64 Real, int32 Integer/Enumeration,
bool Boolean), every ``output_interval``.  A recorded input shows the value the
FMU holds: at ``t0`` the one set after initialization, later the one last set
(applied over the step that ended there).

Errors
------
A status worse than ``fmi2Warning`` stops the run with
:class:`cosim.errors.CosimError`; the partial result is attached (and written
to ``out_dir``).  After ``fmi2Fatal`` no function at all is called on the
instances of that FMU, not even ``fmi2FreeInstance`` (see
:meth:`_Master.teardown`); after discard/error an instance is freed without
``fmi2Terminate``; the others are terminated and freed.

Speed
-----
The loop is generated Python code, unrolled over the components with every
ctypes function, value-reference array, value array and numpy view bound as a
closure variable; FMI functions are called without ``argtypes`` on
preconverted ctypes arguments; connections are numpy copies between
preallocated buffers, or none at all when a destination's inputs are one
contiguous block of a source's output buffer (the source buffer is then passed
to ``fmi2SetReal`` directly).  Variables only recorded are read at recording
points only.
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import logging
import math
import os
import shutil
import tempfile
import time
from collections import deque
from ctypes import c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence, Union

import numpy as np

from .errors import CosimError, LogMessage, SystemDescriptionError
from .system import Resolution, System, dump_system, resolve

__all__ = ["run", "Result", "CosimError", "execution_order", "initialization_order", "loop_source"]

log = logging.getLogger(__name__)

#: Log messages kept per component and run (the most recent ones).
MAX_MESSAGES = 2000
#: Steps between two looks at the wall clock for ``progress``.
PROGRESS_CHECK_STEPS = 1000
#: Seconds of wall time between two ``progress`` calls.
PROGRESS_INTERVAL = 0.5

# --------------------------------------------------------------------------- FMU extraction cache

_EXTRACTED: dict[tuple[str, int, int, int], str] = {}
_CLEANUP_PIDS: set[int] = set()


def _cleanup_extracted() -> None:
    """Remove the directories this process extracted (not a parent's)."""
    pid = os.getpid()
    for key, d in list(_EXTRACTED.items()):
        if key[3] == pid:
            shutil.rmtree(d, ignore_errors=True)
            _EXTRACTED.pop(key, None)


def _register_cleanup() -> None:
    pid = os.getpid()
    if pid in _CLEANUP_PIDS:
        return
    _CLEANUP_PIDS.add(pid)
    atexit.register(_cleanup_extracted)
    try:  # also at the end of multiprocessing workers, which may skip atexit (fork)
        from multiprocessing import util

        util.Finalize(None, _cleanup_extracted, exitpriority=1)
    except Exception:  # pragma: no cover - multiprocessing always importable on CPython
        pass


def extracted_fmu(path: Union[str, Path]) -> str:
    """Directory of the extracted FMU, extracted once per process.

    Cached by resolved path, modification time and size; removed at exit.
    """
    from fmpy import extract

    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_mtime_ns, st.st_size, os.getpid())
    d = _EXTRACTED.get(key)
    if d is None or not os.path.isdir(d):
        _register_cleanup()
        d = tempfile.mkdtemp(prefix=f"cosim-{p.stem}-")
        extract(str(p), d)
        _EXTRACTED[key] = d
    return d


# --------------------------------------------------------------------------- FMU logger

# One logger callback for the life of the process.  fmpy's native printf proxy
# (fmpy.logging.addLoggerProxy) keeps a single global pointer to the last
# logger it wrapped; a callback freed after a run would leave it dangling.
# pythonfmu passes finished messages (no printf arguments), so its FMUs get
# this callback directly: a '%s' inside a pythonfmu message crashes the process
# when it goes through the proxy (measured with fmpy 0.3.32).
_SINKS: dict[int, "_LogSink"] = {}
_ENV_IDS = itertools.count(1)


def _on_log(env, instance, status, category, message) -> None:
    try:
        sink = _SINKS.get(env or 0)
        if sink is None:  # not ours (fmpy's default callbacks after a proxy): behave like fmpy
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance or b"", status, category or b"", message or b"")
            return
        name = instance.decode("utf-8", "replace") if instance else "?"
        sink.add(name, LogMessage(int(status), (category or b"").decode("utf-8", "replace"),
                                  (message or b"").decode("utf-8", "replace")))
    except Exception:  # never raise into C
        pass


def _logger_type():
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    return fmi2CallbackLoggerTYPE


_LOGGER = None


def _logger():
    global _LOGGER
    if _LOGGER is None:
        _LOGGER = _logger_type()(_on_log)
    return _LOGGER


class _LogSink:
    """Messages of one run, per instance name."""

    def __init__(self):
        self.env = next(_ENV_IDS)
        self.messages: dict[str, deque] = {}
        self.counts: dict[str, int] = {}

    def add(self, name: str, msg: LogMessage) -> None:
        q = self.messages.get(name)
        if q is None:
            q = self.messages[name] = deque(maxlen=MAX_MESSAGES)
        q.append(msg)
        self.counts[name] = self.counts.get(name, 0) + 1

    def of(self, name: str) -> list[LogMessage]:
        return list(self.messages.get(name, ()))

    def __enter__(self):
        _SINKS[self.env] = self
        return self

    def __exit__(self, *exc):
        _SINKS.pop(self.env, None)


def _callbacks(env: int, proxy: bool):
    from fmpy import calloc, free
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions

    cb = fmi2CallbackFunctions()
    cb.logger = _logger()
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = env
    if proxy:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    return cb


# --------------------------------------------------------------------------- orders


def _toposort(nodes: Sequence[str], edges: set[tuple[str, str]], what: str) -> tuple[list[str], list[str]]:
    preds = {n: set() for n in nodes}
    for a, b in edges:
        if a != b:
            preds[b].add(a)
    done: list[str] = []
    remaining = list(nodes)
    notes: list[str] = []
    while remaining:
        placed = set(done)
        ready = [n for n in remaining if preds[n] <= placed]
        if ready:
            pick = ready[0]
        else:
            pick = min(remaining, key=lambda n: (len(preds[n] - placed), remaining.index(n)))
            unmet = sorted(preds[pick] - placed)
            notes.append(f"{what}: algebraic loop among {', '.join(remaining)}; {pick} goes before "
                         f"{', '.join(unmet)} although it depends on them (declare "
                         f"ModelStructure/Outputs dependencies, or give system.order)")
        done.append(pick)
        remaining.remove(pick)
    return done, notes


def _resolution(system_or_res: Union[System, Resolution]) -> Resolution:
    if isinstance(system_or_res, Resolution):
        return system_or_res
    res = resolve(system_or_res)
    if res.errors:
        raise SystemDescriptionError(res.errors)
    return res


def _has_feedthrough(res: Resolution, comp: str, output: str) -> bool:
    return bool(res.feedthrough(comp).get(output, frozenset()))


def _init_order(res: Resolution) -> tuple[list[str], list[str]]:
    edges = set()
    deps_cache = {c: res.feedthrough(c) for c in res.descriptions}
    for rc in res.connections:
        needed = set().union(*deps_cache[rc.dst].values()) if deps_cache[rc.dst] else set()
        if rc.dst_var.name in needed:
            edges.add((rc.src, rc.dst))
    return _toposort(res.system.component_names, edges, "initialization order")


def _exec_order(res: Resolution) -> tuple[list[str], list[str]]:
    system = res.system
    if system.order is not None:
        return list(system.order), []
    edges = set()
    for rc in res.connections:
        if _has_feedthrough(res, rc.src, rc.src_var.name):
            edges.add((rc.src, rc.dst))
        else:
            edges.add((rc.dst, rc.src))
    return _toposort(system.component_names, edges, "Gauss-Seidel order")


def initialization_order(system: Union[System, Resolution]) -> list[str]:
    """The order in which components leave initialization mode.

    Topological in "``b`` needs ``a``": a connection ``a.y -> b.u`` where some
    output of ``b`` depends on ``u``; cycles are broken as in
    :func:`execution_order`.
    """
    return _init_order(_resolution(system))[0]


def execution_order(system: Union[System, Resolution]) -> list[str]:
    """The Gauss-Seidel stepping order: ``system.order``, or derived (module docstring)."""
    return _exec_order(_resolution(system))[0]


# --------------------------------------------------------------------------- result


@dataclass
class Result:
    """The outcome of :func:`run`.

    Attributes
    ----------
    system
        The system that ran.
    data
        Structured array, shape (rows,): ``time`` [s] then ``"component.variable"``.
    wall_time
        Wall-clock time of the run [s] (loading, initialization, loop, teardown).
    steps
        Macro-steps completed.
    messages
        FMU log messages per component.
    warnings
        Non-fatal findings (unconnected inputs, broken algebraic loops, ...).
    timings
        Wall time [s] of ``setup``, ``loop`` and ``teardown``.
    order
        The stepping order used.
    """

    system: System = field(repr=False)
    data: np.ndarray = field(repr=False)
    wall_time: float
    steps: int
    messages: dict[str, list[LogMessage]] = field(default_factory=dict, repr=False)
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.steps * self.system.step / self.wall_time if self.wall_time > 0 else math.inf

    @property
    def time(self) -> np.ndarray:
        return self.data["time"]

    def column(self, name: str) -> np.ndarray:
        """The column ``"component.variable"`` (or ``"time"``)."""
        try:
            return self.data[name]
        except (KeyError, ValueError):
            import difflib

            close = difflib.get_close_matches(name, self.data.dtype.names, n=3)
            hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
            raise KeyError(f"no column {name!r} in the result{hint}") from None

    def write_csv(self, path: Union[str, Path]) -> Path:
        """Write the result with :func:`fmpy.util.write_csv` (readable by ``read_csv``).

        Boolean columns are written as 0/1 (``read_csv`` parses every column as a number).
        """
        from fmpy.util import write_csv

        data = self.data
        if any(data.dtype[n] == np.bool_ for n in data.dtype.names):
            dt = np.dtype([(n, np.int8 if data.dtype[n] == np.bool_ else data.dtype[n]) for n in data.dtype.names])
            data = data.astype(dt)
        path = Path(path)
        write_csv(str(path), data)
        return path


# --------------------------------------------------------------------------- runtime

#: FMI type -> (kind, ctypes type, numpy dtype, get function, set function)
_KINDS = {
    "Real": ("R", c_double, np.float64, "fmi2GetReal", "fmi2SetReal"),
    "Integer": ("I", c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Enumeration": ("I", c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Boolean": ("B", c_int, np.int32, "fmi2GetBoolean", "fmi2SetBoolean"),
}
_KIND_INFO = {"R": (c_double, np.float64, "fmi2GetReal", "fmi2SetReal"),
              "I": (c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
              "B": (c_int, np.int32, "fmi2GetBoolean", "fmi2SetBoolean")}
_RECORD_DTYPE = {"R": np.float64, "I": np.int32, "B": np.bool_}


class _Buffer:
    """Value references and values of one FMI get or set call (one type)."""

    def __init__(self, kind: str, names: list[str], vrs: list[int], values=None):
        ctype, dtype, self.get_name, self.set_name = _KIND_INFO[kind]
        n = len(vrs)
        self.kind = kind
        self.names = names
        self.n = n
        self.itemsize = ctypes.sizeof(ctype)
        self.vr = (c_uint * n)(*vrs)
        self.nv = c_size_t(n)
        self.val = values if values is not None else (ctype * n)()
        self.view = np.frombuffer(self.val, dtype=dtype, count=n)
        self.bytes = self.view.view(np.uint8)
        self.pos = {name: i for i, name in enumerate(names)}

    def part(self, start: int, stop: int):
        """(vr, n, values) of entries ``start:stop``, sharing memory."""
        cnt = stop - start
        ctype = type(self.val)._type_
        vr = (c_uint * cnt).from_buffer(self.vr, start * 4)
        val = (ctype * cnt).from_buffer(self.val, start * self.itemsize)
        return vr, c_size_t(cnt), val


class _Unit:
    """One component at run time."""

    def __init__(self, index: int, name: str, path: Path, md):
        self.index = index
        self.name = name
        self.path = path
        self.md = md
        self.slave = None
        self.ptr: c_void_p | None = None
        self.exited = False            # left initialization mode
        self.failed: int | None = None  # status of a failed call, if any
        self.fn: dict[str, Any] = {}   # own ctypes functions, no argtypes
        self.conn: dict[str, _Buffer] = {}      # outputs read every step
        self.rec: dict[str, _Buffer] = {}       # variables only recorded
        self.rec_pre: dict[str, int] = {}       # rec[kind][:rec_pre] are not inputs
        self.inp: dict[str, _Buffer] = {}       # inputs set every step
        self.copies: list[tuple[np.ndarray, np.ndarray]] = []
        self.sources: list["_Unit"] = []


class _Code:
    """Names and objects for the generated loop."""

    def __init__(self):
        self.ns: dict[str, Any] = {}
        self._ids: dict[int, str] = {}

    def name(self, obj: Any, prefix: str) -> str:
        key = id(obj)
        if key in self._ids:
            return self._ids[key]
        nm = f"{prefix}{len(self.ns)}"
        self.ns[nm] = obj
        self._ids[key] = nm
        return nm


class _Master:
    def __init__(self, res: Resolution, sink: _LogSink):
        self.res = res
        self.system = res.system
        self.sink = sink
        s = self.system
        self.t0 = float(s.start_time)
        self.h = float(s.step)
        self.n = s.n_steps
        self.m = s.output_steps
        self.n_rows = self.n // self.m + 1
        self.rows_done = 0
        self.steps_done = 0
        self.units = [_Unit(i, c.name, res.fmus[c.name], res.descriptions[c.name])
                      for i, c in enumerate(s.components)]
        self.by_name = {u.name: u for u in self.units}
        self.order, notes = _exec_order(res) if s.algorithm == "gauss-seidel" else \
            ([c.name for c in s.components], [])
        self.init_order, inotes = _init_order(res)
        self.warnings = list(res.warnings) + notes + inotes
        self._plan_buffers()
        self._plan_record()
        self.callbacks: dict[bool, Any] = {}

    # -- planning (no FMU needed)

    def _plan_buffers(self) -> None:
        res = self.res
        index = {u.name: {v.name: i for i, v in enumerate(u.md.modelVariables)} for u in self.units}
        conn_vars: dict[tuple[str, str], dict[str, Any]] = {}
        for rc in res.connections:
            kind = _KINDS[rc.src_var.type][0]
            conn_vars.setdefault((rc.src, kind), {})[rc.src_var.name] = rc.src_var
        for (comp, kind), vs in conn_vars.items():
            u = self.by_name[comp]
            names = sorted(vs, key=lambda n: index[comp][n])
            u.conn[kind] = _Buffer(kind, names, [vs[n].valueReference for n in names])
        for u in self.units:
            ins = [rc for rc in res.connections if rc.dst == u.name]
            srcs = []
            for kind in "RIB":
                items = [rc for rc in ins if _KINDS[rc.dst_var.type][0] == kind]
                if not items:
                    continue
                # grouped by source, in source-buffer order, so copies coalesce into blocks
                src_pos = {id(rc): (self.by_name[rc.src], self.by_name[rc.src].conn[kind].pos[rc.src_var.name])
                           for rc in items}
                items.sort(key=lambda rc: (src_pos[id(rc)][0].index, src_pos[id(rc)][1]))
                names = [rc.dst_var.name for rc in items]
                vrs = [rc.dst_var.valueReference for rc in items]
                src_pos = [src_pos[id(rc)] for rc in items]
                runs = []  # (dst start, src unit, src start, count)
                for j, (su, p) in enumerate(src_pos):
                    if runs and runs[-1][1] is su and runs[-1][2] + runs[-1][3] == p:
                        runs[-1][3] += 1
                    else:
                        runs.append([j, su, p, 1])
                if len(runs) == 1:  # one contiguous block of one source: pass its buffer directly
                    _, su, p, cnt = runs[0]
                    sb = su.conn[kind]
                    ctype = type(sb.val)._type_
                    values = (ctype * cnt).from_buffer(sb.val, p * sb.itemsize)
                    u.inp[kind] = _Buffer(kind, names, vrs, values)
                else:
                    buf = u.inp[kind] = _Buffer(kind, names, vrs)
                    for j, su, p, cnt in runs:
                        u.copies.append((buf.view[j:j + cnt], su.conn[kind].view[p:p + cnt]))
                for su, _ in src_pos:
                    if su not in srcs:
                        srcs.append(su)
            u.sources = srcs

    def _plan_record(self) -> None:
        res = self.res
        index = {u.name: {v.name: i for i, v in enumerate(u.md.modelVariables)} for u in self.units}
        rec_vars: dict[tuple[str, str], list[Any]] = {}
        for comp, v in res.record:
            kind = _KINDS[v.type][0]
            u = self.by_name[comp]
            if kind in u.conn and v.name in u.conn[kind].pos:
                continue
            rec_vars.setdefault((comp, kind), []).append(v)
        for (comp, kind), vs in rec_vars.items():
            u = self.by_name[comp]
            pre = sorted((v for v in vs if v.causality != "input"), key=lambda v: index[comp][v.name])
            post = sorted((v for v in vs if v.causality == "input"), key=lambda v: index[comp][v.name])
            allv = pre + post
            u.rec[kind] = _Buffer(kind, [v.name for v in allv], [v.valueReference for v in allv])
            u.rec_pre[kind] = len(pre)
        fields = [("time", np.float64)]
        sources = []  # per column: (buffer, pos, kind)
        for comp, v in res.record:
            kind = _KINDS[v.type][0]
            u = self.by_name[comp]
            buf = u.conn[kind] if kind in u.conn and v.name in u.conn[kind].pos else u.rec[kind]
            fields.append((f"{comp}.{v.name}", _RECORD_DTYPE[kind]))
            sources.append((buf, buf.pos[v.name], kind))
        self.dtype = np.dtype(fields)
        self.data = np.zeros(self.n_rows, dtype=self.dtype)
        self.raw = self.data.view(np.uint8).reshape(self.n_rows, self.dtype.itemsize)
        self.bool_cols = [name for name, dt in fields if dt is np.bool_]
        self.bstage = np.zeros((self.n_rows, len(self.bool_cols)), dtype=np.int32)
        runs = []  # [kind, buffer, src pos, dst offset (bytes or stage col), count]
        bcol = 0
        for (name, _), (buf, pos, kind) in zip(fields[1:], sources):
            if kind == "B":
                dst = bcol
                bcol += 1
            else:
                dst = self.dtype.fields[name][1]
            last = runs[-1] if runs else None
            if last and last[0] == kind and last[1] is buf and last[2] + last[4] == pos and \
                    last[3] + last[4] * (1 if kind == "B" else buf.itemsize) == dst:
                last[4] += 1
            else:
                runs.append([kind, buf, pos, dst, 1])
        self.row_copies = []   # (slice into raw row, uint8 source view)
        self.bool_copies = []  # (slice into bool stage row, int32 source view)
        for kind, buf, pos, dst, cnt in runs:
            if kind == "B":
                self.bool_copies.append((slice(dst, dst + cnt), buf.view[pos:pos + cnt]))
            else:
                nb = cnt * buf.itemsize
                self.row_copies.append((slice(dst, dst + nb), buf.bytes[pos * buf.itemsize:pos * buf.itemsize + nb]))

    # -- FMI helpers (initialization and teardown; not the hot loop)

    def _fail(self, u: _Unit, call: str, t: float, status: int | None, detail: str = "") -> CosimError:
        if status is not None and status > 1:
            u.failed = status
        return CosimError(u.name, call, t, status, self.sink.of(u.name), detail)

    def _check(self, u: _Unit, call: str, status: int, t: float) -> None:
        if status > 1:
            raise self._fail(u, call, t, status)

    def load(self) -> None:
        from fmpy.fmi2 import FMU2Slave

        t0 = self.t0
        for u in self.units:
            md = u.md
            try:
                unzip = extracted_fmu(u.path)
                u.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=u.name)
            except Exception as exc:
                raise self._fail(u, "load", t0, None, f"{u.path}: {exc}") from exc
            lib = u.slave.dll
            for name in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetInteger",
                         "fmi2GetBoolean", "fmi2SetBoolean"):
                f = lib[name]  # a new function object: fmpy's own (with argtypes) stay untouched
                f.restype = c_int
                f.argtypes = None
                u.fn[name] = f
            # pythonfmu sends finished messages; others may need fmpy's printf proxy
            proxy = not (md.generationTool or "").startswith("PythonFMU")
            if proxy not in self.callbacks:
                self.callbacks[proxy] = _callbacks(self.sink.env, proxy=proxy)
            cb = self.callbacks[proxy]
            resources = Path(unzip, "resources").as_uri()
            comp = u.slave._functions["fmi2Instantiate"](
                u.name.encode("utf-8"), 1, md.guid.encode("utf-8"), resources.encode("utf-8"),
                ctypes.byref(cb), 0, 1)
            if not comp:
                raise self._fail(u, "fmi2Instantiate", t0, None, "returned NULL")
            u.slave.component = comp
            u.slave.callbacks = cb
            u.ptr = c_void_p(comp)

    def _set_parameters(self, u: _Unit) -> None:
        comp = self.system.component(u.name)
        if not comp.parameters:
            return
        f = u.slave._functions
        groups: dict[str, list[tuple[int, Any]]] = {}
        vars_ = self.res.variables[u.name]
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
            self._check(u, call, f[call](u.ptr, vr, n, val), self.t0)

    def _get(self, u: _Unit, bufs: dict[str, _Buffer], t: float) -> None:
        for kind, b in bufs.items():
            st = u.fn[b.get_name](u.ptr, b.vr, b.nv, b.val)
            self._check(u, b.get_name, st, t)

    def _set_inputs(self, u: _Unit, t: float) -> None:
        for d, s in u.copies:
            d[...] = s
        for kind, b in u.inp.items():
            st = u.fn[b.set_name](u.ptr, b.vr, b.nv, b.val)
            self._check(u, b.set_name, st, t)

    def _get_rec(self, u: _Unit, t: float, inputs: bool) -> None:
        for kind, b in u.rec.items():
            pre = u.rec_pre[kind]
            lo, hi = (pre, b.n) if inputs else (0, pre)
            if hi > lo:
                vr, nv, val = b.part(lo, hi)
                self._check(u, b.get_name, u.fn[b.get_name](u.ptr, vr, nv, val), t)

    def initialize(self) -> None:
        t0, stop = self.t0, float(self.system.stop_time)
        for u in self.units:
            f = u.slave._functions
            self._check(u, "fmi2SetupExperiment", f["fmi2SetupExperiment"](u.ptr, 0, 0.0, t0, 1, stop), t0)
            self._set_parameters(u)
        for u in self.units:
            self._check(u, "fmi2EnterInitializationMode", u.slave._functions["fmi2EnterInitializationMode"](u.ptr), t0)
        for name in self.init_order:
            u = self.by_name[name]
            for s in u.sources:
                self._get(s, s.conn, t0)
            self._set_inputs(u, t0)
            self._check(u, "fmi2ExitInitializationMode", u.slave._functions["fmi2ExitInitializationMode"](u.ptr), t0)
            u.exited = True
        for u in self.units:  # get all ...
            self._get(u, u.conn, t0)
            self._get_rec(u, t0, inputs=False)
        for u in self.units:  # ... then set all
            self._set_inputs(u, t0)
        for u in self.units:
            self._get_rec(u, t0, inputs=True)
        self.copy_row(0)
        self.rows_done = 1

    # -- the generated loop

    def build_loop(self) -> str:
        code = _Code()
        ns = code.ns
        units = self.units
        ui = {u.name: i for i, u in enumerate(units)}
        for nm, obj in (("tv", c_double(self.t0)), ("hv", c_double(self.h)), ("yes", c_int(1)),
                        ("t0", self.t0), ("h", self.h), ("m", self.m), ("n_rows", self.n_rows),
                        ("raw", self.raw), ("bst", self.bstage)):
            ns[nm] = obj
        self.tv = ns["tv"]

        def calls(u: _Unit, bufs: dict[str, _Buffer], which: str, ret: str) -> list[str]:
            p = code.name(u.ptr, "P")
            out = []
            for kind, b in bufs.items():
                fname = b.get_name if which == "get" else b.set_name
                f = code.name(u.fn[fname], "F")
                out += [f"st = {f}({p}, {code.name(b.vr, 'VR')}, {code.name(b.nv, 'N')}, {code.name(b.val, 'V')})",
                        f"if st > 1: return ({ret}, {ui[u.name]}, {fname!r}, st, r)"]
            return out

        def sets(u: _Unit) -> list[str]:
            out = [f"{code.name(d, 'D')}[...] = {code.name(s, 'S')}" for d, s in u.copies]
            return out + calls(u, u.inp, "set", "k")

        def dostep(u: _Unit) -> list[str]:
            return [f"st = {code.name(u.fn['fmi2DoStep'], 'F')}({code.name(u.ptr, 'P')}, tv, hv, yes)",
                    f"if st > 1: return (k, {ui[u.name]}, 'fmi2DoStep', st, r)"]

        step: list[str] = ["tv.value = t0 + k * h"]
        if self.system.algorithm == "jacobi":
            for u in units:
                step += sets(u)
            for u in units:
                step += dostep(u)
            for u in units:
                step += calls(u, u.conn, "get", "k")
        else:
            for name in self.order:
                u = self.by_name[name]
                step += sets(u) + dostep(u) + calls(u, u.conn, "get", "k")
        rec: list[str] = []
        for u in units:
            rec += calls(u, u.rec, "get", "r * m")
        copy: list[str] = []
        if self.row_copies:
            copy.append("row = raw[r]")
            copy += [f"row[{code.name(sl, 'SL')}] = {code.name(src, 'RS')}" for sl, src in self.row_copies]
        if self.bool_copies:
            copy.append("brow = bst[r]")
            copy += [f"brow[{code.name(sl, 'SL')}] = {code.name(src, 'RS')}" for sl, src in self.bool_copies]

        def block(lines: list[str], indent: int) -> str:
            pad = " " * indent
            return "".join(pad + ln + "\n" for ln in lines) if lines else pad + "pass\n"

        src = "def _factory(ns):\n"
        src += "".join(f"    {k} = ns[{k!r}]\n" for k in ns)
        src += "    def advance(r0, r1):\n"
        src += "        for r in range(r0, r1):\n"
        if self.m == 1:
            src += "            k = r - 1\n" + block(step, 12)
        else:
            src += "            for k in range((r - 1) * m, r * m):\n" + block(step, 16)
        src += block(rec + copy, 12)
        src += "        return None\n"
        src += "    def tail(k0, k1):\n"
        src += "        r = n_rows\n"
        src += "        for k in range(k0, k1):\n" + block(step, 12)
        src += "        return None\n"
        src += "    def copy_row(r):\n" + block(copy, 8)
        src += "    return advance, tail, copy_row\n"
        glb: dict[str, Any] = {}
        exec(compile(src, f"<cosim loop {self.system.name}>", "exec"), glb)
        self.advance, self.tail, self.copy_row = glb["_factory"](ns)
        self.loop_source = src
        return src

    def loop(self, progress: Callable[[float, float], None] | None, wall0: float) -> None:
        m, n = self.m, self.n
        last_row = n // m
        chunk = max(1, PROGRESS_CHECK_STEPS // m)
        advance, tail = self.advance, self.tail
        t_last = time.perf_counter()
        r = 1
        while r <= last_row:
            r1 = min(r + chunk, last_row + 1)
            fail = advance(r, r1)
            if fail is not None:
                self._raise_loop_failure(fail)
            r = r1
            self.rows_done = r
            self.steps_done = (r - 1) * m
            if progress is not None:
                now = time.perf_counter()
                if now - t_last >= PROGRESS_INTERVAL:
                    t_last = now
                    progress(self.t0 + self.steps_done * self.h, now - wall0)
        k0 = last_row * m
        if k0 < n:
            fail = tail(k0, n)
            if fail is not None:
                self._raise_loop_failure(fail)
        self.steps_done = n
        if progress is not None:
            progress(self.t0 + n * self.h, time.perf_counter() - wall0)

    def _raise_loop_failure(self, fail) -> None:
        k, i, call, st, rows = fail
        u = self.units[i]
        self.rows_done = rows
        self.steps_done = k
        raise self._fail(u, call, self.t0 + k * self.h, st)

    # -- teardown and result

    def teardown(self, normal: bool) -> CosimError | None:
        """Terminate (if healthy and initialized) and free every instance; never raises.

        After ``fmi2Fatal`` no function at all is called on any instance of that
        FMU, not even ``fmi2FreeInstance`` (FMI 2.0: "it is not possible to call
        any other function for any of the FMU instances"); the instances are
        leaked.  pythonfmu 0.7.0 makes this necessary: its exception handler
        releases the instance's Python objects and its destructor releases them
        again, which corrupts the interpreter (a segfault at a later garbage
        collection, measured in about half of the test sessions when the fatal
        instance was freed).
        """
        first: CosimError | None = None
        fatal = {u.path for u in self.units if u.failed is not None and u.failed >= 4}
        for u in self.units:
            s = u.slave
            if s is None:
                continue
            if u.path in fatal:
                if u.ptr is not None:
                    log.warning("%s: not freed after fmi2Fatal of %s (leaked on purpose)", u.name, u.path.name)
                u.ptr = None
                u.slave = None
                continue
            try:
                if u.ptr is not None:
                    if u.exited and u.failed is None:
                        st = s._functions["fmi2Terminate"](u.ptr)
                        if st > 1:
                            u.failed = st
                            if normal and first is None:
                                first = self._fail(u, "fmi2Terminate", self.t0 + self.steps_done * self.h, st)
                    s._functions["fmi2FreeInstance"](u.ptr)
                    u.ptr = None
                # No freeLibrary (dlclose): the next run's dlopen of the same
                # extracted path takes the loaded library again, and a pythonfmu
                # binary must stay mapped while the interpreter holds objects it made.
            except Exception as exc:  # pragma: no cover - defensive
                log.warning("%s: teardown failed: %s", u.name, exc)
            u.slave = None
        return first

    def result(self, wall: float, timings: dict[str, float]) -> Result:
        rows = self.rows_done
        data = self.data[:rows]
        if rows < self.n_rows:
            data = data.copy()
        data["time"] = self.t0 + (np.arange(rows, dtype=np.int64) * self.m) * self.h
        for j, name in enumerate(self.bool_cols):
            data[name] = self.bstage[:rows, j] != 0
        messages = {u.name: self.sink.of(u.name) for u in self.units}
        return Result(self.system, data, wall, self.steps_done, messages, self.warnings, timings, list(self.order))


def loop_source(system: System) -> str:
    """The Python source of the generated stepping loop (for inspection; no FMU is loaded)."""
    res = _resolution(system)
    with _LogSink() as sink:
        m = _Master(res, sink)
        for u in m.units:  # placeholders for the objects the loop binds
            u.ptr = c_void_p(0)
            u.fn = {n: (lambda *a: 0) for n in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger",
                                                 "fmi2SetInteger", "fmi2GetBoolean", "fmi2SetBoolean")}
        return m.build_loop()


def run(system: System, out_dir: Union[str, Path, None] = None,
        progress: Callable[[float, float], None] | None = None) -> Result:
    """Run a co-simulation.

    Parameters
    ----------
    system
        The system; validated first (:func:`cosim.system.validate`).
    out_dir
        If given, ``results.csv`` (fmpy CSV format) and ``system.toml`` are
        written there, also after a failure (with the rows recorded so far).
    progress
        Called as ``progress(t_sim, t_wall)`` about every 0.5 s of wall time
        and at the end; ``t_sim`` [s] simulated, ``t_wall`` [s] elapsed.

    Returns
    -------
    Result

    Raises
    ------
    SystemDescriptionError
        With every problem found before anything runs.
    CosimError
        If an FMU fails; ``.result`` holds the partial result.
    """
    wall0 = time.perf_counter()
    res = resolve(system)
    if res.errors:
        raise SystemDescriptionError(res.errors)
    timings: dict[str, float] = {}
    with _LogSink() as sink:
        master = _Master(res, sink)
        for w in master.warnings:
            log.info("%s", w)
        error: BaseException | None = None
        try:
            master.load()
            master.build_loop()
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
        wall = time.perf_counter() - wall0
        result = master.result(wall, timings)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        result.write_csv(out / "results.csv")
        (out / "system.toml").write_text(dump_system(system), encoding="utf-8")
    if error is None:
        error = term_error
    if error is not None:
        if isinstance(error, CosimError):
            error.messages = result.messages.get(error.component, error.messages)
            error.result = result
        raise error
    return result
