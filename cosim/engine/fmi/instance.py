"""What FMI 2.0 and 3.0 instances share: the raw call that returns the status and refuses any
call after fatal, the log of the instance, and the checked level that raises
:class:`~cosim.engine.errors.CosimError` above warning.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, NamedTuple

from ..errors import CosimError
from .logger import LogSink
from .status import ERROR, FATAL, WARNING, AfterFatal

__all__ = ["BaseInstance", "Checked", "StepResult", "LoadError"]


class LoadError(RuntimeError):
    """An FMU's binary could not be loaded, or instantiate returned NULL (``call`` names the step)."""

    def __init__(self, call: str, detail: str):
        self.call = call
        self.detail = detail
        super().__init__(f"{call}: {detail}")


def binary_load_error(unzip_dir: str, exc: BaseException) -> LoadError:
    """The :class:`LoadError` of a binary that did not load (``exc``, the loader's error), with what
    the extracted FMU's ``binaries/`` folder holds, so that a missing platform, a missing file and a
    library that fails to link read differently."""
    root = Path(unzip_dir) / "binaries"
    try:
        if not root.is_dir():
            held = "; the FMU has no binaries/ folder (a source-only FMU: compile it for this platform)"
        else:
            files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
            shown = ", ".join(files[:8]) + (f", ... ({len(files)} files)" if len(files) > 8 else "")
            held = f"; binaries/ holds: {shown}" if files else "; its binaries/ folder is empty"
    except OSError as err:
        held = f"; binaries/ cannot be listed ({err.strerror or err})"
    return LoadError("load", f"cannot load the FMU's binary for this platform: {exc}{held}")


class StepResult(NamedTuple):
    """What ``do_step`` returns.

    ``terminate``: the FMU asks to end the simulation (3.0 ``terminateSimulation``; 2.0
    ``fmi2GetBooleanStatus(fmi2Terminated)`` after a discard).  ``early_return`` and
    ``last_time`` [s]: 3.0 only (2.0: False and the end of the step).
    """

    status: int
    terminate: bool = False
    early_return: bool = False
    last_time: float = float("nan")
    event: bool = False


class BaseInstance:
    """One instantiated co-simulation FMU; subclasses are per FMI version.

    Attributes
    ----------
    name
        The instance name (the component's name in a system).
    fatal
        True once a call returned fatal: every later call raises :class:`AfterFatal`
        without calling into the FMU.
    time
        The last communication point reached [s] (for messages).
    last_call
        The FMI function called last, e.g. ``"fmi2DoStep"``.
    """

    version = ""
    functions: dict[str, Any]

    def __init__(self, name: str, sink: LogSink):
        self.name = name
        self.sink = sink
        self.fatal = False
        self.freed = False
        self.time = 0.0
        self.last_call = ""
        self.handle: Any = None
        self._checked: Checked | None = None

    # -- the raw level
    def call(self, fname: str, *args) -> int:
        """FMI function ``fname`` (fmpy's prototype, instance first) on this instance; the status."""
        if self.fatal:
            raise AfterFatal(f"{self.name}: {fname} after {self.version and 'fmi' + self.version[0]}Fatal "
                             f"(nothing was called)")
        if self.freed:
            raise AfterFatal(f"{self.name}: {fname} after the instance was freed (nothing was called)")
        self.last_call = fname
        st = int(self.functions[fname](self.handle, *args))
        if st >= FATAL:
            self.fatal = True
        return st

    def errors_logged(self) -> int:
        """How many messages of status error or worse this instance has logged."""
        return self.sink.errors.get(self.name, 0)

    def messages(self) -> list:
        """The instance's log (:class:`~cosim.engine.errors.LogMessage` each)."""
        return self.sink.of(self.name)

    @property
    def checked(self) -> "Checked":
        """The same methods, raising :class:`CosimError` on a status above warning."""
        if self._checked is None:
            self._checked = Checked(self)
        return self._checked

    def checked_call(self, fname: str, *args, time: float | None = None) -> int:
        """:meth:`call` at the checked level (``time`` [s] for the message; default :attr:`time`)."""
        return self.checked.run(lambda: self.call(fname, *args), time)

    def leak(self) -> None:
        """Forget the instance without calling anything (after fatal)."""
        self.freed = True


class Checked:
    """The checked level of an instance: each method of the raw level, but a status above warning,
    or an error logged during a call that returned OK (pythonfmu 0.7.0 reports errors that way),
    raises :class:`CosimError` naming the component, the call, the time and the log; the value
    returned is the raw one without its status."""

    def __init__(self, inst: BaseInstance):
        self._inst = inst

    def run(self, thunk: Callable[[], Any], time: float | None = None) -> Any:
        inst = self._inst
        before = inst.errors_logged()
        t = inst.time if time is None else time
        try:
            out = thunk()
        except AfterFatal as exc:
            raise CosimError(inst.name, inst.last_call or "call", t, FATAL, inst.messages(), str(exc)) from None
        if out is None:
            return None
        st = out if isinstance(out, int) else out[0]
        if st > WARNING:
            raise CosimError(inst.name, inst.last_call, t, st, inst.messages())
        if inst.errors_logged() > before:
            raise CosimError(inst.name, inst.last_call, t, ERROR, inst.messages(),
                             f"returned {'fmi' + inst.version[0]}OK but logged an error")
        if isinstance(out, (int, StepResult)):
            return out
        rest = tuple(out[1:])
        return rest[0] if len(rest) == 1 else (rest or None)

    def __getattr__(self, name: str) -> Callable[..., Any]:
        method = getattr(self._inst, name)

        def checked(*args, **kwargs):
            return self.run(lambda: method(*args, **kwargs))

        checked.__name__ = name
        return checked
