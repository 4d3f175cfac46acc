"""Child side: drive one FMU through raw FMI 2.0 calls that return a status.

The FMI host layer (:mod:`cosim.engine.fmi`) loads the FMU, routes its log and refuses any call
after fatal (:class:`AfterFatal`); this module adds what the checks need on top.  Every call goes
through :meth:`Instance.call`, which

- writes the call (function and arguments) into a small memory-mapped trace
  file before calling, so that if the call crashes the process the parent
  still knows which FMI call it was;
- never raises on a status: it returns it (0 ok ... 4 fatal);
- keeps the messages of status error or worse logged during the call.
"""

from __future__ import annotations

import math
import mmap
import os
from ctypes import c_double, c_int, c_uint, c_void_p
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from ..fmi import (DISCARD, ERROR, FATAL, OK, STATUS_NAMES, WARNING, AfterFatal, Library2, LoadError, LogSink,
                   status_name)
from .model import Model, Options, read_model

__all__ = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "STATUS", "AfterFatal", "LoadError", "Driver", "Instance",
           "InputSignal", "grid", "parameter_values", "status_name"]

STATUS = STATUS_NAMES
TRACE_BYTES = 1024
#: Log messages kept per instance.
_KEEP = 200


# --------------------------------------------------------------------------- trace

class _Trace:
    """The current FMI call, in a memory-mapped file the parent reads after a crash."""

    def __init__(self, path: Optional[str]):
        self.map = None
        if path:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
            os.ftruncate(fd, TRACE_BYTES)
            self.map = mmap.mmap(fd, TRACE_BYTES)
            os.close(fd)

    def write(self, text: str) -> None:
        if self.map is not None:
            b = text.encode("utf-8", "replace")[:TRACE_BYTES - 1]
            self.map[:len(b) + 1] = b + b"\0"


def read_trace(path: str) -> str:
    try:
        return Path(path).read_bytes().split(b"\0", 1)[0].decode("utf-8", "replace")
    except OSError:
        return ""


# --------------------------------------------------------------------------- inputs and grids

class InputSignal:
    """Inputs from a CSV (``time`` first, then input names): Real columns
    interpolated linearly, Integer/Boolean ones held (previous sample)."""

    def __init__(self, model: Model, csv: str):
        from fmpy.util import read_csv

        data = read_csv(csv)
        names = data.dtype.names
        inputs = {v.name: v for v in model.inputs}
        unknown = [n for n in names[1:] if n not in inputs]
        if unknown:
            raise ValueError(f"{csv}: columns {unknown} are not inputs of {model.name} "
                             f"(its inputs: {list(inputs)[:20]})")
        self.t = np.asarray(data[names[0]], dtype=float)
        self.cols = [(inputs[n], np.asarray(data[n], dtype=float)) for n in names[1:]]

    def __call__(self, t: float) -> dict:
        out = {}
        for v, y in self.cols:
            if v.type == "Real":
                out[v.name] = float(np.interp(t, self.t, y))
            else:
                k = max(0, int(np.searchsorted(self.t, t, side="right")) - 1)
                out[v.name] = int(y[k]) if v.type != "Boolean" else bool(y[k])
        return out


def parameter_values(model: Model, pairs) -> dict:
    """``--set`` pairs ``(name, value)`` as typed values by variable name.

    Raises
    ------
    ValueError
        A name that is no parameter of the model, or a value that is not of its type.
    """
    by_name = {v.name: v for v in model.md.modelVariables}
    out = {}
    for name, value in pairs:
        v = by_name.get(name)
        if v is None or v.causality != "parameter":
            params = [p.name for p in model.variables("parameter")]
            near = [p for p in params if p.lower().startswith(str(name).lower()[:3])][:5]
            raise ValueError(f"{name!r} is not a parameter of {model.name}"
                             + (f" ({v.causality})" if v is not None else "")
                             + f"; its parameters: {near or params[:10]}")
        text = str(value).strip()
        try:
            if v.type == "Real":
                out[name] = float(text)
            elif v.type in ("Integer", "Enumeration"):
                out[name] = int(text)
            elif v.type == "Boolean":
                if text.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                out[name] = text.lower() in ("true", "1")
            else:
                raise ValueError(f"{v.type} parameters cannot be set by the checker")
        except ValueError as exc:
            raise ValueError(f"{name} = {value!r}: not a {v.type} value ({exc})") from None
    return out


def grid(start: float, stop: float, h: float, variable_ok: bool = True) -> np.ndarray:
    """Communication points ``start + k h`` (integer counter) ending exactly at
    ``stop``: a shortened last step if ``variable_ok``, else the last whole step."""
    n = (stop - start) / h
    k = int(math.floor(n + 1e-9))
    pts = start + h * np.arange(k + 1)
    if abs(n - round(n)) <= 1e-9 * max(1.0, n):
        pts[-1] = stop
    elif variable_ok:
        pts = np.append(pts, stop)
    return pts


# --------------------------------------------------------------------------- instances

class Instance:
    """One FMI 2.0 co-simulation instance of a :class:`Driver`'s FMU (a host-layer
    :class:`~cosim.engine.fmi.Instance2` with the trace and the per-call error messages)."""

    def __init__(self, driver: "Driver", name: str):
        self.driver = driver
        self.name = name
        self.last = ""
        #: messages of status fmi2Error or worse the FMU logged during the last call
        self.logged_errors: list[str] = []
        self.driver.trace.write(f"fmi2Instantiate({name!r})")
        try:
            self.host = driver.lib.instantiate(name, driver.sink)
        except LoadError:
            raise LoadError("fmi2Instantiate", f"fmi2Instantiate({name!r}) returned NULL; "
                            f"log: {self.log_tail()}") from None
        self.c = self.host.handle

    @property
    def fatal(self) -> bool:
        return self.host.fatal

    @property
    def freed(self) -> bool:
        return self.host.freed

    # -- raw calls
    def call(self, fname: str, *args, show: str = "") -> int:
        if self.host.fatal:
            raise AfterFatal(f"{self.name}: {fname} after fmi2Fatal")
        self.last = f"{fname}({show})" if show else f"{fname}()"
        self.driver.trace.write(f"{self.name}: {self.last}")
        before = self.host.errors_logged()
        st = self.host.call(fname, *args)
        n = self.host.errors_logged() - before
        self.logged_errors = self.errors[-n:] if n > 0 else []
        return st

    def setup(self, start: float, stop: float | None = None, tol: float | None = None) -> int:
        return self.call("fmi2SetupExperiment", tol is not None, tol or 0.0, start, stop is not None,
                         stop if stop is not None else 0.0, show=f"start={start:g}, stop={stop}")

    def enter(self) -> int:
        return self.call("fmi2EnterInitializationMode")

    def exit(self) -> int:
        return self.call("fmi2ExitInitializationMode")

    def step(self, t: float, h: float) -> int:
        return self.call("fmi2DoStep", c_double(t), c_double(h), 1, show=f"{t:.9g}, {h:.9g}")

    def terminate(self) -> int:
        return self.call("fmi2Terminate")

    def reset(self) -> int:
        return self.call("fmi2Reset")

    def free(self) -> None:
        """fmi2FreeInstance, unless the instance returned fatal (then it is leaked on purpose)."""
        if not self.host.freed and not self.host.fatal:
            self.driver.trace.write(f"{self.name}: fmi2FreeInstance()")
        self.host.free()

    # -- values
    def set(self, values: Mapping[str, Any]) -> int:
        """Set variables by name; the worst status wins."""
        worst = OK
        groups: dict[str, tuple[list, list]] = {}
        for n, val in values.items():
            v = self.driver.vars[n]
            kind = "Integer" if v.type == "Enumeration" else v.type
            vrs, vals = groups.setdefault(kind, ([], []))
            vrs.append(v.valueReference)
            vals.append(val)
        for kind, (vrs, vals) in groups.items():
            ctype = {"Real": c_double, "Integer": c_int, "Boolean": c_int}[kind]
            conv = {"Real": float, "Integer": int, "Boolean": lambda x: 1 if x else 0}[kind]
            show = ", ".join(f"{self.driver.names[(kind, vr)]}={val!r}" for vr, val in zip(vrs, vals))[:300]
            st = self.call(f"fmi2Set{kind}", (c_uint * len(vrs))(*vrs), len(vrs),
                           (ctype * len(vrs))(*map(conv, vals)), show=show)
            worst = max(worst, st)
            if st >= FATAL:
                break
        return worst

    def get(self, variables: Sequence) -> tuple[int, list[float]]:
        """``(worst status, values as floats)`` of model variables (fmpy ScalarVariable objects)."""
        out: list[float] = [math.nan] * len(variables)
        worst = OK
        groups: dict[str, list[tuple[int, int]]] = {}
        for i, v in enumerate(variables):
            kind = "Integer" if v.type == "Enumeration" else v.type
            groups.setdefault(kind, []).append((i, v.valueReference))
        for kind, items in groups.items():
            ctype = {"Real": c_double, "Integer": c_int, "Boolean": c_int}[kind]
            vrs = (c_uint * len(items))(*[vr for _, vr in items])
            buf = (ctype * len(items))()
            st = self.call(f"fmi2Get{kind}", vrs, len(items), buf, show=f"{len(items)} values")
            worst = max(worst, st)
            if st >= FATAL:
                break
            for (i, _), x in zip(items, buf):
                out[i] = float(x)
        return worst, out

    # -- FMU state (the host layer's calls, traced here)
    def _traced(self, fname: str, show: str, thunk: Callable[[], Any]) -> Any:
        if self.host.fatal:
            raise AfterFatal(f"{self.name}: {fname} after fmi2Fatal")
        self.last = f"{fname}({show})"
        self.driver.trace.write(f"{self.name}: {self.last}")
        before = self.host.errors_logged()
        out = thunk()
        n = self.host.errors_logged() - before
        self.logged_errors = self.errors[-n:] if n > 0 else []
        return out

    def get_state(self) -> tuple[int, c_void_p]:
        return self._traced("fmi2GetFMUstate", "", self.host.get_state)

    def set_state(self, s: c_void_p) -> int:
        return self._traced("fmi2SetFMUstate", "", lambda: self.host.set_state(s))

    def free_state(self, s: c_void_p) -> int:
        return self._traced("fmi2FreeFMUstate", "", lambda: self.host.free_state(s))

    def serialize(self, s: c_void_p) -> tuple[int, bytes]:
        return self._traced("fmi2SerializeFMUstate", "", lambda: self.host.serialize(s))

    def deserialize(self, blob: bytes) -> tuple[int, c_void_p]:
        return self._traced("fmi2DeSerializeFMUstate", f"{len(blob)} bytes", lambda: self.host.deserialize(blob))

    # -- log
    def log_tail(self, n: int = 5) -> list[str]:
        return [f"[{status_name(m.status)}] {m.message}" for m in self.driver.sink.of(self.name)[-n:]]

    @property
    def errors(self) -> list[str]:
        return [m.message for m in self.driver.sink.of(self.name) if m.status >= ERROR]


class Driver:
    """One FMU loaded in this (child) process: the library and its functions.

    Parameters
    ----------
    fmu, unzip_dir
        The archive and where it is extracted.
    options
        The checker's :class:`Options` (experiment, inputs).
    trace_path
        The memory-mapped trace file shared with the parent.
    """

    def __init__(self, fmu: str, unzip_dir: str, options: Options, trace_path: Optional[str] = None):
        self.trace = _Trace(trace_path)
        self.options = options
        self.model = read_model(fmu, unzip_dir)
        md = self.model.md
        self.vars = {v.name: v for v in md.modelVariables}
        self.names = {("Integer" if v.type == "Enumeration" else v.type, v.valueReference): v.name
                      for v in md.modelVariables}
        self.trace.write("load the shared library")
        self.lib = Library2(self.model.unzip_dir, md)
        self.f = self.lib.functions
        #: the log of every instance of this driver (the most recent messages of each)
        self.sink = LogSink(keep=_KEEP)
        self.start, self.stop, self.h, self.note = self.model.experiment(options)
        self.variable_ok = self.model.flags["canHandleVariableCommunicationStepSize"]
        self.signal: Optional[Callable[[float], dict]] = InputSignal(self.model, options.inputs) \
            if options.inputs else None
        self.outputs = self.model.outputs
        self.parameters = parameter_values(self.model, options.parameters)
        self._count = 0

    def instance(self, label: str) -> Instance:
        self._count += 1
        return Instance(self, f"{self.model.identifier}-{label}-{self._count}")

    def points(self, h: float | None = None) -> np.ndarray:
        return grid(self.start, self.stop, h or self.h, self.variable_ok)

    def inputs_at(self, t: float) -> dict:
        return self.signal(t) if self.signal else {}

    def init_values(self, t: float) -> dict:
        """What is set in initialization mode: the ``--set`` parameters, then the inputs at ``t``."""
        return {**self.parameters, **self.inputs_at(t)}
