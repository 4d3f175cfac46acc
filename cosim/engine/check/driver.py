"""Child side: drive one FMU through raw FMI 2.0 calls that return a status.

Every call goes through :meth:`Instance.call`, which

- writes the call (function and arguments) into a small memory-mapped trace
  file before calling, so that if the call crashes the process the parent
  still knows which FMI call it was;
- never raises on a status: it returns it (0 ok ... 4 fatal);
- refuses any call on an instance that returned ``fmi2Fatal`` (FMI 2.0.4
  §2.1.3: "it is not possible to call any other function for any of the FMU
  instances"; pythonfmu 0.7.0 frees the slave on a Python exception, so a call
  after it reads freed memory) by raising :class:`AfterFatal`.

One logger callback lives as long as the process (fmpy's printf proxy keeps a
single global pointer to the last logger it wrapped).  pythonfmu FMUs send
finished messages and get the callback directly (a ``%s`` in a message would
crash the proxy); others go through fmpy's proxy.
"""

from __future__ import annotations

import ctypes
import math
import mmap
import os
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from .model import Model, Options, read_model

__all__ = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "STATUS", "AfterFatal", "LoadError", "Driver", "Instance",
           "InputSignal", "grid", "parameter_values", "status_name"]

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
STATUS = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
TRACE_BYTES = 1024


def status_name(s: int | None) -> str:
    if s is None:
        return "no status"
    return STATUS[s] if 0 <= s < len(STATUS) else f"illegal status {s}"


class AfterFatal(Exception):
    """A check tried to call an instance after it returned fmi2Fatal."""


class LoadError(RuntimeError):
    """The FMU's shared library cannot be loaded, or fmi2Instantiate returned NULL."""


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


# --------------------------------------------------------------------------- logger

#: instance name -> [(status, category, message)]
MESSAGES: dict[str, list[tuple[int, str, str]]] = {}
#: instance name -> number of messages of status fmi2Error or worse logged so far (never trimmed)
ERROR_COUNT: dict[str, int] = {}
_KEEP = 200


def _on_log(env, instance, status, category, message) -> None:
    try:
        name = instance.decode("utf-8", "replace") if instance else "?"
        q = MESSAGES.setdefault(name, [])
        q.append((int(status), (category or b"").decode("utf-8", "replace"),
                  (message or b"").decode("utf-8", "replace")))
        if int(status) >= ERROR:
            ERROR_COUNT[name] = ERROR_COUNT.get(name, 0) + 1
        if len(q) > 2 * _KEEP:
            del q[:-_KEEP]
    except Exception:  # never raise into C
        pass


_CALLBACKS: dict[bool, Any] = {}
_LOGGER = None


def _callbacks(proxy: bool):
    global _LOGGER
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    if proxy not in _CALLBACKS:
        if _LOGGER is None:
            _LOGGER = fmi2CallbackLoggerTYPE(_on_log)
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        if proxy:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
        _CALLBACKS[proxy] = cb
    return _CALLBACKS[proxy]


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
    """One FMI 2.0 co-simulation instance of a :class:`Driver`'s FMU."""

    def __init__(self, driver: "Driver", name: str):
        self.driver = driver
        self.name = name
        self.fatal = False
        self.freed = False
        self.last = ""
        #: messages of status fmi2Error or worse the FMU logged during the last call
        self.logged_errors: list[str] = []
        md = driver.model.md
        cb = _callbacks(proxy=not driver.model.is_pythonfmu)
        uri = Path(driver.model.unzip_dir, "resources").as_uri()
        MESSAGES.pop(name, None)
        ERROR_COUNT.pop(name, None)
        self.driver.trace.write(f"fmi2Instantiate({name!r})")
        comp = driver.f["fmi2Instantiate"](name.encode("utf-8"), 1, md.guid.encode("utf-8"), uri.encode("utf-8"),
                                           byref(cb), 0, 1)
        if not comp:
            raise LoadError(f"fmi2Instantiate({name!r}) returned NULL; log: {self.log_tail()}")
        self.c = c_void_p(comp)

    # -- raw calls
    def call(self, fname: str, *args, show: str = "") -> int:
        if self.fatal:
            raise AfterFatal(f"{self.name}: {fname} after fmi2Fatal")
        self.last = f"{fname}({show})" if show else f"{fname}()"
        self.driver.trace.write(f"{self.name}: {self.last}")
        before = ERROR_COUNT.get(self.name, 0)
        st = int(self.driver.f[fname](self.c, *args))
        n = ERROR_COUNT.get(self.name, 0) - before
        self.logged_errors = ([m for s, _, m in MESSAGES.get(self.name, []) if s >= ERROR][-n:] if n > 0 else [])
        if st >= FATAL:
            self.fatal = True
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
        if not self.freed and not self.fatal:
            self.freed = True
            self.driver.trace.write(f"{self.name}: fmi2FreeInstance()")
            self.driver.f["fmi2FreeInstance"](self.c)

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

    # -- FMU state
    def get_state(self) -> tuple[int, c_void_p]:
        s = c_void_p()
        return self.call("fmi2GetFMUstate", byref(s)), s

    def set_state(self, s: c_void_p) -> int:
        return self.call("fmi2SetFMUstate", s)

    def free_state(self, s: c_void_p) -> int:
        return self.call("fmi2FreeFMUstate", byref(s))

    def serialize(self, s: c_void_p) -> tuple[int, bytes]:
        size = c_size_t()
        st = self.call("fmi2SerializedFMUstateSize", s, byref(size))
        if st > WARNING:
            return st, b""
        buf = ctypes.create_string_buffer(size.value)
        st2 = self.call("fmi2SerializeFMUstate", s, buf, size, show=f"{size.value} bytes")
        return max(st, st2), buf.raw

    def deserialize(self, blob: bytes) -> tuple[int, c_void_p]:
        s = c_void_p()
        buf = ctypes.create_string_buffer(blob, len(blob))
        return self.call("fmi2DeSerializeFMUstate", buf, c_size_t(len(blob)), byref(s),
                         show=f"{len(blob)} bytes"), s

    # -- log
    def log_tail(self, n: int = 5) -> list[str]:
        return [f"[{status_name(s)}] {m}" for s, _, m in MESSAGES.get(self.name, [])[-n:]]

    @property
    def errors(self) -> list[str]:
        return [m for s, _, m in MESSAGES.get(self.name, []) if s >= ERROR]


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
        from fmpy.fmi2 import FMU2Slave

        self.trace = _Trace(trace_path)
        self.options = options
        self.model = read_model(fmu, unzip_dir)
        md = self.model.md
        self.vars = {v.name: v for v in md.modelVariables}
        self.names = {("Integer" if v.type == "Enumeration" else v.type, v.valueReference): v.name
                      for v in md.modelVariables}
        self.trace.write("load the shared library")
        try:
            self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(self.model.unzip_dir),
                                   modelIdentifier=self.model.identifier, instanceName="fmucheck")
        except Exception as exc:
            raise LoadError(f"cannot load the FMU's binary for this platform: {exc}") from exc
        self.f = {}
        for name, fn in self.slave._functions.items():
            self.f[name] = fn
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
