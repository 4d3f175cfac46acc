"""The FMI 2.0 call sequence of the template slave and its status policy: no Python exception
ever leaves a callback (pythonfmu 0.7.0 turns one into fmi2Fatal and frees the slave, so the host's
next call crashes); a refused call is logged as fmi2Error during that call, and the fast paths of
the stepping loop (set, doStep, get) cost a few comparisons and one slice each.  The policy per
callback is the docstring of :class:`AuvFmuBase`; the README section "Errors and FMI status policy"
gives the messages.

Why one module of over 600 lines: the call sequence is one state machine, and most of its
length is the per-callback policy table in the docstring of :class:`AuvFmuBase`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Sequence
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Slave as _PyFmuSlave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

import auvppc

from .state import StateMixin
from .variables import FMI_INTEGER_MAX, FMI_INTEGER_MIN, V, class_tables, edit_model_description, register_all

__all__ = ["AuvFmuBase", "CallError", "escape_log", "INSTANTIATED", "INIT", "STEP", "TERMINATED", "ERROR",
           "PHASES"]

_INF = float("inf")
_NAN = float("nan")
INSTANTIATED, INIT, STEP, TERMINATED = "instantiated", "initialization mode", "step mode", "terminated"
ERROR = "the error state"
#: phase name -> the canonical constant (a restored state carries an equal string; the fast paths test identity)
PHASES = {ph: ph for ph in (INSTANTIATED, INIT, STEP, TERMINATED, ERROR)}
_FALLBACK = {"Real": _NAN, "Integer": 0, "Boolean": False, "String": ""}
#: at most this many non-finite outputs, and largest inputs, are named in a refusal
_NAMED, _NAMED_INPUTS = 6, 3


def escape_log(msg: str) -> str:
    """``msg`` for an FMI 2.0 logger: '%' doubled (printf format) and '#'
    doubled (the FMI Library's ``#<type><vr>#`` value-reference escape)."""
    return msg.replace("%", "%%").replace("#", "##")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _stop_bound(t_stop: float | None) -> float:
    """The last communication point a step may reach: stopTime plus a relative 1e-9 of slack."""
    return _INF if t_stop is None else t_stop + 1e-9 * max(1.0, abs(t_stop))


def _finite_sum(values) -> bool:
    """Whether ``values`` are numbers that sum finite (NaN and inf propagate through the sum);
    False for anything that cannot be summed."""
    try:
        x = sum(values, 0.0)
    except TypeError:
        return False
    return x - x == 0.0


def _contiguous(vrs: list) -> slice | None:
    """``slice(a, b)`` if ``vrs`` is exactly ``a, a + 1, ..., b - 1``, else None."""
    if not vrs:
        return slice(0, 0)
    a = vrs[0]
    return slice(a, a + len(vrs)) if vrs == list(range(a, a + len(vrs))) else None


def _head_run(vrs: list) -> tuple[slice, tuple[int, ...] | None]:
    """The longest leading run ``a, a + 1, ...`` of ``vrs`` as a slice, and the references after
    it (None if there are none): a getter serves the run by one slice and appends the rest."""
    if not vrs:
        return slice(0, 0), None
    a, n = vrs[0], 1
    while n < len(vrs) and vrs[n] == a + n:
        n += 1
    return slice(a, a + n), (tuple(vrs[n:]) or None)


class CallError(Exception):
    """A refused FMI call; the text says what, where and how to fix."""


class AuvFmuBase(StateMixin, _PyFmuSlave):
    """Template slave: subclasses define ``VARIABLES`` and the hooks ``_init_model()``,
    ``_step_model(t, h)``, ``_commit_step()``, ``_init_outputs()``, ``_refresh_outputs()``
    and ``_hidden_state()`` / ``_restore_hidden(state)``.

    Values live in one list ``self._v`` indexed by value reference: the inputs
    as set, the parameters, and the outputs, computed once per step by
    ``_step_model`` and served from there by the getters.  Hooks may raise
    :class:`CallError` (or anything): the guard of each callback turns it into
    the policy below.

    Never crash a host: the status policy.  pythonfmu 0.7.0 can return only
    ``fmi2OK``, and ``fmi2Discard`` from ``doStep`` (``do_step`` returning
    False); a Python exception leaving any callback becomes ``fmi2Fatal``, and
    its handler frees the Python slave, so that *any* later call into the
    instance (``fmi2Terminate``, ``fmi2FreeInstance`` as every C host calls
    them) reads freed memory and crashes the host.  So **no exception ever
    leaves a callback**: each is guarded, and a failure is delivered like this:

    1. the failure is logged with status ``fmi2Error`` through the FMU logger,
       *during the very call that failed*, as ``"<Model> '<instance>': <what>,
       <where>, <how to fix>"`` (a master treats an error-status message during
       a call as the failure of that call; ``cosim`` does);
    2. the callback returns ``fmi2OK`` (getters: a list of the right length and
       type: the held values, or NaN / 0 / false / "" for unknown references);
    3. the instance enters the **error state**, sticky until ``fmi2Reset``:
       every later ``doStep`` returns ``fmi2Discard`` with the stored message,
       setters and ``fmi2SetFMUstate`` are refused (logged again), getters
       return the held values, and ``fmi2Terminate`` and ``fmi2FreeInstance``
       work, as hosts call them after an error.

    ==================================  ===========================================================
    callback                            on failure
    ==================================  ===========================================================
    ``fmi2Instantiate`` (``__init__``)  never raises; a failure puts the new instance in the error
                                        state (also what ``fmi2Reset`` runs)
    ``fmi2SetupExperiment``             wrong state, non-finite start/stop, stop < start: error state
    ``fmi2EnterInitializationMode``     wrong state: error state
    ``fmi2ExitInitializationMode``      wrong state; any parameter or input not finite, outside its
                                        declared ``min``/``max`` or (Integer) the FMI Integer type;
                                        impossible parameters; an initial state outside Sec. IV-A;
                                        non-finite outputs at the start: error state with "cannot
                                        initialize: <every problem>"
    ``fmi2DoStep``                      ``fmi2Discard``, the instance usable (state and outputs
                                        unchanged): not in step mode, wrong communication point,
                                        h <= 0 or not finite, a step past stopTime, a step above a
                                        model's cost bound (the plants: ``h_int``), a non-finite
                                        input, non-finite outputs (a finite but absurd input; checked
                                        here for every model), a strict funnel exit.  In the error
                                        state: ``fmi2Discard`` with the stored message.  An
                                        unexpected exception: ``fmi2Discard`` and error state
    ``fmi2Set*``                        unknown or wrong-type reference, a variable not settable in
                                        this state (outputs; parameters after initialization), an
                                        Integer outside the FMI Integer type: nothing is set, error
                                        state.  A non-finite Real input is stored: ``doStep`` refuses
    ``fmi2Get*``                        unknown or wrong-type reference: fallback values, error
                                        state.  A feedthrough model read after a non-finite input,
                                        or after inputs that make its outputs non-finite, keeps its
                                        held outputs and logs an error (not sticky)
    ``fmi2Terminate``                   twice, or before initialization: error state.  In the error
                                        state: accepted quietly (hosts call it after an error)
    ``fmi2GetFMUstate``                 failure: an invalid state object, error state
    ``fmi2SetFMUstate``                 in the error state, or a malformed/invalid state: error state
    ``fmi2(De)SerializeFMUstate``       class methods (no instance to log through): never raise;
                                        malformed bytes give an invalid state object, refused (and
                                        logged) by ``fmi2SetFMUstate``
    ==================================  ===========================================================

    Reading outputs after setting inputs without a ``doStep`` is legal FMI 2.0:
    a model with direct feedthrough (``FEEDTHROUGH``, the controllers) recomputes
    them from the new inputs at the current communication point (no state
    advances, no funnel bookkeeping); the others return their outputs at the
    current time, on which new inputs act only in the next ``doStep``.

    Log messages escape ``%`` as ``%%`` and ``#`` as ``##``: FMI 2.0 hosts treat
    the message as a printf format, and FMI Library hosts read ``#<type><vr>#``
    as a value-reference escape.
    """

    VARIABLES: ClassVar[tuple[V, ...]] = ()
    #: True if outputs depend on inputs within a step (direct feedthrough).
    FEEDTHROUGH: ClassVar[bool] = False
    #: The outputs ``_step_model`` returns (a slice of value references); None: every variable from
    #: the first output to the last.  Outputs outside it are the model's to write in ``_commit_step``.
    STEP_OUTPUTS: ClassVar[slice | None] = None
    #: How to fix non-finite outputs, in a refused step's message.
    HINT: ClassVar[str] = "inputs and parameters of a physical magnitude"
    author = "auv-ppc-cosim developers"
    license = "MIT"
    version = auvppc.__version__
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=200.0, step_size=0.001)
    #: Class attributes the fast paths read, copied onto each instance by ``__init__``: CPython
    #: 3.11 caches reads of instance attributes, not reads of class attributes through an
    #: instance (each such read is a full lookup through the MRO).  A subclass extends it.
    _HOT: ClassVar[tuple[str, ...]] = ("_step_out", "_step_n", "_commits")
    #: The call sequence's own fields live in slots, not in the instance dict: with pythonfmu's
    #: and the models' attributes that dict would pass CPython's 30 shared keys, become a plain
    #: dict, and every attribute read and method lookup of the fast paths would miss its cache.
    __slots__ = ("_v", "_phase", "_failed", "_dirty", "_t_start", "_t_stop", "_t_stop_eff", "_t", "_get_key",
                 "_get_sl", "_get_more", "_set_key", "_set_sl", "_set_n", "_inputs_ok")
    # what the FMU-state mixin needs from the call sequence
    _PHASES = PHASES
    _ERROR = ERROR
    _stop_bound = staticmethod(_stop_bound)

    def __init_subclass__(cls, **kwargs):
        """Derive the per-class tables once (not per instance: ``__init__``
        also runs on every ``fmi2Reset``)."""
        super().__init_subclass__(**kwargs)
        for name, value in class_tables(cls.__name__, cls.VARIABLES).items():
            setattr(cls, name, value)
        cls._real_all = cls._kind_all["Real"]
        cls._real_step_settable = cls._kind_step_settable["Real"]
        cls._step_out = cls.STEP_OUTPUTS or cls._out_span
        cls._step_n = len(range(*cls._step_out.indices(len(cls.VARIABLES))))
        # the fast path skips the call of a commit hook the model does not define
        cls._commits = cls._commit_step is not AuvFmuBase._commit_step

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
        # the last value references validated for the step-mode fast paths (a copy, never the
        # caller's list, which it may change): a get serves its leading run by one slice and
        # appends the references after it; a set writes one slice (None: not contiguous)
        self._get_key: list | None = None
        self._get_sl = slice(0, 0)
        self._get_more: tuple[int, ...] | None = None
        self._set_key: list | None = None
        self._set_sl: slice | None = None
        self._set_n = -1
        # False: a Real input may be non-finite (set so, or written by a path that did not look),
        # and the next doStep checks every input (the slow path), setting it True if all are
        # finite; the set fast path clears it when the values it stores do not sum finite
        self._inputs_ok = False
        try:
            cls = type(self)
            for name in self._HOT:
                setattr(self, name, getattr(cls, name))
            self.modelName = cls.__name__
            doc = type(self).__doc__
            self.description = doc.strip().splitlines()[0] if doc else None
            register_all(self, self.VARIABLES, self._v)
        except Exception as exc:  # never raise from fmi2Instantiate / fmi2Reset
            self._fail("fmi2Instantiate", exc)

    def to_xml(self, model_options: dict | None = None) -> Element:
        return edit_model_description(super().to_xml(model_options or {}), self.VARIABLES, self.FEEDTHROUGH)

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

    @staticmethod
    def _refuse(msg: str) -> None:
        raise CallError(msg)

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
            self._t_stop_eff = _stop_bound(self._t_stop)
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
            if not problems:
                bad = self._non_finite_outputs()
                if bad:
                    problems = [f"the outputs at t = {self._t!r} s are not finite ({bad}) for the finite "
                                f"{self._largest_inputs()}; use inputs and parameters of a physical magnitude"]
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

    # -- doStep ----------------------------------------------------------------
    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            # Fast path: everything in order.  The inputs were checked as they were set (one sum
            # per set: NaN and inf propagate; ``_inputs_ok``), and the outputs the model computed
            # are checked by one sum before they are written to the buffer and the model commits.
            if (self._phase is STEP and self._inputs_ok and 0.0 < step_size < _INF
                    and -1e-9 <= current_time - self._t <= 1e-9 and current_time + step_size <= self._t_stop_eff):
                y = self._step_model(current_time, step_size)
                if y is None:
                    return False
                s = sum(y, 0.0)
                if s - s == 0.0 and len(y) == self._step_n:
                    self._v[self._step_out] = y
                    if self._commits:
                        self._commit_step()
                    self._t = current_time + step_size
                    self._dirty = False
                    return True
                return self._accept_step(y, current_time, step_size)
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
        self._inputs_ok = True
        y = self._step_model(current_time, step_size)
        return False if y is None else self._accept_step(y, current_time, step_size)

    def _accept_step(self, y: Sequence, t: float, h: float) -> bool:
        """Write the step's outputs ``y`` and commit the model's state, or refuse the step (logged,
        nothing written or committed) if an output is not finite."""
        n = self._step_n
        if len(y) != n:
            raise RuntimeError(f"_step_model returned {len(y)} values for the {n} outputs of {self._step_out}")
        bad = self._non_finite_outputs(y, self._step_out.start)
        if bad:
            self._error(f"doStep({t!r}, {h!r}) refused: the outputs {bad} are not finite for the finite "
                        f"{self._largest_inputs()}; use {self.HINT} (the state and the outputs stay those of "
                        f"t = {t!r} s)")
            return False
        self._v[self._step_out] = y
        self._commit_step()
        self._t = t + h
        self._dirty = False
        return True

    def _non_finite_input(self) -> str | None:
        """``"name = value"`` of the first non-finite Real input, or None."""
        v = self._v
        for i in range(self._in_slice.start, self._in_slice.stop):
            x = v[i]
            if not (x - x == 0.0):
                return f"{self.VARIABLES[i].name} = {x!r}"
        return None

    def _non_finite_outputs(self, values: Sequence | None = None, start: int = 0) -> str:
        """``"name = value, ..."`` of the Real outputs that are not finite ("" if none): in the
        buffer, or in ``values`` holding the variables from value reference ``start`` on."""
        specs = self.VARIABLES
        if values is None:
            values = self._v
        idx = [i for i in self._real_out if 0 <= i - start < len(values)]
        bad = [(i, values[i - start]) for i in idx if not (values[i - start] - values[i - start] == 0.0)]
        more = f" and {len(bad) - _NAMED} more" if len(bad) > _NAMED else ""
        return ", ".join(f"{specs[i].name} = {x!r}" for i, x in bad[:_NAMED]) + more

    def _largest_inputs(self) -> str:
        """The Real inputs of largest magnitude, largest first, as text (or, for a model without
        inputs, its Real parameters): the likely cause of non-finite outputs."""
        v, specs = self._v, self.VARIABLES
        idx = list(range(self._in_slice.start, self._in_slice.stop))
        what = "inputs"
        if not idx:
            idx = [i for i, s in enumerate(specs) if s.causality == "parameter" and s.kind == "Real"]
            what = f"parameters ({self.modelName} has no inputs)"
        idx.sort(key=lambda i: -abs(v[i]))
        return f"{what} {', '.join(f'{specs[i].name} = {v[i]!r}' for i in idx[:_NAMED_INPUTS])} (largest first)"

    # -- getters and setters ---------------------------------------------------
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
                self._recompute_outputs(self._init_outputs, "outputs not computed")
        elif self._dirty and self.FEEDTHROUGH and self._phase == STEP:
            # Direct feedthrough (declared in ModelStructure): outputs read after new inputs
            # reflect those inputs at the current communication point, as FMI 2.0 allows and
            # container masters (fmu-manipulation-toolbox, fmpy) rely on.
            bad = self._non_finite_input()
            if bad is None:
                if self._recompute_outputs(self._refresh_outputs, "outputs not recomputed"):
                    self._dirty = False
            else:  # never compute from (or output) NaN: keep the held outputs; doStep will refuse
                self._error(f"outputs not recomputed: input {bad} is not finite; they keep the values of "
                            f"the last communication point")

    def _recompute_outputs(self, hook, what: str) -> bool:
        """Run ``hook`` (it writes outputs); keep its outputs if they are finite, else log why
        and keep the held ones.  True if kept."""
        v, out = self._v, self._out_span
        held = v[out]
        hook()
        bad = self._non_finite_outputs()
        if not bad:
            return True
        v[out] = held
        self._error(f"{what}: they would not be finite ({bad}) for the finite {self._largest_inputs()}; "
                    f"they keep their held values")
        return False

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
        self._inputs_ok = False

    def get_real(self, vrs):
        # Fast path in step mode: the references the last checked call used, served by one slice
        # (values are Python floats).  A comparison that cannot be made (an array) takes the
        # checked path.
        try:
            if vrs == self._get_key and self._phase is STEP and not self._dirty:
                more = self._get_more
                if more is None:
                    return self._v[self._get_sl]
                v = self._v
                out = v[self._get_sl]
                for i in more:
                    out.append(v[i])
                return out
        except Exception:
            pass
        try:
            if self._phase is STEP and not self._dirty and self._real_all.issuperset(vrs):
                key = list(vrs)
                self._get_key = key
                self._get_sl, self._get_more = _head_run(key)
                v = self._v
                return [v[i] for i in key]
            if self._phase is not ERROR:
                self._check_get(vrs, "Real")
            return self._held(vrs, "Real", float)
        except Exception as exc:
            self._fail("fmi2GetReal", exc)
            return [_NAN] * len(vrs)

    def set_real(self, vrs, values):
        # Fast path in step mode: the references the last checked call used, written by one
        # slice, and the values checked finite by one sum (a non-finite input is stored, and
        # the next doStep's slow path names it).  A comparison or sum that cannot be made (an
        # array, a string) takes the checked path.
        try:
            if vrs == self._set_key and self._phase is STEP and len(values) == self._set_n:
                s = sum(values, 0.0)  # a float start skips sum's int loop
                if not (s - s == 0.0):
                    self._inputs_ok = False
                self._dirty = True
                sl = self._set_sl
                if sl is not None:
                    self._v[sl] = values
                    return
                v = self._v
                for i, x in zip(vrs, values):
                    v[i] = x
                return
        except Exception:
            pass
        try:
            if self._phase is STEP and self._real_step_settable.issuperset(vrs) and len(values) == len(vrs):
                key = list(vrs)
                self._set_key, self._set_sl, self._set_n = key, _contiguous(key), len(key)
                self._dirty = True
                if not _finite_sum(values):  # finite values keep what was known of the other inputs
                    self._inputs_ok = False
            else:
                self._check_set(vrs, "Real", values)
            v = self._v
            for i, x in zip(vrs, values):
                v[i] = x
        except Exception as exc:
            self._fail("fmi2SetReal", exc)

    def _inputs_finite(self) -> bool:
        """Whether every Real input holds a finite number (what ``_inputs_ok`` caches)."""
        return _finite_sum(self._v[self._in_slice])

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

    # -- hooks of the model ----------------------------------------------------
    def _init_model(self) -> list[str]:
        """Validate parameters, build the model, write outputs at t0; return problems."""
        return []

    def _init_outputs(self) -> None:
        """In initialization mode: write provisional outputs from parameters/inputs."""

    def _refresh_outputs(self) -> None:
        """Step mode, FEEDTHROUGH only: recompute the outputs from the inputs just set,
        at the current communication point, without advancing any state."""

    def _step_model(self, t: float, h: float) -> Sequence | None:
        """The values of the outputs ``STEP_OUTPUTS`` at the end of the step ``[t, t + h]``, with
        the new hidden state kept pending for :meth:`_commit_step`; nothing may change here.
        None (after logging why) refuses the step.  The template writes the values, if they
        are all finite, and then commits."""
        raise NotImplementedError

    def _commit_step(self) -> None:
        """Make the pending state of the last :meth:`_step_model` the model's state (the
        template calls it once the step's outputs are written)."""
