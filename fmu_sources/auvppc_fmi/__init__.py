"""Shared FMI 2.0 slave template for the project's four pythonfmu FMUs.

The model files (``AuvPlant.py`` ...) hold only the variable table and the
calls into the pure core (:mod:`auvppc`); this template enforces the FMI call
sequence, the units, the declared ranges, the fast getters and setters and the
saved state, in the manner of the Reference-FMUs' shared template.

Never crash a host: the status policy
--------------------------------------
pythonfmu 0.7.0 can return only two statuses from Python: ``fmi2OK``, and
``fmi2Discard`` from ``doStep`` (``do_step`` returning False).  A Python
exception leaving any callback becomes ``fmi2Fatal``, and its handler frees the
Python slave, so that *any* later call into the instance (``fmi2Terminate``,
``fmi2FreeInstance`` as every C host calls them) reads freed memory and crashes
the host.  So **no exception ever leaves a callback of this template**: each
callback is guarded, and a failure is delivered like this instead:

1. the failure is logged with status ``fmi2Error`` through the FMU logger,
   *during the very call that failed*, as ``"<Model> '<instance>': <what>,
   <where>, <how to fix>"`` (a master treats an error-status message during a
   call as the failure of that call; ``cosim`` does);
2. the callback returns ``fmi2OK`` (getters: a list of the right length and
   type: the held values, or NaN / 0 / false / "" for unknown references);
3. the instance enters the **error state**, sticky until ``fmi2Reset``: every
   later ``doStep`` returns ``fmi2Discard`` with the stored message, setters
   and ``fmi2SetFMUstate`` are refused (logged again), getters return the held
   values, and ``fmi2Terminate`` and ``fmi2FreeInstance`` work, as hosts call
   them after an error.

Per callback:

==================================  ===========================================================
callback                            on failure
==================================  ===========================================================
``fmi2Instantiate`` (``__init__``)  never raises; a failure puts the new instance in the error
                                    state (also what ``fmi2Reset`` runs)
``fmi2SetupExperiment``             wrong state, non-finite start/stop, stop < start: error state
``fmi2EnterInitializationMode``     wrong state: error state
``fmi2ExitInitializationMode``      wrong state; any parameter or input not finite, outside its
                                    declared ``min``/``max`` or (Integer) the FMI Integer type;
                                    impossible parameters; an initial state outside Sec. IV-A:
                                    error state with "cannot initialize: <every problem>"
``fmi2DoStep``                      ``fmi2Discard``, the instance usable (state unchanged): not
                                    in step mode, wrong communication point, h <= 0 or not
                                    finite, a step past stopTime, a step above a model's cost
                                    bound (AuvPlant: ``h_int``), a non-finite input, non-finite
                                    outputs (a finite but absurd input), a strict funnel exit.
                                    In the error state: ``fmi2Discard`` with the stored message.
                                    An unexpected exception: ``fmi2Discard`` and error state
``fmi2Set*``                        unknown or wrong-type reference, a variable not settable in
                                    this state (outputs; parameters after initialization), an
                                    Integer outside the FMI Integer type: nothing is set, error
                                    state.  A non-finite Real input is stored: ``doStep`` refuses
``fmi2Get*``                        unknown or wrong-type reference: fallback values, error
                                    state.  A feedthrough model read after a non-finite input
                                    keeps its held outputs and logs an error (not sticky)
``fmi2Terminate``                   twice, or before initialization: error state.  In the error
                                    state: accepted quietly (hosts call it after an error)
``fmi2GetFMUstate``                 failure: an invalid state object, error state
``fmi2SetFMUstate``                 in the error state, or a malformed/invalid state: error state
``fmi2(De)SerializeFMUstate``       class methods (no instance to log through): never raise;
                                    malformed bytes give an invalid state object, refused (and
                                    logged) by ``fmi2SetFMUstate``
==================================  ===========================================================

Reading outputs after setting inputs without a ``doStep`` is legal FMI 2.0:
a model with direct feedthrough (``FEEDTHROUGH``, the controller) recomputes
them from the new inputs at the current communication point (no state
advances, no funnel bookkeeping); the others return their outputs at the
current time, on which new inputs act only in the next ``doStep``.

Log messages escape ``%`` as ``%%`` and ``#`` as ``##``: FMI 2.0 hosts treat the
message as a printf format, and FMI Library hosts read ``#<type><vr>#`` as a
value-reference escape.

Value references are the positions in ``VARIABLES``; slaves name them with
:func:`value_references` and :func:`span` (the Reference-FMUs' ``config.h``
style), never by offset.
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any, ClassVar, NamedTuple, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave as _PyFmuSlave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

import auvppc

__all__ = ["AuvFmuBase", "V", "DefaultExperiment", "UNITS", "FMI_INTEGER_MIN", "FMI_INTEGER_MAX",
           "value_references", "span", "escape_log"]

#: SI base-unit exponents of every unit used, for ``<UnitDefinitions>``.
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/s": {"kg": 1, "s": -1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "rpm": {"rad": 1, "s": -1, "factor": 0.10471975511965977},  # 2 pi / 60 rad/s
    "s/m": {"s": 1, "m": -1},
}

#: The range of the FMI 2.0 Integer type (``fmi2Integer`` is a C ``int``, 32 bits).
FMI_INTEGER_MIN, FMI_INTEGER_MAX = -2 ** 31, 2 ** 31 - 1

_INF = float("inf")
_NAN = float("nan")
INSTANTIATED, INIT, STEP, TERMINATED = "instantiated", "initialization mode", "step mode", "terminated"
ERROR = "the error state"
_PHASES = {ph: ph for ph in (INSTANTIATED, INIT, STEP, TERMINATED, ERROR)}
_FALLBACK = {"Real": _NAN, "Integer": 0, "Boolean": False, "String": ""}
_INVALID_STATE = "__invalid_fmu_state__"


class V(NamedTuple):
    """One FMU variable: the public interface contract.

    ``min``/``max`` (parameters only) are declared in the model description
    and checked at ``fmi2ExitInitializationMode``; they are necessary, not
    sufficient (a mass must be > 0: ``min = 0`` is declared, 0 is rejected).
    """

    name: str
    kind: str            # "Real", "Integer", "Boolean"
    causality: str       # "input", "output", "parameter"
    unit: str | None     # for Reals; a key of UNITS
    description: str
    start: Any = None
    min: float | int | None = None
    max: float | int | None = None


_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUS = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
         "parameter": Fmi2Causality.parameter}
_ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False}


def value_references(variables: Sequence[V]) -> dict[str, int]:
    """``{name: value reference}`` of a variable table (the position in it)."""
    return {spec.name: i for i, spec in enumerate(variables)}


def span(variables: Sequence[V], names: Sequence[str]) -> slice:
    """The slice of value references holding exactly ``names``, in that order.

    Raises
    ------
    ValueError
        At import of the slave (a defect of its table), if the names are not
        consecutive in the table.
    """
    vr = value_references(variables)
    idx = [vr[n] for n in names]
    if idx != list(range(idx[0], idx[0] + len(idx))):
        raise ValueError(f"variables {list(names)} are not consecutive in the variable table; "
                         f"reorder the table or do not address them as one block")
    return slice(idx[0], idx[-1] + 1)


def escape_log(msg: str) -> str:
    """``msg`` for an FMI 2.0 logger: '%' doubled (printf format) and '#'
    doubled (the FMI Library's ``#<type><vr>#`` value-reference escape)."""
    return msg.replace("%", "%%").replace("#", "##")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class CallError(Exception):
    """A refused FMI call; the text says what, where and how to fix."""


class AuvFmuBase(_PyFmuSlave):
    """Template slave: subclasses define ``VARIABLES`` and the hooks
    ``_init_model()``, ``_step_model(t, h)``, ``_init_outputs()`` and
    ``_hidden_state()`` / ``_restore_hidden(state)``.

    Values live in one list ``self._v`` indexed by value reference, so the
    getters and setters are single list comprehensions.  Hooks may raise
    :class:`CallError` (or anything): the guard of each callback turns it into
    the policy of the module docstring.
    """

    VARIABLES: ClassVar[tuple[V, ...]] = ()
    #: True if outputs depend on inputs within a step (direct feedthrough).
    FEEDTHROUGH: ClassVar[bool] = False
    author = "auv-ppc-cosim developers"
    license = "MIT"
    version = auvppc.__version__
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=200.0, step_size=0.001)

    def __init_subclass__(cls, **kwargs):
        """Derive the per-class tables once (not per instance: ``__init__``
        also runs on every ``fmi2Reset``)."""
        super().__init_subclass__(**kwargs)
        specs = cls.VARIABLES
        kinds = {"Real": set(), "Integer": set(), "Boolean": set()}
        inputs, params = set(), set()
        for i, spec in enumerate(specs):
            kinds[spec.kind].add(i)
            if spec.causality == "input":
                inputs.add(i)
            elif spec.causality == "parameter":
                params.add(i)
        cls._VR = value_references(specs)
        cls._START = tuple(_ZERO[s.kind] if s.start is None else s.start for s in specs)
        cls._kind_all = {k: frozenset(v) for k, v in kinds.items()}
        cls._kind_step_settable = {k: frozenset(v & inputs) for k, v in kinds.items()}
        cls._kind_init_settable = {k: frozenset(v & (inputs | params)) for k, v in kinds.items()}
        cls._real_all = cls._kind_all["Real"]
        cls._real_step_settable = cls._kind_step_settable["Real"]
        real_in = sorted(i for i in inputs if i in kinds["Real"])
        if real_in and real_in != list(range(real_in[0], real_in[-1] + 1)):
            raise ValueError(f"{cls.__name__}: Real inputs must have contiguous value references")
        cls._in_slice = slice(real_in[0], real_in[-1] + 1) if real_in else slice(0, 0)
        cls._has_inputs = bool(real_in)
        cls._ranged = tuple((i, s) for i, s in enumerate(specs) if s.causality != "output"
                            and (s.min is not None or s.max is not None))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # the state first, so that every method works even if what follows fails
        self._v: list = list(self._START)
        self._phase = INSTANTIATED
        self._failed: str | None = None
        self._dirty = False
        self._t_start = 0.0
        self._t_stop: float | None = None
        self._t_stop_eff = _INF
        self._t = 0.0
        try:
            self.modelName = type(self).__name__
            doc = type(self).__doc__
            self.description = doc.strip().splitlines()[0] if doc else None
            for i, spec in enumerate(self.VARIABLES):
                self._register(i, spec)
        except Exception as exc:  # never raise from fmi2Instantiate / fmi2Reset
            self._fail("fmi2Instantiate", exc)

    # -- registration and model description --------------------------------
    def _register(self, i: int, spec: V) -> None:
        cls = _KINDS[spec.kind]
        kw = dict(causality=_CAUS[spec.causality], description=spec.description)
        if spec.causality == "parameter":
            kw.update(variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact)
        elif spec.causality == "output":
            kw.update(initial=Fmi2Initial.calculated,
                      variability=Fmi2Variability.continuous if spec.kind == "Real" else Fmi2Variability.discrete)
        else:
            kw.update(variability=Fmi2Variability.continuous if spec.kind == "Real" else Fmi2Variability.discrete)
        v = self._v

        def getter(i=i):
            return v[i]

        def setter(x, i=i):
            v[i] = x

        self.register_variable(cls(spec.name, start=spec.start if spec.causality != "output" else None,
                                   getter=getter, setter=setter, **kw), nested=False)

    def to_xml(self, model_options: dict | None = None) -> Element:
        root = super().to_xml(model_options or {})
        children = list(root)
        # UnitDefinitions go right after <CoSimulation> (FMI 2.0 schema order).
        units = Element("UnitDefinitions")
        used = sorted({s.unit for s in self.VARIABLES if s.kind == "Real" and s.unit})
        for name in used:
            u = SubElement(units, "Unit", name=name)
            SubElement(u, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
        root.insert(children.index(root.find("CoSimulation")) + 1, units)
        mv = root.find("ModelVariables")
        for spec, sv in zip(self.VARIABLES, mv.findall("ScalarVariable")):
            el = sv.find(spec.kind)
            if spec.kind == "Real" and spec.unit:
                el.set("unit", spec.unit)
            for attr in ("min", "max"):
                bound = getattr(spec, attr)
                if bound is not None:
                    el.set(attr, repr(float(bound)) if spec.kind == "Real" else str(int(bound)))
        # ModelStructure: outputs with their dependencies, and InitialUnknowns.
        old = root.find("ModelStructure")
        root.remove(old)
        ms = SubElement(root, "ModelStructure")
        outs = [i for i, s in enumerate(self.VARIABLES) if s.causality == "output"]
        deps = " ".join(str(i + 1) for i, s in enumerate(self.VARIABLES) if s.causality == "input")
        if outs:
            o = SubElement(ms, "Outputs")
            for i in outs:
                SubElement(o, "Unknown", index=str(i + 1), dependencies=deps if self.FEEDTHROUGH else "")
            iu = SubElement(ms, "InitialUnknowns")
            for i in outs:
                SubElement(iu, "Unknown", index=str(i + 1))
        return root

    # -- helpers for subclasses ---------------------------------------------
    def vr(self, name: str) -> int:
        return self._VR[name]

    def params(self, names: Sequence[str]) -> dict[str, Any]:
        return {n: self._v[self._VR[n]] for n in names}

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None):
        """Queue a log message, escaped for printf-style and FMI Library
        loggers (:func:`escape_log`): an unescaped '%' crashes printf-style
        hosts (fmpy's logger among them), a '#' draws FMI Library warnings."""
        super().log(escape_log(msg), status, category)

    def _refuse_costly_step(self, h: float, h_int: float, substeps, max_substeps: int, cost: str) -> bool:
        """True, after logging why, if ``doStep(h)`` needs more than ``max_substeps``
        integrator substeps of ``h_int`` (``substeps(h, h_int)``); ``cost`` says
        what that many take, e.g. ``"about 1.2 s of computation"``."""
        n = substeps(h, h_int)
        if n <= max_substeps:
            return False
        self._error(f"step h = {h!r} s needs {n} RK4 substeps of h_int = {h_int!r} s, more than "
                    f"MAX_SUBSTEPS = {max_substeps} per doStep ({cost}); split the step into steps of at "
                    f"most {max_substeps * h_int!r} s or raise h_int")
        return True

    def _finite_state(self, x, t: float, h: float, inputs: slice) -> bool:
        """True if every entry of the state ``x`` after ``[t, t + h]`` is finite; else log
        the inputs of the step and return False."""
        s = sum(x)
        if s - s == 0.0:
            return True
        self._error(f"the state became non-finite in [{t!r}, {t + h!r}]; the inputs were "
                    f"{dict(zip([v.name for v in self.VARIABLES[inputs]], self._v[inputs]))}; reduce h_int or "
                    f"check the inputs' magnitude")
        return False

    def _error(self, msg: str) -> None:
        self.log(f"{self.modelName} '{self.instance_name}': {msg}", Fmi2Status.error)

    def _fail(self, call: str, exc: BaseException | str) -> None:
        """Deliver a failed callback: log fmi2Error now, enter the error state.

        Never raises (it is the last line of every guard)."""
        try:
            if isinstance(exc, str):
                text = exc
            elif isinstance(exc, CallError):
                text = str(exc)
            else:
                text = (f"{call} failed: unexpected {type(exc).__name__}: {exc} (a defect of the FMU; "
                        f"the instance is unusable now: call fmi2Reset or fmi2FreeInstance)")
            self._error(text)
            if self._failed is None:
                self._failed = text
            self._phase = ERROR
        except Exception:  # pragma: no cover - the logger itself failed; stay silent, never raise
            self._phase = ERROR
            if self._failed is None:
                self._failed = f"{call} failed"

    def _refuse_in_error(self, call: str) -> None:
        raise CallError(f"{call} refused: the instance is in the error state since: {self._failed}; "
                        f"call fmi2Reset (or fmi2FreeInstance)")

    # -- FMI call sequence ----------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None = None, tolerance=None):
        try:
            if self._phase is ERROR:
                self._refuse_in_error("fmi2SetupExperiment")
            if self._phase != INSTANTIATED:
                raise CallError(f"fmi2SetupExperiment is allowed only after instantiation "
                                f"(now in {self._phase}); call fmi2Reset first")
            if not _finite(start_time):
                raise CallError(f"fmi2SetupExperiment: startTime = {start_time!r} must be finite")
            if stop_time is not None and not (_finite(stop_time) and stop_time >= start_time):
                raise CallError(f"fmi2SetupExperiment: stopTime = {stop_time!r} must be finite and >= "
                                f"startTime = {start_time!r}")
            self._t_start = self._t = float(start_time)
            self._t_stop = None if stop_time is None else float(stop_time)
            self._t_stop_eff = _INF if stop_time is None else self._t_stop + 1e-9 * max(1.0, abs(self._t_stop))
        except Exception as exc:
            self._fail("fmi2SetupExperiment", exc)

    def enter_initialization_mode(self):
        try:
            if self._phase is ERROR:
                self._refuse_in_error("fmi2EnterInitializationMode")
            if self._phase != INSTANTIATED:
                raise CallError(f"fmi2EnterInitializationMode is allowed only once, after instantiation "
                                f"(now in {self._phase})")
            self._phase = INIT
        except Exception as exc:
            self._fail("fmi2EnterInitializationMode", exc)

    def exit_initialization_mode(self):
        try:
            if self._phase is ERROR:
                self._refuse_in_error("fmi2ExitInitializationMode")
            if self._phase != INIT:
                raise CallError(f"fmi2ExitInitializationMode is allowed only in initialization mode "
                                f"(now in {self._phase})")
            # the model's own checks (which name the physics) run before the generic range check,
            # which then guarantees that every declared min/max is enforced
            problems = self._type_problems()
            if not problems:
                problems = self._init_model() or self._range_problems()
            if problems:
                raise CallError("cannot initialize: " + "; ".join(problems))
            self._phase = STEP
            self._dirty = False
        except Exception as exc:
            self._fail("fmi2ExitInitializationMode", exc)

    def _type_problems(self) -> list[str]:
        """Non-finite Reals and Integers outside the FMI Integer type, among
        the parameters and inputs."""
        problems = []
        v = self._v
        for i, spec in enumerate(self.VARIABLES):
            if spec.kind == "Real" and spec.causality != "output" and not _finite(v[i]):
                problems.append(f"{spec.name} = {v[i]!r} must be finite")
            elif spec.kind == "Integer" and spec.causality != "output":
                x = v[i]
                if not (isinstance(x, int) and not isinstance(x, bool) and FMI_INTEGER_MIN <= x <= FMI_INTEGER_MAX):
                    problems.append(f"{spec.name} = {x!r} is not an FMI Integer (a 32-bit int in "
                                    f"[{FMI_INTEGER_MIN}, {FMI_INTEGER_MAX}])")
        return problems

    def _range_problems(self) -> list[str]:
        """Parameters and inputs outside their declared ``min``/``max``."""
        problems = []
        v = self._v
        for i, spec in self._ranged:
            x, lo, hi = v[i], spec.min, spec.max
            if (lo is not None and x < lo) or (hi is not None and x > hi):
                rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
                problems.append(f"{spec.name} = {x!r} is outside its declared range {rng} "
                                f"(min/max in the model description)")
        return problems

    def terminate(self):
        try:
            if self._phase is ERROR:
                self._phase = TERMINATED  # hosts terminate after an error: accepted quietly
                return
            if self._phase not in (STEP, INIT):
                raise CallError(f"fmi2Terminate is allowed only after initialization, once "
                                f"(now in {self._phase})")
            self._phase = TERMINATED
        except Exception as exc:
            self._fail("fmi2Terminate", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            t = self._t
            # Fast path: everything in order (one comparison chain per step).
            if (self._phase is STEP and 0.0 < step_size < _INF and -1e-9 <= current_time - t <= 1e-9
                    and current_time + step_size <= self._t_stop_eff):
                s = sum(self._v[self._in_slice]) if self._has_inputs else 0.0
                if s - s == 0.0:
                    if self._step_model(current_time, step_size):
                        self._t = current_time + step_size
                        self._dirty = False
                        return True
                    return False
            return self._do_step_checked(current_time, step_size)
        except Exception as exc:  # never let an exception out of doStep
            self._fail("fmi2DoStep", f"doStep({current_time!r}, {step_size!r}) failed: unexpected "
                                     f"{type(exc).__name__}: {exc} (a defect of the FMU; call fmi2Reset or "
                                     f"fmi2FreeInstance)")
            return False

    def _do_step_checked(self, current_time: float, step_size: float) -> bool:
        """The slow path of :meth:`do_step`: diagnose, or step if all is well."""
        if self._phase is ERROR:
            self._error(f"fmi2DoStep refused: the instance is in the error state since: {self._failed}; "
                        f"call fmi2Reset (or fmi2FreeInstance)")
            return False
        if self._phase != STEP:
            hint = {INSTANTIATED: "call fmi2SetupExperiment, fmi2EnterInitializationMode and "
                                  "fmi2ExitInitializationMode first",
                    INIT: "call fmi2ExitInitializationMode first",
                    TERMINATED: "the instance is terminated; call fmi2Reset to run again"}[self._phase]
            if self._failed:
                hint = f"it failed earlier: {self._failed}"
            self._error(f"fmi2DoStep is not allowed in {self._phase}: {hint}")
            return False
        if not (_finite(step_size) and step_size > 0.0):
            self._error(f"communicationStepSize = {step_size!r} must be finite and > 0")
            return False
        t = self._t
        if not (_finite(current_time) and abs(current_time - t) <= 1e-9 * max(1.0, abs(t))):
            self._error(f"currentCommunicationPoint = {current_time!r} is not the current time {t!r}; "
                        f"steps must continue where the last one ended")
            return False
        stop = self._t_stop
        if stop is not None and current_time + step_size > self._t_stop_eff:
            self._error(f"step [{current_time!r}, {current_time + step_size!r}] goes past "
                        f"stopTime = {stop!r} set in fmi2SetupExperiment")
            return False
        bad = self._non_finite_input()
        if bad is not None:
            self._error(f"input {bad} is not finite; inputs must be finite numbers")
            return False
        ok = self._step_model(current_time, step_size)
        if ok:
            self._t = current_time + step_size
            self._dirty = False
        return bool(ok)

    def _non_finite_input(self) -> str | None:
        """``"name = value"`` of the first non-finite Real input, or None."""
        v = self._v
        for i in range(self._in_slice.start, self._in_slice.stop):
            x = v[i]
            if not (x - x == 0.0):
                return f"{self.VARIABLES[i].name} = {x!r}"
        return None

    # -- getters and setters (fast paths) ------------------------------------
    def _names(self, vrs) -> list:
        n = len(self.VARIABLES)
        return [self.VARIABLES[i].name if isinstance(i, int) and 0 <= i < n else i for i in vrs]

    def _check_get(self, vrs, kind: str) -> None:
        if not self._kind_all[kind].issuperset(vrs):
            bad = [i for i in vrs if i not in self._kind_all[kind]]
            raise CallError(f"fmi2Get{kind}: value references {bad} are not {kind} variables of "
                            f"{self.modelName}; see its modelDescription.xml")
        if self._phase == INIT:
            if not self._type_problems():
                self._init_outputs()
        elif self._dirty and self.FEEDTHROUGH and self._phase == STEP:
            # Direct feedthrough (declared in ModelStructure): outputs read after new inputs
            # reflect those inputs at the current communication point, as FMI 2.0 allows and
            # container masters (fmu-manipulation-toolbox, fmpy) rely on.
            bad = self._non_finite_input()
            if bad is None:
                self._refresh_outputs()
                self._dirty = False
            else:  # never compute from (or output) NaN: keep the held outputs; doStep will refuse
                self._error(f"outputs not recomputed: input {bad} is not finite; they keep the values of "
                            f"the last communication point")

    def _check_set(self, vrs, kind: str, values) -> None:
        if self._phase is ERROR:
            self._refuse_in_error(f"fmi2Set{kind}")
        if len(values) != len(vrs):
            raise CallError(f"fmi2Set{kind}: {len(vrs)} value references but {len(values)} values")
        allowed = (self._kind_step_settable if self._phase == STEP else self._kind_init_settable)[kind]
        if not allowed.issuperset(vrs):
            bad = [i for i in vrs if i not in allowed]
            unknown = [i for i in bad if i not in self._kind_all[kind]]
            if unknown:
                raise CallError(f"fmi2Set{kind}: value references {unknown} are not {kind} variables of "
                                f"{self.modelName}; see its modelDescription.xml")
            what = ("only inputs can be set after initialization; parameters are fixed"
                    if self._phase == STEP else "only inputs and parameters can be set")
            raise CallError(f"cannot set {self._names(bad)} as {kind} in {self._phase}: {what}")
        if self._phase == TERMINATED:
            raise CallError("cannot set variables after fmi2Terminate; call fmi2Reset to run again")
        self._dirty = True

    def get_real(self, vrs):
        try:
            # Fast path in step mode; values are Python floats.
            if self._phase is STEP and not self._dirty and self._real_all.issuperset(vrs):
                v = self._v
                return [v[i] for i in vrs]
            if self._phase is not ERROR:
                self._check_get(vrs, "Real")
            return self._held(vrs, "Real", float)
        except Exception as exc:
            self._fail("fmi2GetReal", exc)
            return [_NAN] * len(vrs)

    def set_real(self, vrs, values):
        try:
            if self._phase is STEP and self._real_step_settable.issuperset(vrs):
                self._dirty = True
            else:
                self._check_set(vrs, "Real", values)
            v = self._v
            for i, x in zip(vrs, values):
                v[i] = x
        except Exception as exc:
            self._fail("fmi2SetReal", exc)

    def _held(self, vrs, kind: str, conv) -> list:
        """The held values of ``vrs`` converted by ``conv``; the fallback
        value of ``kind`` for references that are not of that kind."""
        v, ok, fb = self._v, self._kind_all[kind], _FALLBACK[kind]
        return [conv(v[i]) if i in ok else fb for i in vrs]

    def get_integer(self, vrs):
        try:
            if self._phase is not ERROR:
                self._check_get(vrs, "Integer")
            return self._held(vrs, "Integer", int)
        except Exception as exc:
            self._fail("fmi2GetInteger", exc)
            return [0] * len(vrs)

    def set_integer(self, vrs, values):
        try:
            self._check_set(vrs, "Integer", values)
            bad = [(n, x) for n, x in zip(self._names(vrs), values)
                   if not (isinstance(x, int) and FMI_INTEGER_MIN <= x <= FMI_INTEGER_MAX)]
            if bad:
                raise CallError(f"fmi2SetInteger: {', '.join(f'{n} = {x!r}' for n, x in bad)} is not an FMI "
                                f"Integer (a 32-bit int in [{FMI_INTEGER_MIN}, {FMI_INTEGER_MAX}])")
            v = self._v
            for i, x in zip(vrs, values):
                v[i] = int(x)
        except Exception as exc:
            self._fail("fmi2SetInteger", exc)

    def get_boolean(self, vrs):
        try:
            if self._phase is not ERROR:
                self._check_get(vrs, "Boolean")
            return self._held(vrs, "Boolean", bool)
        except Exception as exc:
            self._fail("fmi2GetBoolean", exc)
            return [False] * len(vrs)

    def set_boolean(self, vrs, values):
        try:
            self._check_set(vrs, "Boolean", values)
            v = self._v
            for i, x in zip(vrs, values):
                v[i] = bool(x)
        except Exception as exc:
            self._fail("fmi2SetBoolean", exc)

    def get_string(self, vrs):
        try:
            if len(vrs):
                self._fail("fmi2GetString", CallError(f"fmi2GetString: {self.modelName} has no String "
                                                      f"variables (value references {list(vrs)})"))
            return [""] * len(vrs)
        except Exception:
            return [""] * len(vrs)

    def set_string(self, vrs, values):
        try:
            if len(vrs):
                self._fail("fmi2SetString", CallError(f"fmi2SetString: {self.modelName} has no String "
                                                      f"variables (value references {list(vrs)})"))
        except Exception:
            pass

    # -- FMU state: every variable plus the hidden state ----------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {"v": list(self._v), "phase": self._phase, "dirty": self._dirty, "t": self._t,
                    "t_start": self._t_start, "t_stop": self._t_stop, "failed": self._failed,
                    "hidden": copy.deepcopy(self._hidden_state())}
        except Exception as exc:
            self._fail("fmi2GetFMUstate", exc)
            return {_INVALID_STATE: f"fmi2GetFMUstate failed in {self.modelName}"}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if self._phase is ERROR:
                self._refuse_in_error("fmi2SetFMUstate")
            if not isinstance(state, dict) or _INVALID_STATE in state:
                why = state.get(_INVALID_STATE) if isinstance(state, dict) else f"a {type(state).__name__}"
                raise CallError(f"fmi2SetFMUstate: invalid FMU state ({why}); pass a state from "
                                f"fmi2GetFMUstate or fmi2DeSerializeFMUstate of this model")
            v = state["v"]
            if not (isinstance(v, list) and len(v) == len(self.VARIABLES)) or state["phase"] not in _PHASES:
                raise CallError(f"fmi2SetFMUstate: the state is not one of {self.modelName} "
                                f"({len(self.VARIABLES)} variables)")
            backup = self._get_fmu_state()
            try:
                self._v[:] = v
                # the canonical constant, not the (equal) string a deserialized state
                # carries: the fast paths test ``self._phase is STEP``
                self._phase = _PHASES[state["phase"]]
                self._dirty = state["dirty"]
                self._t = state["t"]
                self._t_start = state["t_start"]
                self._t_stop = state["t_stop"]
                self._t_stop_eff = (_INF if self._t_stop is None
                                    else self._t_stop + 1e-9 * max(1.0, abs(self._t_stop)))
                self._failed = state["failed"]
                self._restore_hidden(copy.deepcopy(state["hidden"]))
            except Exception:
                self._restore_plain(backup)
                raise
        except Exception as exc:
            self._fail("fmi2SetFMUstate", exc)

    def _restore_plain(self, s: dict) -> None:
        self._v[:] = s["v"]
        self._phase, self._dirty, self._t = _PHASES[s["phase"]], s["dirty"], s["t"]
        self._t_start, self._t_stop, self._failed = s["t_start"], s["t_stop"], s["failed"]
        try:
            self._restore_hidden(copy.deepcopy(s["hidden"]))
        except Exception:
            pass

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        """JSON bytes of a state; never raises (an unserializable state gives
        the bytes of an invalid state, refused by ``fmi2SetFMUstate``)."""
        try:
            return json.dumps(state).encode("utf-8")
        except Exception as exc:
            return json.dumps({_INVALID_STATE: f"unserializable FMU state: {type(exc).__name__}: {exc}"}
                              ).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> Any:
        """The state of JSON bytes; never raises (malformed bytes give an
        invalid state, refused with a message by ``fmi2SetFMUstate``)."""
        try:
            out = json.loads(bytes(state).decode("utf-8"))
            if isinstance(out, dict):
                return out
            raise ValueError(f"a JSON {type(out).__name__}, not an object")
        except Exception as exc:
            try:
                n = len(state)
            except Exception:
                n = "?"
            return {_INVALID_STATE: f"malformed serialized FMU state ({n} bytes): {type(exc).__name__}: {exc}"}

    # -- hooks ---------------------------------------------------------------
    def _init_model(self) -> list[str]:
        """Validate parameters, build the model, write outputs at t0; return problems."""
        return []

    def _init_outputs(self) -> None:
        """In initialization mode: write provisional outputs from parameters/inputs."""

    def _refresh_outputs(self) -> None:
        """Step mode, FEEDTHROUGH only: recompute the outputs from the inputs just set,
        at the current communication point, without advancing any state."""

    def _step_model(self, t: float, h: float) -> bool:
        raise NotImplementedError

    def _hidden_state(self) -> Any:
        return None

    def _restore_hidden(self, state: Any) -> None:
        pass
