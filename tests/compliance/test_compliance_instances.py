"""Instances and reset, each FMU: two instances in one process are
independent and equal, bit for bit, to the same runs done one after the
other; ``fmi2Reset`` and a rerun equal a fresh instance; repeated runs in
one process are bit for bit identical."""

from __future__ import annotations

import numpy as np

from fmi_harness import OK, SCENARIOS, Instance, assert_bitwise_equal, grid, run_pair, scenario_run

PTS = grid(1.0, 0.01)

#: a second configuration per model, so that the two instances really differ
OTHER = {
    "AuvPlant": ({"m_u": 300.0, "X_u": -40.0, "y0": 3.0}, lambda f: (lambda t: {k: 1.5 * v for k, v in f(t).items()})),
    "PpcController": ({"k_u": 300.0, "rho_o_0": 0.85},
                      lambda f: (lambda t: {**f(t), "nu.u": 0.9, "ref.z": f(t)["ref.z"] + 1.0})),
    "OceanDisturbance": ({"seed": 2, "current_x": 0.5}, lambda f: f),
    "ReferenceTrajectory": ({"radius": 30.0, "phase": 0.3}, lambda f: f),
}


def _solo(model, params, inputs):
    sc = SCENARIOS[model.name]
    with Instance(model) as i:
        assert i.init({**sc.params, **params}, inputs(0.0) if inputs else {}) == OK, i.errors
        rows = [i.get(model.outputs)]
        for t0, t1 in zip(PTS[:-1], PTS[1:]):
            if inputs:
                i.set(inputs(t0))
            assert i.step(t0, t1 - t0) == OK
            rows.append(i.get(model.outputs))
    return np.array(rows, dtype=float)


def test_two_instances_are_independent_and_equal_sequential_runs(model):
    sc = SCENARIOS[model.name]
    params_b, derive = OTHER[model.name]
    in_a = sc.inputs
    in_b = derive(sc.inputs) if sc.inputs else None
    seq_a = _solo(model, {}, in_a)
    seq_b = _solo(model, params_b, in_b)
    ra, rb = run_pair(model, PTS, (sc.params, in_a), ({**sc.params, **params_b}, in_b))
    assert_bitwise_equal(ra, seq_a, f"{model.name} A")
    assert_bitwise_equal(rb, seq_b, f"{model.name} B")
    assert not np.array_equal(seq_a, seq_b)


def test_reset_and_rerun_equal_a_fresh_instance(model):
    sc = SCENARIOS[model.name]
    fresh = scenario_run(model, PTS)
    with Instance(model) as i:
        assert sc.start(i) == OK
        for t0, t1 in zip(PTS[:50], PTS[1:51]):               # half a run, then reset mid-run
            if sc.inputs:
                i.set(sc.inputs(t0))
            assert i.step(t0, t1 - t0) == OK
        for _ in range(2):
            assert i.call("reset") == OK
            assert sc.start(i) == OK
            rows = [i.get(model.outputs)]
            for t0, t1 in zip(PTS[:-1], PTS[1:]):
                if sc.inputs:
                    i.set(sc.inputs(t0))
                assert i.step(t0, t1 - t0) == OK
                rows.append(i.get(model.outputs))
            assert_bitwise_equal(np.array(rows, dtype=float), fresh, f"{model.name} after reset")


def test_repeated_runs_are_bitwise_identical(model):
    first = scenario_run(model, PTS)
    for _ in range(3):
        assert_bitwise_equal(scenario_run(model, PTS), first, model.name)
    assert np.isfinite(first).all() and np.ptp(first, axis=0).max() > 0      # something happens
