"""FMU state, each FMU (built with canGetAndSetFMUstate and canSerializeFMUstate).

Save at t1, run to t2, restore, rerun to t2: bit for bit the same outputs;
the same through serialize / deserialize, and into another instance.  The
hidden state must matter for the test to mean something, so:

- OceanDisturbance runs with the Gauss-Markov drift on (its RNG state);
- PpcController is saved at t1 = 0.02 s, just before it leaves its funnel
  (at 0.04 s): from t1 to t2 the violation counter goes 0 -> 1, the episode
  flag false -> true and the running peaks grow, so each must come back with
  the state, or the rerun counts, logs or peaks differently (checked: a
  template that drops the counter and the flag fails this test);
- AuvPlant carries its integrator state, ReferenceTrajectory only its time.
"""

from __future__ import annotations

import numpy as np

from fmi_harness import OK, SCENARIOS, Instance, assert_bitwise_equal, grid

H = 0.01
T1, T2 = 0.02, 0.5
PTS = grid(T2, H)
K1 = int(round(T1 / H))


def _steps(inst, model, k0, k1):
    sc = SCENARIOS[model.name]
    rows = []
    for k in range(k0, k1):
        if sc.inputs:
            assert inst.set(sc.inputs(PTS[k])) == OK
        assert inst.step(PTS[k], H) == OK, inst.errors
        rows.append(inst.get(model.outputs))
    return np.array(rows, dtype=float)


def _started(model) -> Instance:
    inst = Instance(model)
    assert SCENARIOS[model.name].start(inst) == OK, inst.errors
    return inst


def _hidden_state_matters(model, first: np.ndarray, inst: Instance) -> None:
    col = {n: j for j, n in enumerate(model.outputs)}
    if model.name == "PpcController":
        v = first[:, col["funnel.violations"]]
        assert v[0] == 0 and v[-1] == 1            # the counter changes between t1 and t2
        assert first[0, col["funnel.ok"]] == 1 and first[-1, col["funnel.ok"]] == 0
        assert first[-1, col["xi_peak.r"]] > first[0, col["xi_peak.r"]]
        # each (re)run logs the same first episode; none counts a second one
        assert inst.warnings and all("funnel exit #1 at t = 0.04 s" in w for w in inst.warnings)
    if model.name == "OceanDisturbance":
        assert np.ptp(first[:, col["current.y"]]) > 1e-3   # the drift moves the current


def test_get_set_state_round_trip_is_bitwise(model):
    inst = _started(model)
    try:
        _steps(inst, model, 0, K1)
        state = inst.fmu.getFMUstate()
        first = _steps(inst, model, K1, len(PTS) - 1)
        assert inst.step(T1, H) != OK                       # time moved on: t1 is not the current time
        for _ in range(2):                                  # a state can be restored more than once
            inst.fmu.setFMUstate(state)
            assert_bitwise_equal(_steps(inst, model, K1, len(PTS) - 1), first, f"{model.name} rerun")
        inst.fmu.freeFMUstate(state)
        _hidden_state_matters(model, first, inst)
        assert inst.step(T2, H) == OK                       # and the run goes on from t2
    finally:
        inst.terminate_and_free()


def test_serialize_round_trip_is_bitwise(model):
    inst = _started(model)
    other = _started(model)
    try:
        _steps(inst, model, 0, K1)
        state = inst.fmu.getFMUstate()
        blob = inst.fmu.serializeFMUstate(state)
        inst.fmu.freeFMUstate(state)
        assert isinstance(blob, bytes) and len(blob) > 100
        first = _steps(inst, model, K1, len(PTS) - 1)
        # into the same instance
        restored = inst.fmu.deSerializeFMUstate(blob)
        inst.fmu.setFMUstate(restored)
        inst.fmu.freeFMUstate(restored)
        assert_bitwise_equal(_steps(inst, model, K1, len(PTS) - 1), first, f"{model.name} same instance")
        # into another instance that never ran: the blob carries everything
        restored = other.fmu.deSerializeFMUstate(blob)
        other.fmu.setFMUstate(restored)
        other.fmu.freeFMUstate(restored)
        assert_bitwise_equal(_steps(other, model, K1, len(PTS) - 1), first, f"{model.name} other instance")
        _hidden_state_matters(model, first, inst)
        # the serialization is a pure function of the state
        s2 = inst.fmu.getFMUstate()
        s3 = other.fmu.getFMUstate()
        assert inst.fmu.serializeFMUstate(s2) == other.fmu.serializeFMUstate(s3)
        inst.fmu.freeFMUstate(s2)
        other.fmu.freeFMUstate(s3)
    finally:
        inst.terminate_and_free()
        other.terminate_and_free()


def test_a_restored_state_keeps_the_step_mode_fast_paths():
    """After serialize/deserialize the phase must be the template's constant
    again (its fast paths test ``phase is STEP``), not an equal string; else
    every later doStep/getReal/setReal silently takes the slow path (measured
    28% slower per doStep).  Checked on the template itself, no build."""
    from auvppc_fmi import AuvFmuBase, V

    class Probe(AuvFmuBase):
        VARIABLES = (V("u", "Real", "input", "1", "input u", 0.0), V("y", "Real", "output", "1", "output y"))

        def _step_model(self, t, h):
            self._v[1] = self._v[0] * h
            return True

    s = Probe(instance_name="probe")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    blob = Probe._fmu_state_to_bytes(s._get_fmu_state())
    s._set_fmu_state(Probe._fmu_state_from_bytes(blob))

    def slow(*args):
        raise AssertionError("slow path taken")

    s._do_step_checked = s._check_get = s._check_set = slow
    s.set_real([0], [2.0])
    assert s.do_step(0.0, 0.5) is True, s.log_queue
    assert s.get_real([1]) == [1.0]
