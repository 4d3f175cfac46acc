"""Variable communication steps (canHandleVariableCommunicationStepSize = true)
and the stop time, each FMU.

A random partition of [0, 10] s (400 steps, sizes 0.01 to 0.04 s) against
the fixed-step run:

- AuvPlant, constant inputs (so both runs integrate the same ODE), h_int =
  0.02 s.  Tolerance from RK4 itself: its global error goes as h^4, so the
  fixed run's error is err(h_int) ~ (16/15) |y(h_int) - y(h_int/2)|
  (Richardson, computed here); each variable step is cut into equal substeps
  of at most h_int, so that run's error is at most err(h_int) too, and
  |y_var - y_fix| <= 2 err(h_int) + 1e-12 (1 + |y|) (round-off).  Measured:
  about 0.28 of this bound, 1.7e-9 at most.
- ReferenceTrajectory and OceanDisturbance (drift off): outputs after
  doStep(t, h) are the source at t + h, whatever h; checked at every point of
  both runs to 1e-12 against the formula, and at t = 10 s against each other.
  (With the Gauss-Markov drift on, the sample path depends on the partition
  by design: one draw per step, exact in distribution, not pathwise.)
- PpcController: after doStep(t_k, h_k) its outputs are the law at t_k for
  any h_k (sample and hold): checked against the core law at every t_k.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmi_harness import DISCARD, OK, SCENARIOS, Instance, grid, helix, random_partition, run

STOP = 10.0
PARTITION = random_partition(STOP, 400, seed=20261213)
CONST = {"tau.X": 150.0, "tau.M": 5.0, "tau.N": -8.0, **{f"wave.{d}": 0.3 for d in "XYZKMN"},
         "current.x": 0.1, "current.y": -2.5, "current.z": 0.0}


def _plant(model, pts, h_int):
    with Instance(model) as i:
        assert i.init({"h_int": h_int}, CONST) == OK
        return run(i, pts, model.outputs, lambda t: CONST)


def _source_formula(name):
    if name == "ReferenceTrajectory":
        return lambda t: np.array(helix(t))
    from auvppc import disturbance as dist

    D = dist.DisturbanceParams()
    table = dist.draw_waves(D)
    return lambda t: np.array((D.current_x, D.current_y, D.current_z) + dist.waves(t, table))


def _scenario(model, pts, **params):
    sc = SCENARIOS[model.name]
    with Instance(model) as i:
        assert i.init(params, sc.inputs(0.0) if sc.inputs else {}) == OK, i.errors
        return run(i, pts, model.outputs, sc.inputs)


def test_variable_step_partition_matches_fixed_steps(model):
    assert PARTITION[-1] == STOP and np.ptp(np.diff(PARTITION)) > 0.02
    if model.name == "AuvPlant":
        h_int = 0.02
        fix = _plant(model, grid(STOP, h_int), h_int)[-1]
        half = _plant(model, grid(STOP, h_int), h_int / 2)[-1]
        var = _plant(model, PARTITION, h_int)[-1]
        bound = 2.0 * (16.0 / 15.0) * np.abs(fix - half) + 1e-12 * (1.0 + np.abs(fix))
        diff = np.abs(var - fix)
        print(f"\nAuvPlant: max |var - fix| = {diff.max():.2e}, max ratio to the RK4 bound = {(diff / bound).max():.2f}")
        assert np.all(diff <= bound), dict(zip(model.outputs, diff / bound))
        assert diff.max() > 0                          # the partitions really differ
        assert np.abs(var[3:12] - fix[3:12]).max() < 1e-8 and np.abs(fix).max() > 10
    elif model.name in ("ReferenceTrajectory", "OceanDisturbance"):
        f = _source_formula(model.name)
        fixed_pts = grid(STOP, 0.01)
        off = {"gm_speed_sigma": 0.0, "gm_dir_sigma": 0.0} if model.name == "OceanDisturbance" else {}
        var, fix = _scenario(model, PARTITION, **off), _scenario(model, fixed_pts, **off)
        for pts, rows in ((PARTITION, var), (fixed_pts, fix)):
            expect = np.array([f(t) for t in pts])
            assert np.abs(rows - expect).max() <= 1e-12 * (1 + np.abs(expect).max())
        assert np.abs(var[-1] - fix[-1]).max() <= 1e-12 * (1 + np.abs(fix[-1]).max())
    else:
        from auvppc.control import PpcLaw, PpcParams

        sc = SCENARIOS[model.name]
        law = PpcLaw(PpcParams())
        rows = _scenario(model, PARTITION)
        col = {n: j for j, n in enumerate(model.outputs)}
        names = ["tau.X", "tau.M", "tau.N", "err.e_d", "err.e_o", "err.e_t", "cmd.u_d", "cmd.q_d", "cmd.r_d",
                 *(f"xi.{c}" for c in "dotuqr"), *(f"rho.{c}" for c in "dotuqr")]
        for k, t in enumerate(PARTITION[:-1]):
            u = sc.inputs(t)
            R = [u[f"pose.R{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)]
            tau, err, cmd, xi, rho, _ = law.evaluate(t, u["pose.x"], u["pose.y"], u["pose.z"], R, u["nu.u"],
                                                     u["nu.q"], u["nu.r"], u["ref.x"], u["ref.y"], u["ref.z"])
            expect = np.array(tau + err + cmd + xi + rho)
            got = rows[k + 1, [col[n] for n in names]]
            assert np.abs(got - expect).max() <= 1e-12 * (1 + np.abs(expect).max()), t


def test_stop_time_is_hit_exactly(model):
    sc = SCENARIOS[model.name]
    with Instance(model) as i:
        assert i.init(sc.params, sc.inputs(0.0) if sc.inputs else {}, stop=STOP) == OK
        last = run(i, PARTITION, model.outputs, sc.inputs)[-1]
        assert i.step(STOP, 1e-6) == DISCARD                 # nothing beyond it
        assert f"goes past stopTime = {STOP!r}" in i.errors[-1]
    if model.name == "ReferenceTrajectory":
        assert np.abs(last - np.array(helix(STOP))).max() < 1e-12


@pytest.mark.parametrize("interval", [0.03, 0.07])
def test_simulate_fmu_shortens_the_last_step_onto_the_stop_time(model, interval):
    """fmpy, seeing canHandleVariableCommunicationStepSize, ends with a short step."""
    sc = SCENARIOS[model.name]
    kw = {}
    if sc.inputs:
        t = np.linspace(0.0, 1.0, 101)
        cols = [sc.inputs(x) for x in t]
        dtype = [("time", np.float64)] + [(n, np.float64) for n in cols[0]]
        sig = np.array([(x, *c.values()) for x, c in zip(t, cols)], dtype=dtype)
        kw["input"] = sig
    res = simulate_fmu(str(model.unzip_dir), stop_time=1.0, output_interval=interval, start_values=dict(sc.params),
                       output=model.outputs[:3], **kw)
    assert res["time"][-1] == 1.0
    assert 0 < res["time"][-1] - res["time"][-2] < interval
    assert len(res) == math.ceil(1.0 / interval - 1e-9) + 1
    if model.name == "ReferenceTrajectory":
        assert np.abs(np.array(list(res[-1])[1:]) - np.array(helix(1.0))).max() < 1e-12
