"""FMI 2.0 co-simulation on fmpy's ``FMU2Slave``: the library (one per loaded binary) and
:class:`Instance2`, whose methods return the status (raw level) or raise (``inst.checked``).

fmpy's ``FMU2Slave._functions`` (the raw FMI functions by name, with fmpy's argtypes) exists from
fmpy 0.3.26 on, the floor declared in ``pyproject.toml``.  :attr:`Instance2.fn` holds separate
function objects of the hot calls without argtypes, for a loop that passes preconverted ctypes
arguments (converting them costs more than the call).
"""

from __future__ import annotations

import ctypes
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any, Sequence, Union

from .archive import resource_uri
from .instance import BaseInstance, LoadError, StepResult, binary_load_error
from .logger import LogSink, fmi2_callbacks
from .status import DISCARD, OK, WARNING

__all__ = ["Library2", "Instance2", "RAW_NAMES"]

#: The FMI functions the generated loop calls without argtypes.
RAW_NAMES = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetInteger",
             "fmi2GetBoolean", "fmi2SetBoolean")
#: fmi2StatusKind fmi2Terminated
_TERMINATED = 3   # fmi2DoStepStatus 0, fmi2PendingStatus 1, fmi2LastSuccessfulTime 2, fmi2Terminated 3
_CTYPES = {"Real": c_double, "Integer": c_int, "Boolean": c_int}


class Library2:
    """The binary of an extracted FMI 2.0 FMU, loaded.

    Parameters
    ----------
    unzip_dir
        The extracted FMU.
    md
        Its model description (:func:`~cosim.engine.fmi.read_description`).
    """

    version = "2.0"

    def __init__(self, unzip_dir: Union[str, Path], md: Any):
        from fmpy.fmi2 import FMU2Slave

        self.unzip_dir = str(unzip_dir)
        self.md = md
        try:
            self.slave = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName="cosim")
        except Exception as exc:
            raise binary_load_error(self.unzip_dir, exc) from exc
        #: the raw FMI functions by name (fmpy's prototypes)
        self.functions: dict[str, Any] = self.slave._functions
        self.is_pythonfmu = (md.generationTool or "").startswith("PythonFMU")

    def raw_functions(self) -> dict[str, Any]:
        """New function objects of :data:`RAW_NAMES`: restype int, no argtypes."""
        out = {}
        for fname in RAW_NAMES:
            f = self.slave.dll[fname]  # a new object: fmpy's own (with argtypes) stay untouched
            f.restype = c_int
            f.argtypes = None
            out[fname] = f
        return out

    def instantiate(self, name: str, sink: LogSink, logging_on: bool = True, callbacks: Any = None,
                    resource: str | None = None) -> "Instance2":
        """A new :class:`Instance2` (``fmi2Instantiate`` as co-simulation)."""
        return Instance2(self, name, sink, logging_on, callbacks, resource)


class Instance2(BaseInstance):
    """One FMI 2.0 co-simulation instance.

    Raw level: each method returns the status (with the values, if any, as ``(status, ...)``);
    ``inst.checked.<method>`` raises :class:`~cosim.engine.errors.CosimError` instead.

    Attributes
    ----------
    fn
        The raw functions of :data:`RAW_NAMES` (restype int, no argtypes).
    ptr
        The ``fmi2Component`` as ``c_void_p``.
    slave
        The library's fmpy ``FMU2Slave``, pointed at this instance (its friendly methods raise
        fmpy's exception; see :meth:`fmpy_call`).
    """

    version = "2.0"

    def __init__(self, lib: Library2, name: str, sink: LogSink, logging_on: bool = True, callbacks: Any = None,
                 resource: str | None = None):
        super().__init__(name, sink)
        self.lib = lib
        self.functions = lib.functions
        self.slave = lib.slave
        sink.forget(name)
        self.callbacks = callbacks if callbacks is not None else fmi2_callbacks(sink, proxy=not lib.is_pythonfmu)
        uri = resource if resource is not None else resource_uri(lib.unzip_dir, lib.md.generationTool)
        self.last_call = "fmi2Instantiate"
        comp = self.functions["fmi2Instantiate"](name.encode("utf-8"), 1, lib.md.guid.encode("utf-8"),
                                                 uri.encode("utf-8"), byref(self.callbacks), 0,
                                                 1 if logging_on else 0)
        if not comp:
            raise LoadError("fmi2Instantiate", "returned NULL")
        self.handle = c_void_p(comp)
        self.ptr = self.handle
        self.slave.component = comp
        self.slave.callbacks = self.callbacks
        self.fn = lib.raw_functions()

    # -- lifecycle
    def setup(self, start: float, stop: float | None = None, tolerance: float | None = None) -> int:
        self.time = float(start)
        return self.call("fmi2SetupExperiment", tolerance is not None, tolerance or 0.0, float(start),
                         stop is not None, float(stop) if stop is not None else 0.0)

    def enter_initialization(self) -> int:
        return self.call("fmi2EnterInitializationMode")

    def exit_initialization(self) -> int:
        return self.call("fmi2ExitInitializationMode")

    def do_step(self, t: float, h: float, no_set_prior: bool = True) -> StepResult:
        """``fmi2DoStep``; after a discard, whether the FMU ended the simulation (fmi2Terminated)."""
        st = self.call("fmi2DoStep", float(t), float(h), 1 if no_set_prior else 0)
        if st <= WARNING:
            self.time = float(t) + float(h)
            return StepResult(st, False, False, self.time)
        terminated = False
        if st == DISCARD:
            flag = c_int(0)
            if self.call("fmi2GetBooleanStatus", _TERMINATED, byref(flag)) == OK:
                terminated = bool(flag.value)
        return StepResult(st, terminated, False, float(t))

    def terminate(self) -> int:
        return self.call("fmi2Terminate")

    def reset(self) -> int:
        return self.call("fmi2Reset")

    def free(self) -> None:
        """``fmi2FreeInstance``; after fatal nothing is called (the instance is leaked on purpose)."""
        if self.freed or self.fatal:
            self.freed = True
            return None
        self.last_call = "fmi2FreeInstance"
        self.functions["fmi2FreeInstance"](self.handle)
        self.freed = True
        return None

    # -- values
    def _get(self, kind: str, vrs: Sequence[int]) -> tuple[int, list]:
        n = len(vrs)
        buf = (_CTYPES[kind] * n)()
        st = self.call(f"fmi2Get{kind}", (c_uint * n)(*vrs), n, buf)
        return st, list(buf)

    def _set(self, kind: str, vrs: Sequence[int], values: Sequence) -> int:
        n = len(vrs)
        conv = {"Real": float, "Integer": int, "Boolean": lambda x: 1 if x else 0}[kind]
        return self.call(f"fmi2Set{kind}", (c_uint * n)(*vrs), n, (_CTYPES[kind] * n)(*map(conv, values)))

    def get_float64(self, vrs: Sequence[int]) -> tuple[int, list[float]]:
        return self._get("Real", vrs)

    def set_float64(self, vrs: Sequence[int], values: Sequence[float]) -> int:
        return self._set("Real", vrs, values)

    def get_int32(self, vrs: Sequence[int]) -> tuple[int, list[int]]:
        return self._get("Integer", vrs)

    def set_int32(self, vrs: Sequence[int], values: Sequence[int]) -> int:
        return self._set("Integer", vrs, values)

    def get_boolean(self, vrs: Sequence[int]) -> tuple[int, list[bool]]:
        st, v = self._get("Boolean", vrs)
        return st, [bool(x) for x in v]

    def set_boolean(self, vrs: Sequence[int], values: Sequence[bool]) -> int:
        return self._set("Boolean", vrs, values)

    def get_string(self, vrs: Sequence[int]) -> tuple[int, list[str]]:
        n = len(vrs)
        buf = (c_char_p * n)()
        st = self.call("fmi2GetString", (c_uint * n)(*vrs), n, buf)
        return st, [(b or b"").decode("utf-8", "replace") for b in buf]

    def set_string(self, vrs: Sequence[int], values: Sequence[str]) -> int:
        n = len(vrs)
        return self.call("fmi2SetString", (c_uint * n)(*vrs), n,
                         (c_char_p * n)(*(str(v).encode("utf-8") for v in values)))

    get_real, set_real, get_integer, set_integer = get_float64, set_float64, get_int32, set_int32

    # -- FMU state
    def get_state(self) -> tuple[int, c_void_p]:
        s = c_void_p()
        return self.call("fmi2GetFMUstate", byref(s)), s

    def set_state(self, state: c_void_p) -> int:
        return self.call("fmi2SetFMUstate", state)

    def free_state(self, state: c_void_p) -> int:
        return self.call("fmi2FreeFMUstate", byref(state))

    def serialize(self, state: c_void_p) -> tuple[int, bytes]:
        size = c_size_t()
        st = self.call("fmi2SerializedFMUstateSize", state, byref(size))
        if st > WARNING:
            return st, b""
        buf = ctypes.create_string_buffer(size.value)
        st2 = self.call("fmi2SerializeFMUstate", state, buf, size)
        return max(st, st2), buf.raw

    def deserialize(self, blob: bytes) -> tuple[int, c_void_p]:
        s = c_void_p()
        buf = ctypes.create_string_buffer(blob, len(blob))
        return self.call("fmi2DeSerializeFMUstate", buf, c_size_t(len(blob)), byref(s)), s

    # -- fmpy's friendly methods
    def fmpy_call(self, method: str, *args) -> int:
        """fmpy ``FMU2Slave.<method>(*args)`` on this instance (e.g. ``"doStep"``); the status
        instead of fmpy's exception, with the after-fatal refusal of :meth:`call`."""
        from fmpy.fmi1 import FMICallException

        if self.fatal or self.freed:
            return self.call(method)  # raises AfterFatal
        self.slave.component = self.handle.value
        self.slave.callbacks = self.callbacks
        self.last_call = method
        try:
            getattr(self.slave, method)(*args)
            return OK
        except FMICallException as exc:
            if exc.status >= 4:
                self.fatal = True
            return int(exc.status)
