"""Tests of the REMUS 100 wrench allocator (:mod:`auvppc.allocation`) and of
the two new FMUs (Remus100Plant, WrenchAllocator), built into a temporary
directory with pythonfmu and driven with fmpy.

Oracles: the plant's forward actuator model (:func:`auvppc.remus100.actuator_forces`,
itself checked against the numpy formulation in ``test_remus100.py``) and the
closed forms of the notes (delta_r = N / (2.729 U^2), delta_s = -M / (3.821 U^2)).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pythonfmu.enums import Fmi2Status

from auvppc import remus100 as core
from auvppc.allocation import Allocator, AllocatorParams
from auvppc.remus100 import REMUS100

D2R = math.pi / 180.0
ALLOC = Allocator()
C = REMUS100.compile()


@pytest.mark.parametrize("X, M, N, u, v, w", [
    (20.0, 0.5, -0.4, 1.5, 0.0, 0.0), (40.0, -1.0, 1.2, 2.5, 0.1, -0.05), (0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
    (-5.0, 0.2, 0.3, 2.0, 0.0, 0.0), (-60.0, 0.0, 0.0, 2.0, 0.0, 0.0), (100.0, 0.0, 0.0, 0.0, 0.0, 0.0)])
def test_unsaturated_allocation_is_inverted_by_the_plant_actuator_model(X, M, N, u, v, w):
    a = ALLOC.allocate(X, M, N, u, v, w)
    assert not (a.sat_n or a.sat_delta_r or a.sat_delta_s)
    Xf, _, _, _, Mf, Nf = core.actuator_forces(a.n, a.delta_r, a.delta_s, u, v, w, C)
    assert (Xf, Mf, Nf) == pytest.approx((X, M, N), abs=1e-9)
    assert (a.X, a.M, a.N) == pytest.approx((X, M, N), abs=1e-9)


def test_fin_angles_match_the_closed_forms_of_the_notes():
    a = ALLOC.allocate(0.0, 1.0, 1.0, 1.5)
    assert a.delta_r == pytest.approx(1.0 / (2.729 * 1.5 ** 2), rel=1e-3)
    assert a.delta_s == pytest.approx(-1.0 / (3.821 * 1.5 ** 2), rel=1e-3)


def test_speed_floor_bounds_the_command_and_the_expected_wrench_is_honest():
    a0 = ALLOC.allocate(0.0, 0.0, 0.1, 0.0)          # at rest: the fins can do nothing
    a_floor = ALLOC.allocate(0.0, 0.0, 0.1, 0.5)
    assert a0.delta_r == pytest.approx(a_floor.delta_r)  # command as at U_min = 0.5 m/s
    assert a0.N == 0.0                                   # but no moment expected at rest
    assert not a0.sat_delta_r
    a = ALLOC.allocate(0.0, 0.0, 0.1, 0.3)
    assert a.N == pytest.approx(0.1 * 0.3 ** 2 / 0.5 ** 2)


def test_saturation_flags_and_saturated_wrench():
    a = ALLOC.allocate(500.0, 10.0, -10.0, 1.5)
    assert a.sat_n and a.sat_delta_r and a.sat_delta_s
    assert a.n == REMUS100.n_max
    assert a.delta_r == -REMUS100.delta_max_r and a.delta_s == -REMUS100.delta_max_s
    Xf, _, _, _, Mf, Nf = core.actuator_forces(a.n, a.delta_r, a.delta_s, 1.5, 0.0, 0.0, C)
    assert (a.X, a.M, a.N) == pytest.approx((Xf, Mf, Nf), rel=1e-12)
    assert abs(a.N) < 10.0 and abs(a.M) < 10.0
    b = ALLOC.allocate(-500.0, 0.0, 0.0, 1.5)
    assert b.sat_n and b.n == -REMUS100.n_max


def test_thrust_command_is_monotone_and_continuous_through_zero():
    Ts = np.linspace(-20, 100, 241)
    ns = [ALLOC.thrust_command(T, 0.944 * 1.5) for T in Ts]
    Tmin = -(ALLOC._b * 0.944 * 1.5) ** 2 / (4 * ALLOC._a)
    fwd = [n for T, n in zip(Ts, ns) if T >= Tmin]
    assert all(b >= a for a, b in zip(fwd, fwd[1:]))
    for T, n in zip(Ts, ns):
        Xp, _ = core.propeller(n, 0.944 * 1.5, C)
        assert Xp == pytest.approx(T, abs=1e-9)


def test_bad_allocator_parameters_are_named():
    with pytest.raises(ValueError, match=r"U_min = 0.0 m/s must be a finite number > 0"):
        Allocator(AllocatorParams(U_min=0.0))
    p = AllocatorParams(vehicle=dataclasses.replace(REMUS100, n_max=-1.0))
    assert "n_max = -1.0 rpm must be > 0" in p.problems()


# =========================================================================== the FMUs

@pytest.fixture(scope="module")
def models(tmp_path_factory):
    from cosim.build import build_one
    from fmi_harness import Model

    dest = tmp_path_factory.mktemp("remus_fmus")
    out = {}
    for m in ("Remus100Plant", "WrenchAllocator"):
        build_one(m, dest, force=True)               # builds and runs fmpy's validate_fmu
        out[m] = Model(dest / f"{m}.fmu", dest / m)
    return out


def test_plant_fmu_equals_the_core_and_outputs_actuator_wrench(models):
    from fmi_harness import Instance, run

    inst = Instance(models["Remus100Plant"])
    params = {"x0": 0.0, "y0": 0.0, "z0": 0.0, "u0": 1.5, "n0": 1000.0, "h_int": 0.01}
    inputs = {"cmd.n": 1525.0, "cmd.delta_r": 10 * D2R, "cmd.delta_s": -5 * D2R, "current.x": 0.2}
    assert inst.init(params=params, start=0.0, stop=10.0) == 0
    outs = ["pose.x", "pose.y", "pose.z", "nu.u", "nu.r", "nu_r.u", "act.n", "act.delta_r", "act.delta_s",
            "act.X", "act.M", "act.N", "pose.R11", "pose.R21"]
    pts = np.linspace(0.0, 10.0, 501)
    Y = run(inst, pts, outs, inputs=lambda t: inputs)
    inst.terminate_and_free()
    R0 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    x = core.initial_state((0, 0, 0), R0, (1.5, 0, 0, 0, 0, 0), (1000.0, 0, 0))
    U = (1525.0, 10 * D2R, -5 * D2R) + (0.0,) * 6 + (0.2, 0.0, 0.0)
    for k in range(500):
        x = core.advance(pts[k], x, U, C, pts[k + 1] - pts[k], 0.01)
    ur, vr, wr = core.relative_velocity(x, U)
    X, _, _, _, M, N = core.actuator_forces(x[13], x[14], x[15], ur, vr, wr, C)
    R = core.rotation(x)
    expect = [x[0], x[1], x[2], x[7], x[12], ur, x[13], x[14], x[15], X, M, N, R[0], R[3]]
    assert Y[-1].tolist() == pytest.approx(expect, rel=1e-12, abs=1e-12)
    assert Y[0, 6] == 1000.0 and Y[0, 3] == 1.5          # initial outputs from the parameters
    assert Y[-1, 7] == pytest.approx(10 * D2R, rel=1e-6)  # the rudder lag (0.1 s) has settled


def test_allocator_fmu_drives_the_plant_fmu(models):
    """WrenchAllocator -> Remus100Plant at a held wrench: the plant's act.*
    settle to the allocator's expected alloc.* (Gauss-Seidel order)."""
    from fmi_harness import Instance

    a = Instance(models["WrenchAllocator"])
    p = Instance(models["Remus100Plant"])
    assert p.init(params={"u0": 1.5, "n0": 1200.0}, start=0.0, stop=20.0) == 0
    assert a.init(inputs={"tau.X": 15.0, "tau.M": 0.4, "tau.N": -0.3, "nu.u": 1.5}, start=0.0, stop=20.0) == 0
    h = 0.01
    for k in range(1000):
        t = k * h
        nu = p.get(["nu_r.u", "nu_r.v", "nu_r.w"])
        assert a.set({"tau.X": 15.0, "tau.M": 0.4, "tau.N": -0.3, "nu.u": nu[0], "nu.v": nu[1], "nu.w": nu[2]}) == 0
        assert a.step(t, h) == 0
        cmd = a.get(["cmd.n", "cmd.delta_r", "cmd.delta_s"])
        assert p.set(dict(zip(["cmd.n", "cmd.delta_r", "cmd.delta_s"], cmd))) == 0
        assert p.step(t, h) == 0
    act = p.get(["act.X", "act.M", "act.N"])
    exp = a.get(["alloc.X", "alloc.M", "alloc.N"])
    sat = a.get(["sat.n", "sat.delta_r", "sat.delta_s"])
    a.terminate_and_free()
    p.terminate_and_free()
    assert sat == [False, False, False]
    assert act == pytest.approx([15.0, 0.4, -0.3], rel=0.02, abs=0.02)
    assert exp == pytest.approx([15.0, 0.4, -0.3], rel=1e-9)


def test_plant_slave_rejects_impossible_parameters_with_named_messages():
    """The slave class called directly (no build, no FMI): exitInitializationMode
    lists every problem."""
    from Remus100Plant import Remus100Plant

    s = Remus100Plant(instance_name="bad")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.set_real([s.vr("m"), s.vr("n0"), s.vr("R0_11")], [-1.0, 3000.0, 2.0])
    s.exit_initialization_mode()          # never raises (the template's status policy): logs the error
    msg = s.log_queue[-1].msg
    assert s.log_queue[-1].status == Fmi2Status.error
    assert s.do_step(0.0, 0.01) is False  # and the next doStep is refused
    assert "m = -1.0 kg must be > 0" in msg
    assert "R0 (R0_11..R0_33) is not orthonormal" in msg
