"""Calls out of order (FMI 2.0.4 §4.2.4, state machine of the calling
sequence from master to slave), each case a check of its own, each run in its
own child process.

Every case is *advisory*: FMI 2.0 puts no duty on the FMU to detect a call
out of order, and FMI 3.0 (§2.2.3) asks for fmi3Error only when the FMU
detects one; the precondition is the importer's.  A case whose call may never
return (non-finite or huge steps, undefined calls) is a *probe*: it runs
with the short ``--probe-timeout``, and a hang is a warn "did not return
within N s".

An illegal call passes when it is *refused*: a status of fmi2Discard,
fmi2Error or fmi2Fatal, and the process survives it (and, unless the status
was fatal, a following ``fmi2FreeInstance`` too).  The note records a status
other than fmi2Error (fmi2Discard is meant for fmi2DoStep, §2.1.3; fmi2Fatal
leaves the instance, and every other instance of the FMU, unusable).

A status of fmi2OK or fmi2Warning fails the check, with one exception: an FMU
that cannot return fmi2Error from that function (pythonfmu 0.7.0 slaves) may
refuse through its logger, *and* stay refused.  The call passes, with a note,
when the FMU logged a message of status fmi2Error during it and the legal
continuation (the calls a master would make next, ending with the next legal
``fmi2DoStep``) is then refused too: the error is sticky, nothing runs on as
if the call had been fine.  An error logged while the instance carries on is
a failure.
"""

from __future__ import annotations

import math
from typing import Callable

from .driver import DISCARD, ERROR, FATAL, WARNING, Driver, Instance, status_name
from . import clauses as Q
from .dynamic import BODIES, Failed, Prereq, _desc, _log, start, steps
from .model import is_real
from .registry import ADVISORY, PASS, Check, Outcome, register

__all__ = ["CASES"]

STATE_MACHINE = "FMI 2.0.4 §4.2.4 state machine of the calling sequence"
DO_STEP = "FMI 2.0.4 §4.2.2 fmi2DoStep"


def _refused(inst: Instance, st: int, what: str, then: Callable[[], int] | None = None) -> Outcome:
    """The outcome of the illegal call just made; ``then()`` makes the legal
    continuation and returns the first status worse than fmi2Warning (or the
    last one), for an FMU that answered with fmi2OK but logged an error."""
    call = _desc(inst, st)
    if st <= WARNING:
        logged = inst.logged_errors
        if not logged or then is None:
            raise Failed(f"{what} was accepted with {status_name(st)}"
                         + (f" (it logged: {logged[0][:200]})" if logged else ""), call)
        after = then()
        cont = _desc(inst, after)
        if after <= WARNING:
            raise Failed(f"{what} returned {status_name(st)} and logged an error ({logged[0][:200]}), but the "
                         f"instance carried on as if it were fine: the legal continuation {cont}", cont)
        inst.free()
        return Outcome(PASS, f"{what}: refused by the fmi2Error message logged during the call "
                             f"({logged[0][:200]}); the legal continuation was refused too ({cont})", call,
                       note=f"the call returned {status_name(st)}, not {status_name(ERROR)}; the refusal is in the "
                            f"log and sticky")
    note = ""
    if st == FATAL:
        note = (f"refused with {status_name(FATAL)}: the instance (and every instance of this FMU) is unusable "
                f"afterwards; {status_name(ERROR)} would let the master free or reset it")
    elif st == DISCARD and not inst.last.startswith(("fmi2DoStep", "fmi3DoStep")):
        note = (f"{status_name(DISCARD)} is meant for a call that can be retried differently; {status_name(ERROR)} is "
                f"the status for this call")
    log = inst.log_tail(1)
    inst.free()
    return Outcome(PASS, f"{what}: refused with {status_name(st)}" + (f"; logged: {log[0][:200]}" if log else ""),
                   call, note=note)


def _instantiated(drv: Driver) -> Instance:
    return drv.instance("seq")


def _sequence(inst: Instance, calls) -> int:
    """Make ``calls`` in order; the first status worse than fmi2Warning, else the last."""
    st = 0
    for f in calls:
        st = f()
        if st > WARNING:
            return st
    return st


def _from_instantiated(drv: Driver, inst: Instance) -> Callable[[], int]:
    return lambda: _sequence(inst, (lambda: inst.setup(drv.start), inst.enter,
                                    lambda: inst.set(drv.init_values(drv.start)), inst.exit,
                                    lambda: inst.step(drv.start, drv.h)))


def _from_init_mode(drv: Driver, inst: Instance) -> Callable[[], int]:
    return lambda: _sequence(inst, (lambda: inst.set(drv.init_values(drv.start)), inst.exit,
                                    lambda: inst.step(drv.start, drv.h)))


def _from_setup(drv: Driver, inst: Instance) -> Callable[[], int]:
    return lambda: _sequence(inst, (inst.enter, lambda: inst.set(drv.init_values(drv.start)), inst.exit,
                                    lambda: inst.step(drv.start, drv.h)))


def _next_step(drv: Driver, inst: Instance) -> Callable[[], int]:
    """After :func:`_stepping`: the legal next step, from start + h."""
    t = float(drv.points()[1])
    return lambda: inst.step(t, float(drv.points()[2] - t) if len(drv.points()) > 2 else drv.h)


def _stepping(drv: Driver) -> Instance:
    inst = drv.instance("seq")
    start(drv, inst)
    steps(drv, inst, drv.points(), 0, 1)
    return inst


def _c_dostep_before_init(drv):
    inst = _instantiated(drv)
    return _refused(inst, inst.step(drv.start, drv.h), "fmi2DoStep right after fmi2Instantiate")


def _c_dostep_in_init(drv):
    inst = _instantiated(drv)
    for f in (lambda: inst.setup(drv.start), inst.enter):
        st = f()
        if st > WARNING:
            raise Prereq(f"{_desc(inst, st)}{_log(inst)}")
    return _refused(inst, inst.step(drv.start, drv.h), "fmi2DoStep in initialization mode")


def _c_dostep_after_terminate(drv):
    inst = _stepping(drv)
    st = inst.terminate()
    if st > WARNING:
        raise Prereq(f"fmi2Terminate after a step: {_desc(inst, st)}{_log(inst)}")
    return _refused(inst, inst.step(drv.start + drv.h, drv.h), "fmi2DoStep after fmi2Terminate")


def _c_enter_twice(drv):
    inst = _instantiated(drv)
    for f in (lambda: inst.setup(drv.start), inst.enter):
        st = f()
        if st > WARNING:
            raise Prereq(f"{_desc(inst, st)}{_log(inst)}")
    return _refused(inst, inst.enter(), "a second fmi2EnterInitializationMode", _from_init_mode(drv, inst))


def _c_exit_before_enter(drv):
    inst = _instantiated(drv)
    st = inst.setup(drv.start)
    if st > WARNING:
        raise Prereq(f"{_desc(inst, st)}{_log(inst)}")
    return _refused(inst, inst.exit(), "fmi2ExitInitializationMode before fmi2EnterInitializationMode",
                    _from_setup(drv, inst))


def _c_setup_after_init(drv):
    inst = _stepping(drv)
    return _refused(inst, inst.setup(drv.start), "fmi2SetupExperiment in step mode", _next_step(drv, inst))


def _c_terminate_before_init(drv):
    inst = _instantiated(drv)
    return _refused(inst, inst.terminate(), "fmi2Terminate right after fmi2Instantiate",
                    _from_instantiated(drv, inst))


def _scalar_outputs(m):
    from .model import size

    return [v for v in m.outputs if size(v) == 1]


def _c_set_output(drv):
    v = _scalar_outputs(drv.model)[0]
    inst = _stepping(drv)
    st, (x,) = inst.get([v])
    value = (not bool(x)) if v.type == "Boolean" else (x + 1.0 if is_real(v) else int(x) + 1)
    return _refused(inst, inst.set({v.name: value}), f"setting output {v.name} in step mode", _next_step(drv, inst))


def _fixed_parameter(model):
    from .model import VALUE_TYPES, size

    return next((v for v in model.variables("parameter") if v.variability == "fixed"
                 and v.type in VALUE_TYPES and size(v) == 1), None)


def _c_set_fixed_parameter(drv):
    v = _fixed_parameter(drv.model)
    inst = _stepping(drv)
    st, (x,) = inst.get([v])
    value = (not bool(x)) if v.type == "Boolean" else (x + 1.0 if is_real(v) else int(x) + 1)
    return _refused(inst, inst.set({v.name: value}), f"setting fixed parameter {v.name} in step mode",
                    _next_step(drv, inst))


def _c_time_ahead(drv):
    inst = _stepping(drv)
    t = drv.start + drv.h
    return _refused(inst, inst.step(t + 5 * drv.h, drv.h),
                    f"fmi2DoStep at {t + 5 * drv.h:g} s where the last step ended at {t:g} s")


def _c_time_back(drv):
    inst = _stepping(drv)
    return _refused(inst, inst.step(drv.start, drv.h),
                    f"fmi2DoStep again from {drv.start:g} s where the last step ended at {drv.start + drv.h:g} s")


def _h_case(value: float, label: str):
    def f(drv):
        inst = _stepping(drv)
        return _refused(inst, inst.step(drv.start + drv.h, value), f"fmi2DoStep with communicationStepSize = {label}")
    return f


def _c_h_huge(drv):
    """h = 1e300 is a legal step size when no stopTime is set: any status is an answer, a hang or a crash is not."""
    inst = _stepping(drv)
    st = inst.step(drv.start + drv.h, 1e300)
    call = _desc(inst, st)
    if not inst.fatal:
        inst.free()
    return Outcome(PASS, f"fmi2DoStep with communicationStepSize = 1e300 returned {status_name(st)}", call)


def _c_configuration_mode(drv):
    inst = _stepping(drv)
    st = inst._traced("fmi3EnterConfigurationMode", "", lambda: inst.host.call("fmi3EnterConfigurationMode"))
    return _refused(inst, st, "fmi3EnterConfigurationMode in Step Mode, with no tunable structural parameter",
                    _next_step(drv, inst))


def _no_reconfiguration(m, o):
    if not m.v3:
        return "FMI 2.0 has no configuration mode"
    tunable = [v.name for v in m.variables("structuralParameter") if v.variability == "tunable"]
    if tunable:
        return f"tunable structural parameters {tunable[:3]}: reconfiguration is legal here (not exercised)"
    return None


def _c_unknown_vr(drv):
    inst = _stepping(drv)
    vr = max(v.valueReference for v in drv.model.md.modelVariables) + 1000
    st = inst.get_undefined(vr)
    return _refused(inst, st, f"{inst.last.split('(')[0]} of value reference {vr}, which the model does not define",
                    _next_step(drv, inst))


def _has_outputs(m, o):
    return None if _scalar_outputs(m) else "no scalar outputs"


_ALWAYS = lambda m, o: None  # noqa: E731
#: FMI 2.0 puts no duty on the FMU to detect a call outside its state machine; FMI 3.0 asks for fmi3Error
#: only *when* the FMU detects one (§2.2.3): so every case below is advisory
MACHINE2 = ("Summary: the state machine of §4.2.4 lists the calls allowed in each state; the text puts on the FMU "
            "no duty to detect a call outside it (a call out of order is the importer's error).")
SET2 = ("Summary: fmi2SetXXX in step mode is for inputs and tunable parameters (§4.2.4 state machine, §2.2.7 "
        f"causality); setting anything else is the importer's error. {Q.FIXED2}")
SET3 = f"{Q.SET_STEP3}. {Q.FIXED3}"
VR2 = ("Summary: the value references an importer passes to fmi2GetXXX are those of the model description "
       "(§2.1.7); an undefined one is the importer's error.")
DOSTEP3 = "FMI 3.0 §4.2.1 fmi3DoStep"
VR3 = ("Summary: the value references an importer passes to fmi3Get{VariableType} are those of the model "
       "description (§2.2.6); an undefined one is the importer's error.")
WARN_MACHINE = ("the FMU accepted a call the importer must not make (or did not return): allowed by the standard, "
                "but a faulty importer then runs on unnoticed")
WARN_PROBE = ("the FMU accepted a step size the importer must not give, or did not return within the probe timeout "
              "(an internal fixed-step integrator with h = inf never does): allowed, since the precondition "
              "is the importer's")

#: id -> (title, 2.0 clause, body, applies, 2.0 quote, 3.0 clause, 3.0 quote, n/a reason for 3.0, probe)
CASES: dict[str, tuple] = {
    "sequence.dostep_before_init": ("fmi2DoStep before initialization is refused", STATE_MACHINE,
                                    _c_dostep_before_init, _ALWAYS, MACHINE2, "FMI 3.0 §2.2.3, §2.3 state machine",
                                    Q.ERROR3, None, False),
    "sequence.dostep_in_init_mode": ("fmi2DoStep in initialization mode is refused", STATE_MACHINE,
                                     _c_dostep_in_init, _ALWAYS, MACHINE2, "FMI 3.0 §2.2.3, §2.3 state machine",
                                     Q.ERROR3, None, False),
    "sequence.dostep_after_terminate": ("fmi2DoStep after fmi2Terminate is refused", STATE_MACHINE,
                                        _c_dostep_after_terminate, _ALWAYS, MACHINE2,
                                        "FMI 3.0 §2.2.3, §2.3 state machine", Q.ERROR3, None, False),
    "sequence.enter_init_twice": ("a second fmi2EnterInitializationMode is refused", STATE_MACHINE,
                                  _c_enter_twice, _ALWAYS, MACHINE2, "FMI 3.0 §2.2.3, §2.3 state machine",
                                  Q.ERROR3, None, False),
    "sequence.exit_init_before_enter": ("fmi2ExitInitializationMode before enter is refused", STATE_MACHINE,
                                        _c_exit_before_enter, _ALWAYS, MACHINE2,
                                        "FMI 3.0 §2.2.3, §2.3 state machine", Q.ERROR3, None, False),
    "sequence.setup_after_init": ("fmi2SetupExperiment in step mode is refused", STATE_MACHINE,
                                  _c_setup_after_init, _ALWAYS, MACHINE2, "", "",
                                  "FMI 3.0 has no fmi3SetupExperiment: start, stop and tolerance are arguments of "
                                  "fmi3EnterInitializationMode", False),
    "sequence.terminate_before_init": ("fmi2Terminate before initialization is refused", STATE_MACHINE,
                                       _c_terminate_before_init, _ALWAYS, MACHINE2,
                                       "FMI 3.0 §2.2.3, §2.3 state machine", Q.ERROR3, None, False),
    "sequence.set_output": ("setting an output is refused", "FMI 2.0.4 §2.2.7 causality (fmi2SetXXX on "
                            "inputs and parameters only), §4.2.4", _c_set_output, _has_outputs, SET2,
                            "FMI 3.0 §2.3 Step Mode, §2.4.7 causality", SET3, None, False),
    "sequence.set_fixed_parameter": ("setting a fixed parameter in step mode is refused",
                                     "FMI 2.0.4 §2.2.7 variability=fixed, §4.2.4", _c_set_fixed_parameter,
                                     lambda m, o: None if _fixed_parameter(m) else "no fixed parameter", SET2,
                                     "FMI 3.0 §2.3 Step Mode, §2.4.7 variability", SET3, None, False),
    "sequence.dostep_time_ahead": ("fmi2DoStep at a communication point ahead of the FMU's time is refused",
                                   DO_STEP + " (tc_i+1 = tc_i + hc_i)", _c_time_ahead, _ALWAYS, Q.DOSTEP2,
                                   DOSTEP3, Q.DOSTEP3, None, True),
    "sequence.dostep_time_back": ("fmi2DoStep from a communication point already passed is refused",
                                  DO_STEP + " (tc_i+1 = tc_i + hc_i; going back needs fmi2SetFMUstate)",
                                  _c_time_back, _ALWAYS, Q.DOSTEP2, DOSTEP3, Q.DOSTEP3, None, True),
    "sequence.dostep_h_zero": ("fmi2DoStep with h = 0 is refused", DO_STEP + " (hc_i > 0)", _h_case(0.0, "0"),
                               _ALWAYS, Q.DOSTEP2, DOSTEP3, Q.DOSTEP3, None, True),
    "sequence.dostep_h_negative": ("fmi2DoStep with h < 0 is refused", DO_STEP + " (hc_i > 0)",
                                   _h_case(-0.01, "-0.01"), _ALWAYS, Q.DOSTEP2, DOSTEP3, Q.DOSTEP3, None, True),
    "sequence.dostep_h_nonfinite": ("fmi2DoStep with h = inf is refused", DO_STEP + " (hc_i > 0, finite)",
                                    _h_case(math.inf, "inf"), _ALWAYS, Q.DOSTEP2, DOSTEP3, Q.DOSTEP3, None, True),
    "sequence.dostep_h_huge": ("fmi2DoStep with h = 1e300 returns (any status)", DO_STEP + " (hc_i > 0)",
                               _c_h_huge, _ALWAYS, Q.DOSTEP2, DOSTEP3, Q.DOSTEP3,
                               None, True),
    "sequence.enter_configuration_mode": ("fmi3EnterConfigurationMode without tunable structural parameters is "
                                          "refused", "FMI 2.0.4 §4.2.4 (FMI 2.0 has no configuration mode)", _c_configuration_mode,
                                          _no_reconfiguration, "Summary: FMI 2.0 has no configuration mode.",
                                          "FMI 3.0 §4.2.1 Step Mode, fmi3EnterConfigurationMode", Q.CONFIG3, None,
                                          False),
    "sequence.unknown_value_reference": ("fmi2GetReal of an undefined value reference is refused",
                                         "FMI 2.0.4 §2.1.7 getting values (vr must be defined)",
                                         _c_unknown_vr, _ALWAYS, VR2, "FMI 3.0 §2.2.6 getting values",
                                         VR3, None, True),
}

for _id, (_title, _clause, _f, _applies, _q2, _c3, _q3, _na3, _probe) in CASES.items():
    BODIES[_id] = (lambda f: (lambda drv, extra: f(drv)))(_f)
    register(Check(_id, _title, _clause, applies=_applies, klass=ADVISORY, quote=_q2, clause3=_c3,
                   quote3=_q3, na3=_na3, probe=_probe,
                   warn=WARN_PROBE if _probe and _id.startswith("sequence.dostep_h") else WARN_MACHINE))
