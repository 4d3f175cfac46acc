"""FMI 3.0 co-simulation on fmpy's ``FMU3Slave``: the library and :class:`Instance3`, with the
method names of :class:`~cosim.engine.fmi.fmi2.Instance2` where FMI has the same concept.

Setup: FMI 3.0 has no ``setupExperiment``; :meth:`Instance3.setup` keeps the experiment and
:meth:`Instance3.enter_initialization` passes it to ``fmi3EnterInitializationMode``.
Values: ``get_<type>(vrs, n_values=None)``; ``n_values`` is the number of scalars, larger than
``len(vrs)`` when some variables are arrays (FMI 3.0 §2.2.6.2: serialized row-major).
"""

from __future__ import annotations

import ctypes
from ctypes import (POINTER, byref, c_bool, c_char_p, c_double, c_float, c_int8, c_int16, c_int32, c_int64,
                    c_size_t, c_uint, c_uint8, c_uint16, c_uint32, c_uint64, c_void_p)
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence, Union

from .archive import resource_path
from .instance import BaseInstance, LoadError, StepResult, binary_load_error
from .logger import LogSink, fmi3_logger, route3, unroute
from .status import WARNING

__all__ = ["Library3", "Instance3", "TYPES3", "IntermediateUpdate", "DiscreteStates", "may_return_early"]

#: FMI 3.0 numeric and Boolean types: name -> ctypes type.
TYPES3: dict[str, Any] = {"Float32": c_float, "Float64": c_double, "Int8": c_int8, "UInt8": c_uint8,
                          "Int16": c_int16, "UInt16": c_uint16, "Int32": c_int32, "UInt32": c_uint32,
                          "Int64": c_int64, "UInt64": c_uint64, "Boolean": c_bool}


def may_return_early(md: Any) -> bool:
    """True if an FMI 3.0 FMU declares that ``fmi3DoStep`` may return early: ``mightReturnEarlyFromDoStep``
    (on its own volition) or ``canReturnEarlyAfterIntermediateUpdate`` (FMI 3.0, co-simulation capability
    flags).  The master instantiates such an FMU with ``earlyReturnAllowed`` and completes each step it
    returns from early (``docs/architecture.md``, "Early return")."""
    cs = getattr(md, "coSimulation", None)
    return bool(getattr(cs, "mightReturnEarlyFromDoStep", False) or
                getattr(cs, "canReturnEarlyAfterIntermediateUpdate", False))


class IntermediateUpdate(NamedTuple):
    """The arguments of one ``fmi3IntermediateUpdateCallback`` call (FMI 3.0 §4.2.2), as the FMU passed them.

    ``in_step`` is False for a call the FMU made outside ``fmi3DoStep``; ``step`` is the step
    ``(currentCommunicationPoint, communicationStepSize)`` in progress (None outside one).
    """

    time: float
    set_requested: bool
    get_allowed: bool
    step_finished: bool
    can_return_early: bool
    in_step: bool
    step: tuple[float, float] | None


class DiscreteStates(NamedTuple):
    """What ``fmi3UpdateDiscreteStates`` returns besides its status."""

    need_update: bool
    terminate: bool
    nominals_changed: bool
    values_changed: bool
    next_event_defined: bool
    next_event_time: float


#: the Python callback the importer gives for intermediate updates: called with an
#: :class:`IntermediateUpdate`, it returns None or an early-return time [s] to request
OnUpdate = Callable[[IntermediateUpdate], "float | None"]


class Library3:
    """The binary of an extracted FMI 3.0 FMU, loaded (fmpy's ``FMU3Slave``)."""

    version = "3.0"

    def __init__(self, unzip_dir: Union[str, Path], md: Any):
        from fmpy.fmi3 import FMU3Slave

        self.unzip_dir = str(unzip_dir)
        self.md = md
        try:
            self.slave = FMU3Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName="cosim")
        except Exception as exc:
            raise binary_load_error(self.unzip_dir, exc) from exc
        #: the raw FMI functions by name (fmpy's prototypes)
        self.functions: dict[str, Any] = self.slave._functions

    def instantiate(self, name: str, sink: LogSink, logging_on: bool = True, event_mode: bool = False,
                    early_return: bool = False, on_update: OnUpdate | None = None) -> "Instance3":
        """A new :class:`Instance3` (``fmi3InstantiateCoSimulation``; ``on_update``: see :class:`Instance3`)."""
        return Instance3(self, name, sink, logging_on, event_mode, early_return, on_update)


def _typed(kind: str):
    ctype = TYPES3[kind]

    def get(self, vrs: Sequence[int], n_values: int | None = None) -> tuple[int, list]:
        n = len(vrs)
        m = n if n_values is None else int(n_values)
        buf = (ctype * m)()
        st = self.call(f"fmi3Get{kind}", (c_uint * n)(*vrs), n, buf, m)
        return st, list(buf)

    def set_(self, vrs: Sequence[int], values: Sequence) -> int:
        n, m = len(vrs), len(values)
        return self.call(f"fmi3Set{kind}", (c_uint * n)(*vrs), n, (ctype * m)(*values), m)

    get.__doc__ = f"``fmi3Get{kind}``: ``(status, values)``."
    set_.__doc__ = f"``fmi3Set{kind}``: the status."
    return get, set_


class Instance3(BaseInstance):
    """One FMI 3.0 co-simulation instance (raw level; ``inst.checked.<method>`` raises).

    Parameters
    ----------
    on_update
        The importer's ``fmi3IntermediateUpdateCallback`` (None: NULL is passed).  Every call the
        FMU makes is kept in :attr:`updates` (:class:`IntermediateUpdate`) before ``on_update``
        sees it; an exception raised by ``on_update`` never leaves the callback (it would unwind
        through the FMU's C frames): it is kept in :attr:`update_errors` and no early return is
        requested.
    """

    version = "3.0"

    def __init__(self, lib: Library3, name: str, sink: LogSink, logging_on: bool = True, event_mode: bool = False,
                 early_return: bool = False, on_update: OnUpdate | None = None):
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback

        super().__init__(name, sink)
        #: every intermediate update the FMU made, in order
        self.updates: list[IntermediateUpdate] = []
        #: exceptions raised by ``on_update`` (caught in the callback), as text
        self.update_errors: list[str] = []
        self._step: tuple[float, float] | None = None
        self.lib = lib
        self.functions = lib.functions
        self.slave = lib.slave
        self._experiment: tuple[float | None, float, float | None] = (None, 0.0, None)
        sink.forget(name)
        self.env = route3(sink, name)
        self._on_update = on_update
        # kept on the instance: ctypes must not collect the callback while the FMU may call it
        self._update = (fmi3IntermediateUpdateCallback(self._intermediate_update) if on_update is not None
                        else fmi3IntermediateUpdateCallback())
        self.last_call = "fmi3InstantiateCoSimulation"
        inst = self.functions["fmi3InstantiateCoSimulation"](
            name.encode("utf-8"), lib.md.guid.encode("utf-8"), resource_path(lib.unzip_dir).encode("utf-8"),
            False, bool(logging_on), bool(event_mode), bool(early_return), (c_uint * 0)(), 0,
            c_void_p(self.env), fmi3_logger(), self._update)
        if not inst:
            unroute(self.env)
            raise LoadError("fmi3InstantiateCoSimulation", "returned NULL")
        self.handle = c_void_p(inst)
        self.ptr = self.handle
        self.slave.component = inst

    # -- lifecycle
    def setup(self, start: float, stop: float | None = None, tolerance: float | None = None) -> int:
        """Keep the experiment for :meth:`enter_initialization` (FMI 3.0 has no setupExperiment)."""
        self.time = float(start)
        self._experiment = (tolerance, float(start), stop)
        return 0

    def enter_initialization(self) -> int:
        tol, start, stop = self._experiment
        return self.call("fmi3EnterInitializationMode", tol is not None, tol or 0.0, start, stop is not None,
                         stop if stop is not None else 0.0)

    def exit_initialization(self) -> int:
        return self.call("fmi3ExitInitializationMode")

    def enter_step_mode(self) -> int:
        return self.call("fmi3EnterStepMode")

    def enter_event_mode(self) -> int:
        return self.call("fmi3EnterEventMode")

    def update_discrete_states(self) -> tuple[int, DiscreteStates]:
        """``fmi3UpdateDiscreteStates``: ``(status, DiscreteStates)``."""
        flags = [c_bool() for _ in range(5)]
        t_next = c_double(float("nan"))
        st = self.call("fmi3UpdateDiscreteStates", *(byref(f) for f in flags), byref(t_next))
        return st, DiscreteStates(*(bool(f.value) for f in flags), float(t_next.value))

    def enter_configuration_mode(self) -> int:
        return self.call("fmi3EnterConfigurationMode")

    def exit_configuration_mode(self) -> int:
        return self.call("fmi3ExitConfigurationMode")

    def _intermediate_update(self, env, t, set_requested, get_allowed, finished, can_return_early, early_requested,
                             early_time) -> None:
        # called from C inside fmi3DoStep: nothing may raise out of here
        try:
            if early_requested:      # a NULL pointer from the FMU: no early return can be requested
                early_requested[0] = False
            u = IntermediateUpdate(float(t), bool(set_requested), bool(get_allowed), bool(finished),
                                   bool(can_return_early), self._step is not None, self._step)
            self.updates.append(u)
            want = self._on_update(u)
            if want is not None and u.can_return_early and early_requested and early_time:
                early_requested[0] = True
                early_time[0] = float(want)
        except BaseException as exc:  # noqa: BLE001 -- no Python exception may leave an FMI callback
            try:
                self.update_errors.append(f"{type(exc).__name__}: {exc}")
            except BaseException:  # noqa: BLE001
                pass

    def do_step(self, t: float, h: float, no_set_prior: bool = True) -> StepResult:
        """``fmi3DoStep`` with its flags terminateSimulation, earlyReturn and lastSuccessfulTime."""
        event, term, early, last = c_bool(), c_bool(), c_bool(), c_double(float("nan"))
        self._step = (float(t), float(h))
        try:
            st = self.call("fmi3DoStep", float(t), float(h), bool(no_set_prior), byref(event), byref(term),
                           byref(early), byref(last))
        finally:
            self._step = None
        if st <= WARNING:
            self.time = last.value if early.value else float(t) + float(h)
        return StepResult(st, bool(term.value), bool(early.value), float(last.value), bool(event.value))

    def terminate(self) -> int:
        return self.call("fmi3Terminate")

    def reset(self) -> int:
        return self.call("fmi3Reset")

    def free(self) -> None:
        """``fmi3FreeInstance``; after fatal nothing is called (the instance is leaked on purpose)."""
        if not (self.freed or self.fatal):
            self.last_call = "fmi3FreeInstance"
            self.functions["fmi3FreeInstance"](self.handle)
            unroute(self.env)
        self.freed = True
        return None

    # -- values
    get_float32, set_float32 = _typed("Float32")
    get_float64, set_float64 = _typed("Float64")
    get_int8, set_int8 = _typed("Int8")
    get_uint8, set_uint8 = _typed("UInt8")
    get_int16, set_int16 = _typed("Int16")
    get_uint16, set_uint16 = _typed("UInt16")
    get_int32, set_int32 = _typed("Int32")
    get_uint32, set_uint32 = _typed("UInt32")
    get_int64, set_int64 = _typed("Int64")
    get_uint64, set_uint64 = _typed("UInt64")
    get_boolean, set_boolean = _typed("Boolean")

    def get_string(self, vrs: Sequence[int], n_values: int | None = None) -> tuple[int, list[str]]:
        n = len(vrs)
        m = n if n_values is None else int(n_values)
        buf = (c_char_p * m)()
        st = self.call("fmi3GetString", (c_uint * n)(*vrs), n, buf, m)
        return st, [(b or b"").decode("utf-8", "replace") for b in buf]

    def set_string(self, vrs: Sequence[int], values: Sequence[str]) -> int:
        n, m = len(vrs), len(values)
        return self.call("fmi3SetString", (c_uint * n)(*vrs), n,
                         (c_char_p * m)(*(str(v).encode("utf-8") for v in values)), m)

    # -- FMU state
    def get_state(self) -> tuple[int, c_void_p]:
        s = c_void_p()
        return self.call("fmi3GetFMUState", byref(s)), s

    def set_state(self, state: c_void_p) -> int:
        return self.call("fmi3SetFMUState", state)

    def free_state(self, state: c_void_p) -> int:
        return self.call("fmi3FreeFMUState", byref(state))

    def serialize(self, state: c_void_p) -> tuple[int, bytes]:
        size = c_size_t()
        st = self.call("fmi3SerializedFMUStateSize", state, byref(size))
        if st > WARNING:
            return st, b""
        buf = ctypes.create_string_buffer(size.value)
        st2 = self.call("fmi3SerializeFMUState", state, ctypes.cast(buf, POINTER(c_uint8)), size)
        return max(st, st2), buf.raw

    def deserialize(self, blob: bytes) -> tuple[int, c_void_p]:
        s = c_void_p()
        buf = ctypes.create_string_buffer(blob, len(blob))
        return self.call("fmi3DeserializeFMUState", ctypes.cast(buf, POINTER(c_uint8)), c_size_t(len(blob)),
                         byref(s)), s
