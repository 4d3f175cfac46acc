"""Shared FMI 2.0 slave template for the project's four pythonfmu FMUs.

The model files (``AuvPlant.py`` ...) hold only the variable table and the
calls into the pure core (:mod:`auvppc`); this template enforces the FMI call
sequence, the units, the fast getters and setters and the saved state, in the
manner of the Reference-FMUs' shared template.

Status policy (pythonfmu 0.7.0 turns *every* Python exception into
``fmi2Fatal``, and a second call into an instance after a fatal ``doStep``
can crash the host):

- ``doStep`` never raises.  A wrong call sequence, a wrong communication
  point, ``h <= 0``, a step past ``stopTime``, non-finite inputs, a funnel
  exit in strict mode or any failure of the model returns ``fmi2Discard``
  after logging an ``fmi2Error`` message that names the variable, its value
  and what is allowed.  The instance stays usable (it can be freed, reset or
  reset to a saved state).
- ``exitInitializationMode`` with impossible parameters or inadmissible
  initial conditions, setting an output or a fixed parameter after
  initialization, or an unknown value reference raise, which pythonfmu
  reports as ``fmi2Fatal`` with the message.

Reading outputs after setting inputs without a ``doStep`` is legal FMI 2.0:
a model with direct feedthrough (``FEEDTHROUGH``, the controller) recomputes
them from the new inputs at the current communication point (no state
advances, no funnel bookkeeping); the others return their outputs at the
current time, on which new inputs act only in the next ``doStep``.
"""

from __future__ import annotations

import copy
import math
from typing import Any, ClassVar, NamedTuple, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave as _PyFmuSlave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

import auvppc

__all__ = ["AuvFmuBase", "V", "DefaultExperiment", "UNITS"]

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
}

_INF = float("inf")
INSTANTIATED, INIT, STEP, TERMINATED = "instantiated", "initialization mode", "step mode", "terminated"


class V(NamedTuple):
    """One FMU variable: the public interface contract."""

    name: str
    kind: str            # "Real", "Integer", "Boolean"
    causality: str       # "input", "output", "parameter"
    unit: str | None     # for Reals; a key of UNITS
    description: str
    start: Any = None


_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUS = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
         "parameter": Fmi2Causality.parameter}


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


class AuvFmuBase(_PyFmuSlave):
    """Template slave: subclasses define ``VARIABLES`` and the hooks
    ``_init_model()``, ``_step_model(t, h)``, ``_init_outputs()`` and
    ``_hidden_state()`` / ``_restore_hidden(state)``.

    Values live in one list ``self._v`` indexed by value reference, so the
    getters and setters are single list comprehensions.
    """

    VARIABLES: ClassVar[tuple[V, ...]] = ()
    #: True if outputs depend on inputs within a step (direct feedthrough).
    FEEDTHROUGH: ClassVar[bool] = False
    author = "auv-ppc-cosim developers"
    license = "MIT"
    version = auvppc.__version__
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=200.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = type(self).__name__
        self.description = (type(self).__doc__ or "").strip().splitlines()[0] if type(self).__doc__ else None
        self._v: list = [spec.start for spec in self.VARIABLES]
        self._vr = {spec.name: i for i, spec in enumerate(self.VARIABLES)}
        kinds = {"Real": set(), "Integer": set(), "Boolean": set()}
        inputs, params, outputs = set(), set(), set()
        for i, spec in enumerate(self.VARIABLES):
            kinds[spec.kind].add(i)
            {"input": inputs, "parameter": params, "output": outputs}[spec.causality].add(i)
            self._register(i, spec)
        self._kind_all = {k: frozenset(s) for k, s in kinds.items()}
        self._kind_step_settable = {k: frozenset(s & inputs) for k, s in kinds.items()}
        self._kind_init_settable = {k: frozenset(s & (inputs | params)) for k, s in kinds.items()}
        self._real_all = self._kind_all["Real"]
        self._real_step_settable = self._kind_step_settable["Real"]
        real_in = sorted(i for i in inputs if i in kinds["Real"])
        if real_in and real_in != list(range(real_in[0], real_in[-1] + 1)):
            raise AssertionError(f"{self.modelName}: Real inputs must have contiguous value references")
        self._in_slice = slice(real_in[0], real_in[-1] + 1) if real_in else slice(0, 0)
        self._has_inputs = bool(real_in)
        self._phase = INSTANTIATED
        self._dirty = False
        self._t_start = 0.0
        self._t_stop: float | None = None
        self._t_stop_eff = _INF
        self._t = 0.0
        self._failed: str | None = None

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
            if spec.kind == "Real" and spec.unit:
                sv.find("Real").set("unit", spec.unit)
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
        return self._vr[name]

    def params(self, names: Sequence[str]) -> dict[str, Any]:
        return {n: self._v[self._vr[n]] for n in names}

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None):
        """Queue a log message; '%' is doubled because the FMI 2.0 logger
        callback treats the message as a printf format (an unescaped '%'
        crashes printf-style hosts, fmpy's logger among them)."""
        super().log(msg.replace("%", "%%"), status, category)

    def _error(self, msg: str) -> None:
        self.log(f"{self.modelName} '{self.instance_name}': {msg}", Fmi2Status.error)

    def _fail_init(self, problems: list[str]) -> None:
        msg = (f"{self.modelName} '{self.instance_name}': cannot initialize: " + "; ".join(problems))
        self.log(msg, Fmi2Status.error)
        self._failed = msg
        raise ValueError(msg)

    # -- FMI call sequence ----------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None = None, tolerance=None):
        if self._phase != INSTANTIATED:
            raise RuntimeError(f"{self.modelName}: fmi2SetupExperiment is allowed only after instantiation "
                               f"(now in {self._phase}); call fmi2Reset first")
        if not _finite(start_time):
            raise ValueError(f"{self.modelName}: startTime = {start_time!r} must be finite")
        if stop_time is not None and not (_finite(stop_time) and stop_time >= start_time):
            raise ValueError(f"{self.modelName}: stopTime = {stop_time!r} must be finite and >= startTime "
                             f"= {start_time!r}")
        self._t_start = self._t = float(start_time)
        self._t_stop = None if stop_time is None else float(stop_time)
        self._t_stop_eff = _INF if stop_time is None else self._t_stop + 1e-9 * max(1.0, abs(self._t_stop))

    def enter_initialization_mode(self):
        if self._phase != INSTANTIATED:
            raise RuntimeError(f"{self.modelName}: fmi2EnterInitializationMode is allowed only once, "
                               f"after instantiation (now in {self._phase})")
        self._phase = INIT

    def exit_initialization_mode(self):
        if self._phase != INIT:
            raise RuntimeError(f"{self.modelName}: fmi2ExitInitializationMode is allowed only in "
                               f"initialization mode (now in {self._phase})")
        problems = []
        for i, spec in enumerate(self.VARIABLES):
            x = self._v[i]
            if spec.kind == "Real" and spec.causality != "output" and not _finite(x):
                problems.append(f"{spec.name} = {x!r} must be finite")
        if problems:
            self._fail_init(problems)
        problems = self._init_model()
        if problems:
            self._fail_init(problems)
        self._phase = STEP
        self._dirty = False

    def terminate(self):
        if self._phase not in (STEP, INIT):
            raise RuntimeError(f"{self.modelName}: fmi2Terminate is allowed only after initialization "
                               f"(now in {self._phase})")
        self._phase = TERMINATED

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
            self._error(f"doStep({current_time!r}, {step_size!r}) failed: {type(exc).__name__}: {exc}")
            return False

    def _do_step_checked(self, current_time: float, step_size: float) -> bool:
        """The slow path of :meth:`do_step`: diagnose, or step if all is well."""
        if self._phase != STEP:
            hint = {INSTANTIATED: "call fmi2SetupExperiment, fmi2EnterInitializationMode and "
                                  "fmi2ExitInitializationMode first",
                    INIT: "call fmi2ExitInitializationMode first",
                    TERMINATED: "the instance is terminated; call fmi2Reset to run again"}[self._phase]
            if self._failed:
                hint = f"initialization failed: {self._failed}"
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
    def _check_get(self, vrs, kind: str) -> None:
        if not self._kind_all[kind].issuperset(vrs):
            bad = [i for i in vrs if i not in self._kind_all[kind]]
            raise TypeError(f"{self.modelName}: value references {bad} are not {kind} variables")
        if self._phase == INIT:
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

    def _check_set(self, vrs, kind: str) -> None:
        allowed = (self._kind_step_settable if self._phase == STEP else self._kind_init_settable)[kind]
        if not allowed.issuperset(vrs):
            bad = [self.VARIABLES[i].name if 0 <= i < len(self.VARIABLES) else i
                   for i in vrs if i not in allowed]
            what = ("only inputs can be set after initialization; parameters are fixed"
                    if self._phase == STEP else "only inputs and parameters can be set")
            raise ValueError(f"{self.modelName} '{self.instance_name}': cannot set {bad} as {kind} in "
                             f"{self._phase}: {what}")
        if self._phase == TERMINATED:
            raise RuntimeError(f"{self.modelName}: cannot set variables after fmi2Terminate")
        self._dirty = True

    def get_real(self, vrs):
        # Fast path in step mode; values are Python floats (or ints, which
        # the C side converts with PyFloat_AsDouble just the same).
        if self._phase is STEP and not self._dirty and self._real_all.issuperset(vrs):
            v = self._v
            return [v[i] for i in vrs]
        self._check_get(vrs, "Real")
        return [float(self._v[i]) for i in vrs]

    def set_real(self, vrs, values):
        if self._phase is STEP and self._real_step_settable.issuperset(vrs):
            self._dirty = True
        else:
            self._check_set(vrs, "Real")
        v = self._v
        for i, x in zip(vrs, values):
            v[i] = x

    def get_integer(self, vrs):
        self._check_get(vrs, "Integer")
        v = self._v
        return [int(v[i]) for i in vrs]

    def set_integer(self, vrs, values):
        self._check_set(vrs, "Integer")
        v = self._v
        for i, x in zip(vrs, values):
            v[i] = int(x)

    def get_boolean(self, vrs):
        self._check_get(vrs, "Boolean")
        v = self._v
        return [bool(v[i]) for i in vrs]

    def set_boolean(self, vrs, values):
        self._check_set(vrs, "Boolean")
        v = self._v
        for i, x in zip(vrs, values):
            v[i] = bool(x)

    def get_string(self, vrs):
        raise TypeError(f"{self.modelName}: has no String variables")

    def set_string(self, vrs, values):
        raise TypeError(f"{self.modelName}: has no String variables")

    # -- FMU state: every variable plus the hidden state ----------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        return {"v": list(self._v), "phase": self._phase, "dirty": self._dirty, "t": self._t,
                "t_start": self._t_start, "t_stop": self._t_stop, "failed": self._failed,
                "hidden": copy.deepcopy(self._hidden_state())}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._v[:] = state["v"]
        # the canonical constant, not the (equal) string a deserialized state
        # carries: the fast paths test ``self._phase is STEP``
        self._phase = {ph: ph for ph in (INSTANTIATED, INIT, STEP, TERMINATED)}[state["phase"]]
        self._dirty = state["dirty"]
        self._t = state["t"]
        self._t_start = state["t_start"]
        self._t_stop = state["t_stop"]
        self._t_stop_eff = _INF if self._t_stop is None else self._t_stop + 1e-9 * max(1.0, abs(self._t_stop))
        self._failed = state["failed"]
        self._restore_hidden(copy.deepcopy(state["hidden"]))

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
