"""The LOS/PID baseline (auvppc.lospid, LosPidController): gains, geometry,
anti-windup, state, bad input, a closed loop on the paper's helix, the slave
class without a build and the built FMU through fmpy.

The closed loop here mirrors ``cosim.oracles.monolithic`` (Gauss-Seidel order: the
law at t_k on the state and p_d at t_k, held over [t_k, t_k + h], h = 1 ms;
the sources evaluated where their FMUs evaluate them) with the law swapped.

``python tests/test_lospid.py`` runs the study of ``docs/baseline.md`` (the
200-s paper run of both controllers and the perturbed plants) and prints its
tables; it is a study, not a test.
"""

from __future__ import annotations

import itertools
import math
import random
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

_ROOT = Path(__file__).resolve().parent.parent
for _p in (_ROOT / "fmu_sources", _ROOT / "fmu_sources" / "auvppc_models", _ROOT):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from auvppc import disturbance, plant, trajectory  # noqa: E402
from auvppc.lospid import (DIAG_NAMES, STATE_NAMES, LosPidLaw, LosPidParams, closed_loop_problems,  # noqa: E402
                           pid_pole_placement)
from auvppc.vehicle import DAMPING_NAMES, MASS_NAMES, VehicleParams  # noqa: E402

H = 1e-3
#: the paper's start (Sec. V) with the proper R(0) (yaw +90 deg), as cosim/scenarios/paper.toml
P0 = (-65.0, -15.0, 5.0)
R_YAW90 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
CURRENT = (0.0, -2.5, 0.0)
COLUMNS = ("time", "x", "y", "z", "u", "v", "w", "p", "q", "r", "X", "M", "N") + DIAG_NAMES


# =========================================================================== the closed loop

def closed_loop(params: LosPidParams = LosPidParams(), vehicle: VehicleParams = VehicleParams(),
                stop_time: float = 60.0, step: float = H, record_every: int = 10,
                disturbance_params: disturbance.DisturbanceParams = disturbance.DisturbanceParams()):
    """The paper scenario with the baseline, Gauss-Seidel, as ``cosim.oracles.monolithic``.

    Returns a structured array with :data:`COLUMNS` every ``record_every``
    steps (the row at t_k holds the state at t_k and the law evaluated on it),
    and the final controller state.  Stops early if the state stops being
    finite (the last row then shows where).
    """
    n = int(round(stop_time / step))
    x = plant.initial_state(P0, R_YAW90, (0.0,) * 6)
    par = vehicle.as_tuple()
    law = LosPidLaw(params)
    table = disturbance.draw_waves(disturbance_params)
    drift = disturbance.CurrentDrift(disturbance_params)
    traj = trajectory.Trajectory(trajectory.TrajectoryParams())
    ref = traj(0.0)
    src = drift.current() + disturbance.waves(0.0, table)
    s = law.initial_state(0.0, ref)
    rows = []
    for k in range(n):
        t = k * step
        R = plant.rotation(x)
        out = law.evaluate(s, t, x[0], x[1], x[2], R, x[7], x[11], x[12], *ref)
        tau, diag, _ = out
        s = law.advance(s, out, step)
        if k % record_every == 0:
            rows.append((t, *x[0:3], *x[7:13], *tau, *diag))
        x = plant.advance(t, x, tau + src[3:9] + src[0:3], par, step, 1e-3)
        if not all(math.isfinite(c) for c in x) or abs(x[0]) > 1e6:
            rows.append((t + step, *x[0:3], *x[7:13], *tau, *diag))
            break
        ts = t + step
        drift.advance(step)
        src = drift.current() + disturbance.waves(ts, table)
        ref = traj(ts)
    return np.array(rows, dtype=[(c, "f8") for c in COLUMNS]), s


def steady(d: np.ndarray, name: str, t0: float) -> tuple[float, float]:
    """(RMS, peak of |.|) of column ``name`` from t0 on."""
    m = d["time"] >= t0
    a = d[name][m]
    return float(np.sqrt(np.mean(a * a))), float(np.max(np.abs(a)))


@pytest.fixture(scope="module")
def nominal_60s():
    return closed_loop(stop_time=60.0)


# =========================================================================== gains

def test_gains_equal_fossens_pole_placement_on_the_nominal_torpedo():
    g = LosPidParams().gains()
    # Fossen: Kp = m wn^2 - k, Kd = 2 zeta wn m - d, Ki = wn Kp / 10, with m = 80, d = 50, wn = 8, zeta = 1
    assert (g.Kp_r, g.Kd_r, g.Ki_r) == pytest.approx((80 * 64, 2 * 8 * 80 - 50, 0.8 * 80 * 64), rel=1e-15)
    assert (g.Kp_q, g.Kd_q, g.Ki_q) == pytest.approx((5120.0, 1230.0, 4096.0), rel=1e-15)
    # surge PI on the integrated speed error: Fossen's (Kp, Kd) with m = 215, d = 70, wn = 2
    assert (g.Ki_u, g.Kp_u) == pytest.approx((215 * 4, 2 * 2 * 215 - 70), rel=1e-15)
    # kinematic loop: unit mass, no damping, wn = 0.7
    assert (g.k_z, g.k_e) == pytest.approx((0.49, 1.4), rel=1e-15)
    assert pid_pole_placement(3.0, 1.0, 2.0, 0.5, 0.7) == pytest.approx((3 * 0.25 - 2, 2 * 0.7 * 0.5 * 3 - 1,
                                                                        0.05 * (3 * 0.25 - 2)))


def test_pole_placement_puts_the_nominal_decoupled_poles_where_asked():
    """Oracle: numpy roots of the closed-loop polynomials of the nominal
    decoupled models (the integral gain left out, as in Fossen's derivation)."""
    P = replace(LosPidParams(), wn_q=3.0, zeta_q=0.8, wn_r=5.0, zeta_r=0.6, wn_u=1.5, zeta_u=0.9)
    g = P.gains()
    for m, d, Kp, Kd, wn, zeta in ((P.m_q, -P.M_q, g.Kp_q, g.Kd_q, 3.0, 0.8),
                                   (P.m_r, -P.N_r, g.Kp_r, g.Kd_r, 5.0, 0.6),
                                   (P.m_u, -P.X_u, g.Ki_u, g.Kp_u, 1.5, 0.9),
                                   (1.0, 0.0, g.k_z, g.k_e, P.wn_p, P.zeta_p)):
        roots = np.roots([m, d + Kd, Kp])
        assert np.allclose(np.abs(roots), wn, rtol=1e-9)
        assert np.allclose(-roots.real / np.abs(roots), zeta, rtol=1e-6)


def _coupled_yaw_poles(U: float, P: LosPidParams, veh: VehicleParams = VehicleParams()) -> np.ndarray:
    """Closed-loop poles of the linear sway-yaw model at surge speed U with
    the yaw PID (states v, r, psi, int psi); Munk moment included."""
    g = P.gains()
    A = np.array([[veh.Y_v / veh.m_v, -veh.m_u * U / veh.m_v, 0, 0],
                  [(veh.m_u - veh.m_v) * U / veh.m_r, (veh.N_r - g.Kd_r) / veh.m_r, -g.Kp_r / veh.m_r,
                   -g.Ki_r / veh.m_r],
                  [0, 1, 0, 0], [0, 0, 1, 0]])
    return np.linalg.eigvals(A)


def _worst_damping(P: LosPidParams) -> float:
    veh = VehicleParams()
    worst = 1.0
    for U in np.linspace(0.0, P.u_max, 61):
        poles = sorted(_coupled_yaw_poles(U, P), key=lambda p: abs(p - veh.Y_v / veh.m_v))[1:]   # drop sway
        worst = min(worst, min(-p.real / abs(p) for p in poles))
    return worst


def test_attitude_bandwidth_is_the_smallest_that_damps_the_nominal_coupled_model():
    """The tuning rule of LosPidParams.wn_r: zeta >= 0.7 up to u_max on the
    nominal coupled model, and wn = 7 does not make it (nor does a
    'textbook' wn = 2, which is unstable at cruise speed)."""
    P = LosPidParams()
    assert _worst_damping(P) >= 0.7
    assert _worst_damping(replace(P, wn_r=7.0)) < 0.7
    assert max(_coupled_yaw_poles(4.32, replace(P, wn_r=2.0)).real) > 0.0


# =========================================================================== geometry

def _rot(axis: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _wrench_at(R: np.ndarray, e: np.ndarray, P: LosPidParams = LosPidParams()):
    """(tau, diag) for the vehicle at the origin with pose R, p_d = e, at rest, fresh state."""
    law = LosPidLaw(P)
    s = law.initial_state(0.0, e)
    tau, diag, _ = law.evaluate(s, 0.0, 0.0, 0.0, 0.0, tuple(R.ravel()), 0.0, 0.0, 0.0, *e)
    return tau, dict(zip(DIAG_NAMES, diag))


def test_attitude_errors_at_the_paper_start_are_the_euler_errors():
    tau, d = _wrench_at(np.array(R_YAW90).reshape(3, 3), np.array([15.0, 15.0, -5.0]))
    # heading +90 deg, target at azimuth 45 deg and 13.2 deg above the horizontal plane (z up)
    assert d["e_psi"] == pytest.approx(math.radians(45.0), abs=1e-12)
    assert d["e_theta"] == pytest.approx(-math.atan2(5.0, math.hypot(15.0, 15.0)), abs=1e-12)
    assert d["psi_d"] == pytest.approx(math.radians(45.0), abs=1e-12)
    assert d["theta_d"] == pytest.approx(math.atan2(5.0, math.hypot(15.0, 15.0)), abs=1e-12)
    assert tau[2] < 0 and tau[1] > 0      # turn right (psi 90 -> 45), pitch toward +z


@pytest.mark.parametrize("pitch_deg", [0.0, 30.0, 80.0, 89.9, -89.9])
@pytest.mark.parametrize("roll_deg", [0.0, 45.0, 90.0, 180.0, -120.0])
def test_the_commanded_torque_turns_n_toward_d_whatever_the_roll_and_pitch(roll_deg, pitch_deg):
    """Oracle: the geometry of n' = r o - q t.  The body torque (0, M, N),
    expressed inertially as M o + N t, must have a positive component along
    n x d (the axis that turns n toward d), also at pitch +-89.9 deg where
    ZYX heading is undefined; the errors stay finite."""
    R = _rot("z", 0.3) @ _rot("y", math.radians(pitch_deg)) @ _rot("x", math.radians(roll_deg))
    n, o, t = R[:, 0], R[:, 1], R[:, 2]
    P = replace(LosPidParams(), M_max=1e9, N_max=1e9)   # unsaturated: the direction is the law's own
    for target in (n + 0.1 * o, n - 0.05 * t + 0.05 * o, np.array([1.0, 0.5, 0.2]), -n + 0.3 * o):
        e = 20.0 * target / np.linalg.norm(target)
        tau, d = _wrench_at(R, e, P)
        assert all(math.isfinite(v) for v in (*tau, d["e_psi"], d["e_theta"]))
        # the direction actually commanded (after the elevation clip)
        dd = np.array([math.cos(d["theta_d"]) * math.cos(d["psi_d"]), math.cos(d["theta_d"]) * math.sin(d["psi_d"]),
                       -math.sin(d["theta_d"])])
        axis = np.cross(n, dd)
        if np.linalg.norm(axis) < 1e-9:
            continue
        torque = tau[1] * o + tau[2] * t
        assert np.dot(torque, axis) > 0.0, (roll_deg, pitch_deg, target)


def test_the_attitude_torque_does_not_depend_on_roll_for_small_errors():
    """Roll about n leaves the inertial torque M o + N t the same (to first
    order in the error): the errors are taken in body axes, not as Euler angles."""
    base = _rot("z", -0.7) @ _rot("y", math.radians(35.0))
    P = replace(LosPidParams(), M_max=1e9, N_max=1e9)
    target = base[:, 0] + 1e-4 * base[:, 1] - 2e-4 * base[:, 2]
    e = 30.0 * target / np.linalg.norm(target)
    torques = []
    for roll in np.radians([0.0, 30.0, 90.0, 150.0, -100.0]):
        R = base @ _rot("x", roll)
        tau, _ = _wrench_at(R, e, P)
        torques.append(tau[1] * R[:, 1] + tau[2] * R[:, 2])
    for tq in torques[1:]:
        assert np.allclose(tq, torques[0], rtol=1e-6, atol=1e-6 * np.linalg.norm(torques[0]))


# =========================================================================== estimator and anti-windup

def test_reference_velocity_estimate_follows_the_helix_derivative():
    """Oracle: the analytic derivative of the paper's helix.  A first-order
    filter of time constant T_f lags a reference of acceleration a by a T_f
    (0.197 m/s^2 x 0.1 s = 0.02 m/s here)."""
    P = LosPidParams()
    law = LosPidLaw(P)
    traj = trajectory.Trajectory(trajectory.TrajectoryParams())
    w, rad, ax = 0.02 * math.pi, 50.0, 0.15 * math.pi
    s = law.initial_state(0.0, traj(0.0))
    for k in range(3001):
        t = k * H
        out = law.evaluate(s, t, *P0, R_YAW90, 0.0, 0.0, 0.0, *traj(t))
        s = law.advance(s, out, H)
    d = dict(zip(DIAG_NAMES, out[1]))
    exact = np.array([rad * w * math.sin(w * t), ax, rad * w * math.cos(w * t)])
    est = np.array([d["vh_x"], d["vh_y"], d["vh_z"]])
    err = np.linalg.norm(est - exact)
    assert err < 1.1 * rad * w * w * P.T_f
    assert err > 0.5 * rad * w * w * P.T_f       # and it is the filter lag, not something else


def test_integrators_do_not_wind_up_while_saturated():
    """The vehicle held 45 deg off its target for 5 s: the yaw torque stays
    at its limit and its integral stays zero; the position integral is frozen
    while the speed command is saturated.  When the error changes sign the
    torque follows at once (a wound-up integral would hold it for seconds)."""
    P = LosPidParams()
    law = LosPidLaw(P)
    ref = (-50.0, 0.0, 5.0)
    s = law.initial_state(0.0, ref)
    for k in range(5000):
        out = law.evaluate(s, k * H, *P0, R_YAW90, 0.0, 0.0, 0.0, *ref)
        assert out[0][2] == -P.N_max
        s = law.advance(s, out, H)
    st = dict(zip(STATE_NAMES, s))
    assert st["I_psi"] == 0.0
    assert (st["z_x"], st["z_y"], st["z_z"]) == (0.0, 0.0, 0.0)     # u_d = u_max all along
    assert abs(law.g.Ki_u * st["I_u"]) <= P.X_max                     # clamped to its share of the limit
    mirrored = (-80.0, 0.0, 5.0)                                     # the target now 45 deg to the left
    s2 = law.advance(s, out, H)
    out = law.evaluate(s2, 5.001, *P0, R_YAW90, 0.0, 0.0, 0.0, *mirrored)
    assert out[0][2] == P.N_max


def test_conditional_integration_freezes_and_clamps():
    from auvppc.lospid import _integrate

    # output -(... + Ki I) = raw, limited to +-10
    assert _integrate(0.0, 1.0, 0.1, 0.0, 10.0, 2.0) == pytest.approx(0.1)      # linear range: I += h e
    assert _integrate(0.3, -1.0, 0.1, 12.0, 10.0, 2.0) == 0.3                  # above +lim, e < 0 pushes up
    assert _integrate(0.3, 1.0, 0.1, 12.0, 10.0, 2.0) == pytest.approx(0.4)    # e > 0 pulls it back down
    assert _integrate(0.3, 1.0, 0.1, -12.0, 10.0, 2.0) == 0.3                  # below -lim, e > 0 pushes down
    assert _integrate(4.99, 1.0, 0.1, 0.0, 10.0, 2.0) == 5.0                   # clamped: |Ki I| <= lim


# =========================================================================== state

def test_core_state_round_trip_is_bitwise_and_the_state_matters():
    """Save the state at 3 s, run to 4 s, restore, rerun: bitwise the same.
    The state matters: a fresh initial state at 3 s gives another wrench."""
    law = LosPidLaw(LosPidParams())
    traj = trajectory.Trajectory(trajectory.TrajectoryParams())
    pose = lambda t: (P0[0] + 4.0 * t, P0[1] + 3.0 * t, P0[2], R_YAW90, 4.0, 0.01, -0.02)  # noqa: E731

    def run(s, k0, k1):
        outs = []
        for k in range(k0, k1):
            x, y, z, R, u, q, r = pose(k * H)
            out = law.evaluate(s, k * H, x, y, z, R, u, q, r, *traj(k * H))
            s = law.advance(s, out, H)
            outs.append(out[0] + out[1])
        return s, outs

    s, _ = run(law.initial_state(0.0, traj(0.0)), 0, 3000)
    saved = s
    _, first = run(s, 3000, 4000)
    _, again = run(saved, 3000, 4000)
    assert first == again
    _, fresh = run(law.initial_state(3.0, traj(3.0)), 3000, 4000)
    assert fresh[0] != first[0]
    assert len(saved) == len(STATE_NAMES)


# =========================================================================== bad input

@pytest.mark.parametrize("change,message", [
    ({"wn_r": 0.0}, "wn_r = 0.0 must be > 0"),
    ({"zeta_q": -1.0}, "zeta_q = -1.0 must be > 0"),
    ({"m_u": -215.0}, "m_u = -215.0 must be > 0 (a nominal mass or inertia)"),
    ({"N_r": 50.0}, "N_r = 50.0 must be <= 0 (nominal linear damping)"),
    ({"T_f": float("nan")}, "T_f = nan is not a finite number"),
    ({"theta_max": 1.6}, "theta_max = 1.6 rad must be in (0, pi/2)"),
    ({"u_min": 3.0, "u_max": 2.0}, "u_min = 3.0 and u_max = 2.0 m/s must satisfy 0 <= u_min < u_max"),
    ({"wn_q": 0.1}, "pole placement gives Kd_q = -34 < 0 (the nominal damping alone is faster than the poles "
                    "asked for); raise wn_q or zeta_q (2 zeta_q wn_q m_q must exceed -M_q)"),
    ({"X_max": 0.0}, "X_max = 0.0 must be > 0"),
])
def test_bad_parameters_are_reported_with_what_and_how_to_fix(change, message):
    P = replace(LosPidParams(), **change)
    assert any(message in p for p in P.problems()), P.problems()
    with pytest.raises(ValueError, match="LosPidLaw: "):
        LosPidLaw(P)


def test_an_initial_rotation_that_is_not_a_rotation_is_reported():
    assert closed_loop_problems(LosPidParams(), R_YAW90) == []
    reflection = (0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)   # the paper's R(0), det -1
    assert closed_loop_problems(LosPidParams(), reflection) == [
        "initial pose.R11..pose.R33 has determinant -1 (a reflection, not a rotation); use a proper rotation"]
    (msg,) = closed_loop_problems(LosPidParams(), (0.0,) * 9)
    assert msg.startswith("initial pose.R11..pose.R33 is not orthonormal (largest deviation of R^T R from I: 1")
    assert msg.endswith("connect the plant's rotation matrix")


# =========================================================================== closed loop

def test_tracks_the_paper_helix_within_ten_centimetres(nominal_60s):
    """60 s of the paper scenario on the nominal vehicle: after the 20 s
    approach from e_d(0) = 21.8 m, e_d stays below 0.1 m (measured: 0.056 m
    RMS on [40, 60] s); the wrench is finite and within its limits; and the
    integral correction has learnt the current (it cancels (0, -2.5, 0) up
    to the sideslip of the turning vehicle, which it also cancels)."""
    d, s = nominal_60s
    P = LosPidParams()
    assert d["time"][-1] == pytest.approx(60.0 - 10 * H)
    assert d["e_d"][0] == pytest.approx(math.sqrt(15 ** 2 + 15 ** 2 + 5 ** 2))
    rms, peak = steady(d, "e_d", 40.0)
    assert peak < 0.1 and rms < 0.08
    assert np.all(np.abs(d["X"]) <= P.X_max) and np.all(np.abs(d["N"]) <= P.N_max)
    late = d["time"] >= 40.0
    assert np.max(np.abs(d["X"][late])) < 0.5 * P.X_max              # no saturation at steady state
    # p' = u n + v o + w t + current and v_c = vh + k_e e + vi with u n ~ v_c: the integral cancels the
    # current and the sideslip velocity v o + w t, up to k_e e_d and the filter lag
    vi = np.array([d["vi_x"][-1], d["vi_y"][-1], d["vi_z"][-1]])
    sideslip = math.hypot(d["v"][-1], d["w"][-1])
    assert abs(np.linalg.norm(vi + np.array(CURRENT)) - sideslip) < P.gains().k_e * peak + 0.05
    assert vi[1] == pytest.approx(-CURRENT[1], abs=0.1)
    assert np.all(d["u_d"][late] == pytest.approx(4.32, abs=0.1))      # |v_d - current| = 4.32 m/s


def test_tracks_a_perturbed_slender_plant_with_the_same_gains():
    """All masses and dampings x0.5 (m_v, m_w >= m_u still): the gains tuned
    on the nominal vehicle still track (measured 0.057 m RMS on [40, 60] s).
    Not every slender plant is tracked: docs/baseline.md lists those lost."""
    veh = VehicleParams(**{n: 0.5 * getattr(VehicleParams(), n) for n in MASS_NAMES + DAMPING_NAMES})
    d, _ = closed_loop(vehicle=veh, stop_time=60.0)
    rms, peak = steady(d, "e_d", 40.0)
    assert d["time"][-1] == pytest.approx(60.0 - 10 * H)
    assert rms < 0.08 and peak < 0.1


# =========================================================================== the slave class, no build

def _slave(name="los", **params):
    from LosPidController import LosPidController

    s = LosPidController(instance_name=name, resources=str(_ROOT / "fmu_sources" / "auvppc_models"))
    s.setup_experiment(0.0, 10.0)
    s.enter_initialization_mode()
    vr = {v.name: i for i, v in enumerate(s.VARIABLES)}
    for k, val in params.items():
        s.set_real([vr[k]], [float(val)])
    return s, vr


def _inputs(t: float) -> dict:
    traj = trajectory.Trajectory(trajectory.TrajectoryParams())
    d = {f"pose.{c}": P0[i] + 2.0 * t * (i == 0) for i, c in enumerate("xyz")}
    d.update({f"pose.R{i}{j}": R_YAW90[3 * (i - 1) + (j - 1)] for i in (1, 2, 3) for j in (1, 2, 3)})
    d.update({"nu.u": 2.0 * t, "nu.q": 0.01, "nu.r": -0.02})
    d.update({f"ref.{c}": v for c, v in zip("xyz", traj(t))})
    return d


def test_the_interface_is_ppc_controllers_so_a_swap_touches_no_connection():
    from LosPidController import LosPidController
    from PpcController import PpcController

    def table(cls, pred):
        return [(v.name, v.kind, v.causality, v.unit) for v in cls.VARIABLES if pred(v)]

    is_input = lambda v: v.causality == "input"  # noqa: E731
    is_tau = lambda v: v.name.startswith("tau.")  # noqa: E731
    assert table(LosPidController, is_input) == table(PpcController, is_input)
    assert table(LosPidController, is_tau) == table(PpcController, is_tau)
    for v in LosPidController.VARIABLES:
        assert v.description
        assert (v.unit is not None) == (v.kind == "Real"), v.name


def test_the_slave_class_computes_the_core_law_and_its_state_round_trips():
    s, vr = _slave()
    ins = _inputs(0.0)
    s.set_real([vr[k] for k in ins], list(ins.values()))
    s.exit_initialization_mode()
    names = ["tau.X", "tau.M", "tau.N", "err.e_d", "err.psi", "err.theta", "cmd.u_d", "est.vx", "guid.int_y"]
    law = LosPidLaw(LosPidParams())
    core = law.initial_state(0.0, [ins[f"ref.{c}"] for c in "xyz"])
    rows, expected = [], []
    for k in range(200):
        t = k * 0.01
        ins = _inputs(t)
        s.set_real([vr[k_] for k_ in ins], list(ins.values()))
        assert s.do_step(t, 0.01)
        rows.append(s.get_real([vr[n] for n in names]))
        v = [ins[n] for n in ("pose.x", "pose.y", "pose.z")]
        R = [ins[f"pose.R{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)]
        out = law.evaluate(core, t, *v, R, ins["nu.u"], ins["nu.q"], ins["nu.r"],
                           ins["ref.x"], ins["ref.y"], ins["ref.z"])
        core = law.advance(core, out, 0.01)
        dg = dict(zip(DIAG_NAMES, out[1]))
        expected.append([*out[0], dg["e_d"], dg["e_psi"], dg["e_theta"], dg["u_d"], dg["vh_x"], dg["vi_y"]])
        if k == 99:
            saved = s._get_fmu_state()
    assert rows == expected
    s._set_fmu_state(saved)
    again = []
    for k in range(100, 200):
        t = k * 0.01
        ins = _inputs(t)
        s.set_real([vr[k_] for k_ in ins], list(ins.values()))
        assert s.do_step(t, 0.01)
        again.append(s.get_real([vr[n] for n in names]))
    assert again == rows[100:]


def test_the_slave_refuses_bad_parameters_and_inputs_with_messages():
    s, vr = _slave(wn_r=-1.0)
    s.exit_initialization_mode()          # never raises (the template's status policy): logs the error
    assert "LosPidController 'los': cannot initialize: wn_r = -1.0 must be > 0" in s.log_queue[-1].msg
    assert s.do_step(0.0, 0.01) is False  # and the next doStep is refused
    s, vr = _slave()
    s.set_real([vr["pose.R11"]], [2.0])
    s.exit_initialization_mode()
    assert "is not orthonormal" in s.log_queue[-1].msg
    s, vr = _slave()
    s.exit_initialization_mode()                      # the default inputs are admissible (unlike PPC's)
    assert s.do_step(0.0, 0.01)
    s.set_real([vr["nu.q"]], [float("nan")])
    assert not s.do_step(0.01, 0.01)
    s.set_real([vr["nu.q"]], [0.0])
    held = s.get_real([vr["tau.X"], vr["tau.M"], vr["tau.N"]])
    state = s._get_fmu_state()["hidden"]
    s.set_real([vr["pose.x"], vr["ref.x"]], [1e308, -1e308])       # finite, but e = p_d - p overflows
    assert s.get_real([vr["tau.X"], vr["tau.M"], vr["tau.N"]]) == held   # the refresh keeps finite outputs
    assert not s.do_step(0.01, 0.01)                                     # fmi2Discard
    assert s.get_real([vr["tau.X"], vr["tau.M"], vr["tau.N"]]) == held
    assert s._get_fmu_state()["hidden"] == state                         # and the state is unchanged
    s.set_real([vr["pose.x"], vr["ref.x"]], [0.0, 0.0])
    assert s.do_step(0.01, 0.01)                                         # the instance goes on


# =========================================================================== the built FMU

def test_the_built_fmu_validates_and_runs_in_fmpy_like_the_slave_class(tmp_path):
    import fmi_harness
    from cosim.build import build_one

    report = build_one("LosPidController", tmp_path)   # validates with fmpy, raises if not valid
    model = fmi_harness.Model(report.path, tmp_path / "unzipped")
    assert model.identifier == "LosPidController"
    assert [n for n in model.outputs if n.startswith("tau.")] == ["tau.X", "tau.M", "tau.N"]
    names = model.outputs
    with fmi_harness.Instance(model) as inst:
        assert inst.init({}, _inputs(0.0), start=0.0, stop=1.0) == fmi_harness.OK, inst.errors
        got = fmi_harness.run(inst, [k * 0.01 for k in range(101)], names, _inputs)
    s, vr = _slave()
    ins = _inputs(0.0)
    s.set_real([vr[k] for k in ins], list(ins.values()))
    s.exit_initialization_mode()
    rows = [[float(x) for x in _get_all(s, vr, names)]]
    for k in range(100):
        t0, t1 = k * 0.01, (k + 1) * 0.01           # the harness steps by t1 - t0, as here
        ins = _inputs(t0)
        s.set_real([vr[k_] for k_ in ins], list(ins.values()))
        assert s.do_step(t0, t1 - t0)
        rows.append([float(x) for x in _get_all(s, vr, names)])
    assert np.isfinite(got).all()
    assert np.array_equal(got, np.array(rows))


def _get_all(s, vr, names):
    out = []
    for n in names:
        kind = s.VARIABLES[vr[n]].kind
        get = {"Real": s.get_real, "Boolean": s.get_boolean, "Integer": s.get_integer}[kind]
        out.append(get([vr[n]])[0])
    return out


# =========================================================================== the study (not a test)

def _ppc_run(veh: VehicleParams, stop: float):
    from cosim.oracles.monolithic import run_monolithic

    pp = {n: getattr(veh, n) for n in MASS_NAMES + DAMPING_NAMES}
    return run_monolithic(plant_params=pp, stop_time=stop, record_every=10)


def _summary(d, t0):
    out = {}
    for k in ("e_d", "e_o", "e_t"):
        out[k] = steady(d, k, t0)
    out["tau"] = tuple(float(np.max(np.abs(d[k]))) for k in "XMN")
    out["tau_ss"] = tuple(float(np.max(np.abs(d[k][d["time"] >= t0]))) for k in "XMN")
    out["int_tau"] = tuple(float(np.sum(np.abs(d[k])) * 10 * H) for k in "XMN")
    return out


def _perturbed_plants(n_random: int = 16, seed: int = 2024):
    """One at a time x0.5 and x2, the four group corners, and random
    log-uniform draws in [0.5, 2]; slender class only (m_v, m_w >= m_u)."""
    nom = VehicleParams()
    names = MASS_NAMES + DAMPING_NAMES
    cases = []
    for n, f in itertools.product(names, (0.5, 2.0)):
        cases.append((f"{n} x{f:g}", {n: f}))
    for fm, fd in itertools.product((0.5, 2.0), (0.5, 2.0)):
        cases.append((f"masses x{fm:g}, dampings x{fd:g}", {**{n: fm for n in MASS_NAMES},
                                                             **{n: fd for n in DAMPING_NAMES}}))
    rng = random.Random(seed)
    k = 0
    while k < n_random:
        f = {n: 2.0 ** rng.uniform(-1.0, 1.0) for n in names}
        if f["m_v"] * nom.m_v >= f["m_u"] * nom.m_u and f["m_w"] * nom.m_w >= f["m_u"] * nom.m_u:
            cases.append((f"random #{k + 1}", f))
            k += 1
    out = []
    for label, f in cases:
        veh = VehicleParams(**{n: getattr(nom, n) * f.get(n, 1.0) for n in names})
        if veh.m_v >= veh.m_u and veh.m_w >= veh.m_u:
            out.append((label, veh))
    return out


def study(stop: float = 200.0, perturbed_stop: float = 60.0) -> None:  # pragma: no cover - a script
    t0 = 105.9   # the README's steady-state window for PPC (funnels within 1 % of rho_inf)
    tic = time.perf_counter()
    d, _ = closed_loop(stop_time=stop)
    los = _summary(d, t0)
    wall_los = time.perf_counter() - tic
    ppc = _ppc_run(VehicleParams(), stop)
    pd = ppc.data
    ppc_s = _summary(pd, t0)
    print(f"## nominal, {stop:g} s, steady state from t = {t0} s (wall: LOS/PID {wall_los:.1f} s, "
          f"PPC {ppc.wall_time:.1f} s; PPC funnel exits: {ppc.violations})")
    print("| | e_d RMS / peak [m] | e_o RMS / peak | e_t RMS / peak | peak X, M, N | steady-state peak X, M, N "
          "| int |X|, |M|, |N| dt |")
    print("|---|---|---|---|---|---|---|")
    for name, m in (("LOS/PID", los), ("PPC", ppc_s)):
        print(f"| {name} | {m['e_d'][0]:.4f} / {m['e_d'][1]:.4f} | {m['e_o'][0]:.3g} / {m['e_o'][1]:.3g} | "
              f"{m['e_t'][0]:.3g} / {m['e_t'][1]:.3g} | {m['tau'][0]:.0f}, {m['tau'][1]:.0f}, {m['tau'][2]:.0f} | "
              f"{m['tau_ss'][0]:.0f}, {m['tau_ss'][1]:.0f}, {m['tau_ss'][2]:.0f} | "
              f"{m['int_tau'][0]:.0f}, {m['int_tau'][1]:.0f}, {m['int_tau'][2]:.0f} |")
    for tt in (5.0, 10.0, 20.0, 30.0, 60.0):
        i = int(np.searchsorted(d["time"], tt))
        j = int(np.searchsorted(pd["time"], tt))
        print(f"  e_d({tt:g} s): LOS/PID {d['e_d'][i]:.4f} m, PPC {pd['e_d'][j]:.4f} m")
    print(f"\n## perturbed slender plants, {perturbed_stop:g} s, e_d on [{perturbed_stop - 20:g}, "
          f"{perturbed_stop:g}] s")
    print("| plant | max(m_u/m_v, m_u/m_w) | LOS/PID e_d RMS / peak [m] | PPC e_d RMS / peak [m] | PPC funnel exits |")
    print("|---|---|---|---|---|")
    worst_los = worst_ppc = 0.0
    for label, veh in _perturbed_plants():
        dl, _ = closed_loop(vehicle=veh, stop_time=perturbed_stop)
        ok_l = dl["time"][-1] >= perturbed_stop - 0.02 and np.isfinite(dl["e_d"]).all()
        rl = steady(dl, "e_d", perturbed_stop - 20.0) if ok_l else (math.inf, math.inf)
        try:
            pr = _ppc_run(veh, perturbed_stop)
            rp = steady(pr.data, "e_d", perturbed_stop - 20.0)
            exits = pr.violations
        except Exception as exc:   # noqa: BLE001 - a study reports every outcome
            rp, exits = (math.nan, math.nan), f"error: {exc}"
        worst_los, worst_ppc = max(worst_los, rl[1]), max(worst_ppc, rp[1])
        print(f"| {label} | {max(veh.m_u / veh.m_v, veh.m_u / veh.m_w):.2f} | {rl[0]:.4f} / {rl[1]:.4f} | {rp[0]:.4f} / {rp[1]:.4f} "
              f"| {exits} |")
    print(f"worst peak e_d: LOS/PID {worst_los:.4f} m, PPC {worst_ppc:.4f} m; "
          f"total wall {time.perf_counter() - tic:.0f} s")


if __name__ == "__main__":  # pragma: no cover
    study()
