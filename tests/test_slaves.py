"""Each slave class driven in-process, without a build (as PythonFMU's own
``tests/test_fmi2slave.py`` does), in addition to the built-FMU suites.

What is asserted here is what pythonfmu 0.7.0's C bridge relies on: no
callback ever raises (an exception is fmi2Fatal and frees the slave), getters
always return a list of exactly ``len(vrs)`` values of the right Python type,
``__init__`` (also run by fmi2Reset) never raises, and the state class
methods never raise, whatever the call, its arguments and the phase.
"""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import pytest

_SOURCES = Path(__file__).resolve().parent.parent / "fmu_sources" / "auvppc_models"   # the slave scripts, as the FMUs bundle them
if str(_SOURCES) not in sys.path:
    sys.path.insert(0, str(_SOURCES))

MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
TYPES = {"Real": float, "Integer": int, "Boolean": bool}


def _new(model: str):
    mod = importlib.import_module(model)
    return mod, getattr(mod, model)(instance_name="inproc", resources=".", logger=0, visible=False)


def _vr(mod, model: str) -> dict[str, int]:
    """name -> value reference: the template's table of the class (a module may also export it as ``VR``)."""
    return getattr(mod, model)._VR


def _errors(slave) -> list[str]:
    return [m.msg for m in slave.log_queue if int(m.status) >= 3]


def _start(slave):
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()


@pytest.mark.parametrize("model", MODELS)
def test_each_slave_runs_from_its_start_values(model):
    mod, s = _new(model)
    _start(s)
    for k in range(20):
        assert s.do_step(k * 0.001, 0.001) is True, _errors(s)
        # one value per variable, by value reference: a slice written with the wrong length resizes it
        # (Remus100Plant once wrote 30 outputs into 33 places and lost 3 values a step)
        assert len(s._v) == len(mod.VARIABLES), (k, len(s._v))
    reals = [i for i, v in enumerate(mod.VARIABLES) if v.kind == "Real"]
    out = s.get_real(reals)
    assert len(out) == len(reals) and all(isinstance(x, float) and math.isfinite(x) for x in out)
    assert _errors(s) == []
    s.terminate()
    assert _errors(s) == []


def test_the_controller_slave_alone_gives_the_papers_t0_wrench():
    mod, s = _new("PpcController")
    _start(s)
    tau = s.get_real([mod.VR[n] for n in ("tau.X", "tau.M", "tau.N")])
    # oracle: the law written out here from eqs. (11)-(18) at p(0) = (-65, -15, 5), R(0) = yaw +90 deg,
    # nu = 0, p_d(0) = (-50, 0, 0) and the default gains and funnels
    e = (15.0, 15.0, -5.0)
    e_d = math.sqrt(sum(c * c for c in e))
    e_o, e_t = -e[0] / e_d, e[2] / e_d                       # o = (-1, 0, 0), t = (0, 0, 1)
    T = lambda x: math.log((1 + x) / (1 - x))                # noqa: E731
    u_d = 5.0 * T((e_d - 0.5 * 40.05) / (0.5 * 39.95))
    q_d, r_d = -1.0 * T(e_t / 0.45), 1.0 * T(e_o / 0.8)
    want = (-500.0 * T(-u_d / 2.0), -100.0 * T(-q_d / 2.0), -100.0 * T(-r_d / 3.0))
    assert tau == pytest.approx(want, rel=1e-12)
    assert tau == pytest.approx((477.3159, 127.2898, -261.0132), abs=5e-5)


def _calls(mod, s):
    """Every callback with hostile arguments."""
    n = len(mod.VARIABLES)
    nan, big = float("nan"), 10 ** 30
    vr_sets = [[], [0], [n + 5], [0, n + 5], list(range(n)), [-1]]
    out = []
    for vrs in vr_sets:
        out += [("get_real", (vrs,)), ("get_integer", (vrs,)), ("get_boolean", (vrs,)), ("get_string", (vrs,))]
        out += [("set_real", (vrs, [nan] * len(vrs))), ("set_real", (vrs, [1.0] * (len(vrs) + 1))),
                ("set_integer", (vrs, [big] * len(vrs))), ("set_boolean", (vrs, [True] * len(vrs))),
                ("set_string", (vrs, ["x"] * len(vrs)))]
    out += [("do_step", (0.0, 0.001)), ("do_step", (nan, 0.001)), ("do_step", (0.0, -1.0)),
            ("do_step", (0.0, 1e6)), ("setup_experiment", (nan, None, None)),
            ("setup_experiment", (0.0, -1.0, None)), ("enter_initialization_mode", ()),
            ("exit_initialization_mode", ()), ("terminate", ()), ("_get_fmu_state", ()),
            ("_set_fmu_state", ({"garbage": 1},)), ("_set_fmu_state", (None,)), ("_set_fmu_state", ([1, 2],))]
    return out


@pytest.mark.parametrize("model", MODELS)
def test_no_callback_raises_in_any_phase_and_getters_have_the_right_shape(model):
    mod, _ = _new(model)
    n_calls = len(_calls(mod, _new(model)[1]))
    for prefix in range(4):          # 0 instantiated, 1 setup, 2 initialization mode, 3 step mode
        for k in range(n_calls):
            _, s = _new(model)
            steps = [lambda: s.setup_experiment(0.0, None, None), s.enter_initialization_mode,
                     s.exit_initialization_mode][:prefix]
            for f in steps:
                f()
            # the call under test, then every call once more (also in whatever state it left)
            for name, args in [_calls(mod, s)[k]] + _calls(mod, s):
                got = getattr(s, name)(*args)   # must not raise
                if name.startswith("get_"):
                    kind = name[4:].capitalize()
                    assert isinstance(got, list) and len(got) == len(args[0])
                    py = TYPES.get(kind, str)
                    assert all(type(x) is py for x in got), (name, args, got)
                elif name == "do_step":
                    assert got in (True, False)


@pytest.mark.parametrize("model", MODELS)
def test_failures_are_logged_in_the_call_and_sticky_until_reset(model):
    mod, s = _new(model)
    _start(s)
    p = next(v.name for v in mod.VARIABLES if v.causality == "parameter" and v.kind == "Real")
    before = len(s.log_queue)
    s.set_real([_vr(mod, model)[p]], [1.0])                      # a fixed parameter in step mode
    errs = [m.msg for m in s.log_queue[before:]]
    assert len(errs) == 1 and f"cannot set ['{p}'] as Real in step mode" in errs[0]
    assert s.do_step(0.0, 0.001) is False
    assert "fmi2DoStep refused: the instance is in the error state since: cannot set" in s.log_queue[-1].msg
    s.terminate()                                                # accepted quietly after an error
    assert len(_errors(s)) == 2
    _, fresh = _new(model)                                      # what fmi2Reset runs: __init__ again
    _start(fresh)
    assert fresh.do_step(0.0, 0.001) is True and _errors(fresh) == []


@pytest.mark.parametrize("model", MODELS)
def test_state_bytes_never_raise_and_malformed_states_are_refused(model):
    mod, s = _new(model)
    cls = type(s)
    _start(s)
    assert s.do_step(0.0, 0.001)
    good = cls._fmu_state_to_bytes(s._get_fmu_state())
    for junk in (b"", b"\x00\xff", b"[1, 2]", b"{\"v\": 3}", good[: len(good) // 2]):
        st = cls._fmu_state_from_bytes(junk)                    # a classmethod call: must not raise
        assert isinstance(st, dict)
        assert isinstance(cls._fmu_state_to_bytes(object()), bytes)
        _, t = _new(model)
        _start(t)
        t._set_fmu_state(st)
        assert _errors(t) and "fmi2SetFMUstate" in _errors(t)[0]
        assert t.do_step(0.0, 0.001) is False
    _, t = _new(model)
    _start(t)
    t._set_fmu_state(cls._fmu_state_from_bytes(good))           # a good state restores exactly
    assert _errors(t) == [] and t.do_step(0.001, 0.001) is True


def test_named_value_references_follow_the_tables():
    """The slaves address variables by name (config.h style): the constants are the table positions."""
    for model in MODELS:
        mod = importlib.import_module(model)
        table = {v.name: i for i, v in enumerate(mod.VARIABLES)}
        assert _vr(mod, model) == table
        assert getattr(mod, "VR", table) == table
    ppc = importlib.import_module("PpcController")
    assert [ppc.VARIABLES[i].name for i in range(*ppc._LAW_OUT.indices(len(ppc.VARIABLES)))][:3] == \
        ["tau.X", "tau.M", "tau.N"]
    from auvppc_fmi import V, span

    with pytest.raises(ValueError, match="not consecutive"):
        span((V("a", "Real", "input", "1", ""), V("b", "Real", "input", "1", ""), V("c", "Real", "input", "1", "")),
             ["a", "c"])


def test_first_exit_outputs_in_process():
    mod, s = _new("PpcController")
    _start(s)
    vt, vc = mod.VR["funnel.first_exit_time"], mod.VR["funnel.first_exit_channel"]
    assert s.get_real([vt]) == [-1.0] and s.get_integer([vc]) == [0]
    # the vehicle held at its start while nothing moves: the yaw-rate channel leaves first (at 0.04 s)
    k = 0
    while s.get_integer([vc]) == [0] and k < 1000:
        assert s.do_step(k * 0.001, 0.001)
        k += 1
    assert s.get_integer([vc]) == [6] and s.get_real([vt]) == [pytest.approx(0.04, abs=1e-12)]
    assert s.get_integer([mod.VR["funnel.violations"]]) == [1]


# --------------------------------------------------------------------------- non-finite outputs, any FMU

#: admissible inputs for the models whose defaults are not (the controllers: the paper's start)
_GOOD = {"PpcController": {}, "LosPidController": {"pose.x": -65.0, "pose.y": -15.0, "pose.z": 5.0, "pose.R11": 0.0,
                                                   "pose.R12": -1.0, "pose.R21": 1.0, "pose.R22": 0.0,
                                                   "pose.R33": 1.0, "ref.x": -50.0},
         "WrenchAllocator": {"tau.X": 20.0, "tau.M": 1.0, "tau.N": -1.0, "nu.u": 1.5}}


def _ready(model: str, good: dict | None = None):
    """A slave initialized with admissible inputs and stepped once (0.01 s)."""
    mod, s = _new(model)
    good = _GOOD.get(model, {}) if good is None else good
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    if good:
        s.set_real([_vr(mod, model)[n] for n in good], list(good.values()))
    s.exit_initialization_mode()
    assert s.do_step(0.0, 0.01) is True, _errors(s)
    return mod, s


def _real_outputs(mod) -> list[int]:
    return [i for i, v in enumerate(mod.VARIABLES) if v.causality == "output" and v.kind == "Real"]


@pytest.mark.parametrize("model,name", [("PpcController", "pose.x"), ("PpcController", "ref.z"),
                                        *(("LosPidController", f"{p}.{c}") for p in ("pose", "ref") for c in "xyz"),
                                        ("WrenchAllocator", "nu.u"), ("WrenchAllocator", "nu.v"),
                                        ("AuvPlant", "tau.M"), ("Remus100Plant", "wave.X")])
def test_a_finite_input_that_makes_outputs_non_finite_is_discarded_and_changes_nothing(model, name):
    """fmi2Discard (do_step False) naming the input and the outputs; outputs, time and hidden state as they
    were: with the good input back, the next step equals that of a twin that never saw the absurd one."""
    mod, s = _ready(model)
    _, twin = _ready(model)
    vr, outs = _vr(mod, model), _real_outputs(mod)
    good = s.get_real([vr[name]])[0]
    before = s.get_real(outs)
    s.set_real([vr[name]], [1e300])
    assert s.do_step(0.01, 0.01) is False
    msg = _errors(s)[-1]
    assert f"{name} = 1e+300" in msg and ("are not finite" in msg or "would not be finite" in msg), msg
    named = [v.name for v in mod.VARIABLES if v.causality == "output" and f"{v.name} = " in msg]
    assert named or "pose.*" in msg, msg                       # the outputs (the plants: their groups)
    assert s._phase == "step mode" and s._t == 0.01            # usable, time did not move
    assert [s._v[i] for i in outs] == before                   # the held outputs (what a getter serves)
    s.set_real([vr[name]], [good])
    for k in (1, 2, 3):
        assert s.do_step(0.01 * k, 0.01) is True and twin.do_step(0.01 * k, 0.01) is True, _errors(s)
        assert s.get_real(outs) == twin.get_real(outs)         # bit for bit: nothing was committed


@pytest.mark.parametrize("model", MODELS)
def test_no_finite_input_gives_non_finite_outputs_with_ok(model):
    """Every Real input at +-1e300 (others good), 20 steps: each step is either accepted with every Real
    output finite, or discarded with the instance usable and the input named."""
    mod, _ = _new(model)
    names = [v.name for v in mod.VARIABLES if v.causality == "input" and v.kind == "Real"]
    outs = _real_outputs(mod)
    for name in names:
        for big in (1e300, -1e300):
            _, s = _ready(model)
            s.set_real([_vr(mod, model)[name]], [big])
            for k in range(1, 21):
                n_err = len(_errors(s))
                if s.do_step(0.01 * k, 0.01):
                    got = s.get_real(outs)
                    assert all(math.isfinite(x) for x in got), (name, big, k, got)
                else:
                    assert s._phase == "step mode", (name, big, _errors(s)[-1])
                    assert len(_errors(s)) == n_err + 1 and f"{name} = {big!r}" in _errors(s)[-1]
                    break


def test_the_template_checks_the_outputs_of_a_model_that_does_not():
    """A new model that writes whatever its law gives cannot forget the check: it is the template's."""
    from auvppc_fmi import AuvFmuBase, V

    class Careless(AuvFmuBase):
        VARIABLES = (V("u", "Real", "input", "1", "input u", 1.0), V("y", "Real", "output", "1", "y = u^2"),
                     V("z", "Real", "output", "1", "z = u"))

        def _step_model(self, t, h):
            u = self._v[0]
            return u * u, u

    s = Careless(instance_name="careless")
    _start(s)
    assert s.do_step(0.0, 0.5) is True and s.get_real([1, 2]) == [1.0, 1.0]
    s.set_real([0], [1e200])
    assert s.do_step(0.5, 0.5) is False
    assert _errors(s) == ["Careless 'careless': doStep(0.5, 0.5) refused: the outputs y = inf are not finite for the "
                          "finite inputs u = 1e+200 (largest first); use inputs and parameters of a physical "
                          "magnitude (the state and the outputs stay those of t = 0.5 s)"]
    assert s.get_real([1, 2]) == [1.0, 1.0]
    s.set_real([0], [3.0])
    assert s.do_step(0.5, 0.5) is True and s.get_real([1, 2]) == [9.0, 3.0]


def test_the_getter_and_setter_fast_paths_agree_with_the_checked_ones():
    """Served from the buffer by one slice (contiguous references) or per reference, the same values; a
    list the caller changes after a call is not mistaken for the cached one."""
    mod, s = _ready("AuvPlant")
    _, t = _ready("AuvPlant")
    vr = _vr(mod, "AuvPlant")
    pose = [vr[f"pose.{c}"] for c in ("x", "y", "z", "R11", "R12", "R13", "R21", "R22", "R23", "R31", "R32", "R33")]
    mixed = pose + [vr["nu.u"], vr["nu.q"], vr["nu.r"]]
    tau = [vr["tau.X"], vr["tau.M"], vr["tau.N"]]
    for k in range(1, 6):
        for vrs in (pose, mixed, pose, list(reversed(mixed))):
            assert s.get_real(list(vrs)) == [s._v[i] for i in vrs]
        key = list(tau)
        s.set_real(key, [10.0 * k, 1.0, -1.0])
        t.set_real(list(tau), [10.0 * k, 1.0, -1.0])
        key[1] = vr["wave.X"]                                  # changed after the call: a new set
        s.set_real(key, [10.0 * k, 0.0, -1.0])
        t.set_real([vr["tau.X"], vr["wave.X"], vr["tau.N"]], [10.0 * k, 0.0, -1.0])
        assert s._v == t._v
        assert s.do_step(0.01 * k, 0.01) and t.do_step(0.01 * k, 0.01)
    s.set_real(tau, [1.0, 2.0])                                # too few values: refused, nothing resized
    assert len(s._v) == len(mod.VARIABLES) and "3 value references but 2 values" in _errors(s)[-1]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("path", ["new references", "same references", "restored state"])
def test_a_non_finite_input_is_refused_by_the_next_step_whatever_path_stored_it(bad, path):
    """The template checks inputs as they are set (one sum per call, a flag the step reads): a
    non-finite value stored by the checked setter (new references), by the fast one (the references
    of the last call) or by restoring a state that held it, is refused by the next doStep, which
    names it; a finite value set again steps on."""
    model, name = "AuvPlant", "tau.M"
    mod, s = _ready(model)
    vr = _vr(mod, model)
    both = [vr["tau.X"], vr[name]]
    if path == "new references":
        s.set_real([vr[name]], [bad])
    elif path == "same references":
        s.set_real(both, [0.0, 0.0])
        assert s.do_step(0.01, 0.01) is True, _errors(s)
        s.set_real(both, [0.0, bad])
    else:
        s.set_real([vr[name]], [bad])
        blob = type(s)._fmu_state_to_bytes(s._get_fmu_state())
        s.set_real([vr[name]], [0.0])
        s._set_fmu_state(type(s)._fmu_state_from_bytes(blob))
    t = s._t
    assert s.do_step(t, 0.01) is False
    assert f"input {name}" in _errors(s)[-1] and "not finite" in _errors(s)[-1], _errors(s)
    s.set_real([vr[name]], [0.5])
    assert s.do_step(t, 0.01) is True, _errors(s)
