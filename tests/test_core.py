"""Tests of the pure core :mod:`auvppc` against independent oracles.

Oracles written here, separately from the code under test:

- the plant right-hand side as a numpy matrix formulation
  ``M nu' = [(M_v v) x w ; (M_v v) x v + (J w) x w] + D nu + tau + d``,
  ``p' = R v + delta_v`` with R from scipy's rotation, and ``R' = R S(w)``
  compared with dR/dt obtained from the quaternion derivative through the
  quadratic map q -> R(q) written out here;
- analytic surge solutions; a numpy version of the PPC law (11)-(18);
  ``T(x) = 2 artanh(x)``; the disturbance draw contract re-implemented with
  its own ``random.Random``; the paper's helix formula.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from auvppc import disturbance as dist
from auvppc import funnel, plant, so3
from auvppc.control import CHANNELS, PpcLaw, PpcParams, admissibility_problems, errors
from auvppc.trajectory import HELIX, LINE, Trajectory, TrajectoryParams
from auvppc.vehicle import REMUS100, TORPEDO_215, VehicleParams

R_YAW90 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
PAPER_P0 = (-65.0, -15.0, 5.0)
PAPER_REF0 = (-50.0, 0.0, 0.0)


# =========================================================================== oracles

def skew(w):
    """S(w) of eq. (4): S(w) a = w x a."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quat_quadratic(a, b):
    """Symmetric bilinear form B with R(q) = B(q, q) for a unit quaternion
    (scalar first): R = (q0^2 - |qv|^2) I + 2 qv qv^T + 2 q0 S(qv)."""
    a0, av = a[0], np.asarray(a[1:])
    b0, bv = b[0], np.asarray(b[1:])
    return ((a0 * b0 - av @ bv) * np.eye(3) + np.outer(av, bv) + np.outer(bv, av)
            + a0 * skew(bv) + b0 * skew(av))


def rot_of_quat(q):
    """R from scipy (scalar-last convention there), an independent library."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def oracle_rhs(x, U, par):
    """(p', R', nu') of eqs. (3)-(10) in matrix form."""
    x = np.asarray(x, dtype=float)
    q, nu = x[3:7], x[7:13]
    v, w = nu[:3], nu[3:]
    m = np.asarray(par[:6])
    D = np.diag(par[6:])
    tau = np.array([U[0], 0.0, 0.0, 0.0, U[1], U[2]])
    d = np.asarray(U[3:9])
    cur = np.asarray(U[9:12])
    R = rot_of_quat(q)
    Mv, J = m[:3] * v, m[3:] * w
    coriolis = np.concatenate([np.cross(Mv, w), np.cross(Mv, v) + np.cross(J, w)])
    nudot = np.linalg.solve(np.diag(m), coriolis + D @ nu + tau + d)
    return R @ v + cur, R @ skew(w), nudot


def random_case(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x = np.concatenate([rng.uniform(-100, 100, 3), q, rng.uniform(-2, 2, 6)])
    U = np.concatenate([rng.uniform(-500, 500, 3), rng.uniform(-5, 5, 6), rng.uniform(-3, 3, 3)])
    par = np.concatenate([rng.uniform(10, 300, 6), rng.uniform(-200, -1, 6)])
    return x, U, par


# =========================================================================== plant

def test_quaternion_to_rotation_matches_scipy():
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = np.array(so3.quat_to_rot(*q)).reshape(3, 3)
        assert_allclose(R, rot_of_quat(q), rtol=0, atol=1e-14)
        assert_allclose(quat_quadratic(q, q), R, rtol=0, atol=1e-14)
        back = so3.rot_to_quat(R.ravel())
        assert_allclose(np.array(so3.quat_to_rot(*back)).reshape(3, 3), R, rtol=0, atol=1e-14)


def test_rhs_matches_matrix_formulation():
    rng = np.random.default_rng(2026)
    for _ in range(500):
        x, U, par = random_case(rng)
        xd = np.array(plant.rhs(0.0, tuple(x), tuple(U), tuple(par)))
        pdot, Rdot, nudot = oracle_rhs(x, U, par)
        scale_p = 1.0 + np.abs(pdot).max()
        assert_allclose(xd[:3], pdot, rtol=0, atol=1e-12 * scale_p)
        assert_allclose(xd[7:], nudot, rtol=0, atol=1e-12 * (1.0 + np.abs(nudot).max()))
        # R' from the quaternion derivative: dR/dt = 2 B(q, q') must equal R S(w)
        q, qdot = x[3:7], xd[3:7]
        assert_allclose(2.0 * quat_quadratic(q, qdot), Rdot, rtol=0, atol=1e-12)
        assert abs(q @ qdot) < 1e-14          # the unit sphere is invariant
        # the surge axis moves as n' = r o - q t (docs/facts.md §1)
        R = rot_of_quat(q)
        assert_allclose(Rdot[:, 0], x[12] * R[:, 1] - x[11] * R[:, 2], rtol=0, atol=1e-12)


def test_rhs_is_pure():
    rng = np.random.default_rng(3)
    x, U, par = (list(a) for a in random_case(rng))
    copies = (list(x), list(U), list(par))
    first = plant.rhs(0.0, x, U, par)
    assert (x, U, par) == copies
    assert plant.rhs(5.0, x, U, par) == first      # time-invariant


@pytest.mark.parametrize("veh", [TORPEDO_215, REMUS100], ids=["torpedo215", "remus100"])
def test_surge_transient_and_steady_state_under_constant_thrust(veh):
    """m_u u' = X_u u + X from rest: u = u_ss (1 - exp(-t/T)), u_ss = -X/X_u,
    T = m_u/|X_u|; x = u_ss (t - T (1 - exp(-t/T))) with R0 = I."""
    X = 100.0
    par = veh.as_tuple()
    U = (X,) + (0.0,) * 11
    u_ss, T = -X / veh.X_u, veh.m_u / -veh.X_u
    x = plant.initial_state((0.0, 0.0, 0.0), (1, 0, 0, 0, 1, 0, 0, 0, 1), (0.0,) * 6)
    h = 0.01
    for k in range(1, 1001):                 # 10 s
        x = plant.advance((k - 1) * h, x, U, par, h, h)
        if k % 100 == 0:
            t = k * h
            assert x[7] == pytest.approx(u_ss * (1 - math.exp(-t / T)), rel=1e-9)
            assert x[0] == pytest.approx(u_ss * (t - T * (1 - math.exp(-t / T))), rel=1e-9)
    assert x[8:13] == (0.0,) * 5 and x[1:3] == (0.0, 0.0)   # nothing else is excited
    # long run: the steady state itself
    x = plant.advance(10.0, x, U, par, 30.0 * T, 0.01)
    assert x[7] == pytest.approx(u_ss, rel=1e-9)


def test_rotation_stays_in_so3_over_10000_s():
    """Tumbling under constant roll, pitch and yaw torques for 10,000 s
    (h = h_int = 0.05 s, 200,000 RK4 steps): R stays orthonormal with det +1."""
    par = TORPEDO_215.as_tuple()
    U = (20.0, 15.0, -12.0, 0.0, 5.0, 0.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # X, M, N, waves K = 8
    x = plant.initial_state((0.0, 0.0, 0.0), R_YAW90, (0.0,) * 6)
    h, n = 0.05, 200_000
    worst = 0.0
    turned = 0.0
    for k in range(n):
        x = plant.rk4_step(k * h, x, U, par, h)
        if k % 1000 == 0:
            R = plant.rotation(x)
            worst = max(worst, so3.orthonormality_error(R))
            turned += h * 1000 * math.sqrt(x[10] ** 2 + x[11] ** 2 + x[12] ** 2)
    R = plant.rotation(x)
    err = so3.orthonormality_error(R)
    print(f"\nSO(3) after {n * h:g} s: max |R^T R - I| = {err:.2e} (worst sampled {worst:.2e}), "
          f"det = {so3.det3(R):.15f}, about {turned:.0f} rad turned")
    assert err <= 1e-9 and worst <= 1e-9
    assert abs(so3.det3(R) - 1.0) <= 1e-9
    assert turned > 1000.0                  # it really tumbled
    assert all(math.isfinite(c) for c in x)


def test_rotation_problem_rejects_the_papers_R0():
    msg = so3.rotation_problem((0, 1, 0, 1, 0, 0, 0, 0, 1), 1e-6, "R0")
    assert msg is not None and "determinant -1" in msg and "not +1" in msg
    assert "[[0,-1,0],[1,0,0],[0,0,1]]" in msg
    assert so3.rotation_problem(R_YAW90) is None
    assert so3.rotation_problem((0, 1, 0, 1, 0, 0, 0, 0, -1)) is None
    bad = so3.rotation_problem((1, 0, 0, 0, 1, 0, 0, 0, 1 + 2e-6))
    assert bad is not None and "not orthonormal" in bad and "> 1e-06" in bad
    assert so3.rotation_problem((1, 0, 0, 0, 1, 0, 0, 0, 1 + 4e-7)) is None   # error 8e-7 <= 1e-6


def test_vehicle_parameter_problems():
    assert VehicleParams().problems() == [] and REMUS100.problems() == []
    p = VehicleParams(m_q=0.0, N_r=0.0, K_p=3.0, m_v=float("nan")).problems()
    assert any("m_q = 0.0 must be > 0" in s for s in p)
    assert any("N_r = 0.0 must be < 0" in s for s in p)
    assert any("K_p = 3.0 must be < 0" in s for s in p)
    assert any("m_v = nan is not a finite number" in s for s in p)
    assert len(p) == 4


# =========================================================================== turning direction

def _closed_loop(target, t_end=0.3, h=0.001, params=PpcParams()):
    """The core law and plant in a Gauss-Seidel loop from rest at the origin, R = I."""
    law = PpcLaw(params)
    par = TORPEDO_215.as_tuple()
    x = plant.initial_state((0.0, 0.0, 0.0), (1, 0, 0, 0, 1, 0, 0, 0, 1), (0.0,) * 6)
    first = None
    for k in range(int(round(t_end / h))):
        R = plant.rotation(x)
        out = law.evaluate(k * h, x[0], x[1], x[2], R, x[7], x[11], x[12], *target)
        first = first or out
        x = plant.advance(k * h, x, out[0] + (0.0,) * 9, par, h, h)
    R = plant.rotation(x)
    return first, errors(x[0], x[1], x[2], R, *target), errors(0, 0, 0, (1, 0, 0, 0, 1, 0, 0, 0, 1), *target)


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_target_to_the_side_turns_the_surge_axis_toward_it(side):
    """e_o > 0 (target on the +o side) gives r_d > 0 and N > 0, and n turns toward e."""
    (tau, err, cmd, *_), after, before = _closed_loop((20.0, 6.0 * side, 0.0))
    e_o = err[1]
    assert math.copysign(1.0, e_o) == side
    assert math.copysign(1.0, cmd[2]) == side          # r_d = +k_o T(e_o/rho_o)
    assert math.copysign(1.0, tau[2]) == side          # N = -k_r T((r - r_d)/rho_r) with r = 0
    assert abs(after[1]) < abs(before[1])              # |e_o| decreased
    assert after[3] > before[3]                        # cos theta_n increased: n turned toward e


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_target_along_t_turns_the_surge_axis_toward_it(side):
    """e_t > 0 (target on the +t side) gives q_d < 0 and M < 0; n' = -q t then
    moves n toward +t.  Eq. (19) of the paper has the opposite sign (erratum)."""
    (tau, err, cmd, *_), after, before = _closed_loop((20.0, 0.0, 6.0 * side))
    assert math.copysign(1.0, err[2]) == side
    assert math.copysign(1.0, cmd[1]) == -side         # q_d = -k_t T(e_t/rho_t)
    assert math.copysign(1.0, tau[1]) == -side
    assert abs(after[2]) < abs(before[2])
    assert after[3] > before[3]


# =========================================================================== funnel algebra

def test_T_is_twice_artanh_and_odd():
    xs = np.linspace(-0.999, 0.999, 2001)
    got = np.array([funnel.T(x) for x in xs])
    assert_allclose(got, 2.0 * np.arctanh(xs), rtol=1e-13, atol=1e-15)
    assert funnel.T(0.0) == 0.0
    assert all(funnel.T(-x) == -funnel.T(x) for x in (0.1, 0.5, 0.9))


@pytest.mark.parametrize("x", [1.0, -1.0, 1.5, -2.0])
def test_T_outside_the_funnel_raises_value_error(x):
    with pytest.raises(ValueError):
        funnel.T(x)


def test_xi_d_maps_the_band_onto_minus_one_one():
    rho_d, low = 12.0, 0.05
    assert funnel.xi_d(low, rho_d, low) == pytest.approx(-1.0, abs=1e-15)
    assert funnel.xi_d(rho_d, rho_d, low) == pytest.approx(1.0, abs=1e-15)
    assert funnel.xi_d(0.5 * (rho_d + low), rho_d, low) == pytest.approx(0.0, abs=1e-15)
    e = np.linspace(low, rho_d, 7)
    assert_allclose([funnel.xi_d(v, rho_d, low) for v in e], np.linspace(-1, 1, 7), atol=1e-14)


def test_saturation_and_performance_function():
    s = funnel.XI_SAT
    assert 0.99 < s < 1.0
    assert funnel.saturate(1.7) == s and funnel.saturate(-3.0) == -s and funnel.saturate(0.3) == 0.3
    assert abs(funnel.T(s)) == pytest.approx(math.log((2 - 1e-3) / 1e-3))
    f = funnel.PerformanceFunction(40.0, 0.1, 0.1)
    assert f(0.0) == 40.0 and f(1e4) == pytest.approx(0.1, abs=1e-15)
    assert f(10.0) == pytest.approx(39.9 * math.exp(-1.0) + 0.1)
    assert f.bounds() == (0.1, 40.0)
    assert funnel.PerformanceFunction(0.2, 0.9, 1.0).bounds() == (0.2, 0.9)


def oracle_law(P: PpcParams, t, p, R, uqr, ref):
    """Eqs. (11)-(18) in numpy, with saturation at XI_SAT for |xi| >= 1."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    e = np.asarray(ref, float) - np.asarray(p, float)
    e_d = np.linalg.norm(e)
    e_o, e_t = e @ R[:, 1] / e_d, e @ R[:, 2] / e_d
    rho = {c: (getattr(P, f"rho_{c}_0") - getattr(P, f"rho_{c}_inf")) * math.exp(-getattr(P, f"l_{c}") * t)
           + getattr(P, f"rho_{c}_inf") for c in CHANNELS}
    sat = lambda x: float(np.clip(x, -funnel.XI_SAT, funnel.XI_SAT)) if abs(x) >= 1 else x   # noqa: E731
    T = lambda x: 2.0 * math.atanh(sat(x))                                                   # noqa: E731
    xi = {"d": (e_d - (rho["d"] + P.rho_low) / 2) / ((rho["d"] - P.rho_low) / 2),
          "o": e_o / rho["o"], "t": e_t / rho["t"]}
    u_d, q_d, r_d = P.k_d * T(xi["d"]), -P.k_t * T(xi["t"]), P.k_o * T(xi["o"])
    xi.update(u=(uqr[0] - u_d) / rho["u"], q=(uqr[1] - q_d) / rho["q"], r=(uqr[2] - r_d) / rho["r"])
    tau = (-P.k_u * T(xi["u"]), -P.k_q * T(xi["q"]), -P.k_r * T(xi["r"]))
    return tau, (e_d, e_o, e_t), (u_d, q_d, r_d), tuple(xi[c] for c in CHANNELS), tuple(rho[c] for c in CHANNELS)


def test_law_matches_numpy_oracle_inside_and_outside_the_funnels():
    rng = np.random.default_rng(11)
    P = PpcParams()
    law = PpcLaw(P)
    n_out = 0
    for _ in range(300):
        q = rng.normal(size=4)
        R = np.array(so3.quat_to_rot(*(q / np.linalg.norm(q))))
        p = rng.uniform(-30, 30, 3)
        ref = p + rng.uniform(-20, 20, 3)
        uqr = rng.uniform(-2, 2, 3)
        t = rng.uniform(0, 5)
        tau, err, cmd, xi, rho, violated = law.evaluate(t, *p, tuple(R), *uqr, *ref)
        o_tau, o_err, o_cmd, o_xi, o_rho = oracle_law(P, t, p, R, uqr, ref)
        assert_allclose(err, o_err, rtol=1e-12, atol=1e-12)
        assert_allclose(rho, o_rho, rtol=1e-13)
        assert_allclose(xi, o_xi, rtol=1e-9, atol=1e-9)
        assert_allclose(cmd, o_cmd, rtol=1e-9, atol=1e-9)
        assert_allclose(tau, o_tau, rtol=1e-9, atol=1e-7)
        assert set(violated) == {c for c, x in zip(CHANNELS, o_xi) if abs(x) >= 1}
        n_out += bool(violated)
        for c in violated:       # a saturated channel gives exactly |T(XI_SAT)| times its gain
            i = CHANNELS.index(c)
            if c in "uqr":
                k = getattr(P, f"k_{c}")
                assert abs(tau["uqr".index(c)]) == pytest.approx(k * funnel.T(funnel.XI_SAT), rel=1e-12)
            assert abs(o_xi[i]) >= 1
    assert 20 < n_out < 300          # both regimes were exercised


# =========================================================================== Sec. IV-A

def _problems(pos=PAPER_P0, R=R_YAW90, uqr=(0.0, 0.0, 0.0), ref=PAPER_REF0, **params):
    return admissibility_problems(PpcParams(**params), pos, R, uqr, ref)


def _paper_geometry():
    e = np.array(PAPER_REF0) - np.array(PAPER_P0)
    R = np.array(R_YAW90).reshape(3, 3)
    e_d = np.linalg.norm(e)
    return e_d, e @ R[:, 1] / e_d, e @ R[:, 2] / e_d


def test_defaults_are_admissible_for_the_papers_start():
    assert _problems() == []


def test_paper_literal_sec_v_values_fail_condition_b():
    e_d, e_o, e_t = _paper_geometry()
    assert (round(e_d, 2), round(abs(e_o), 3), round(abs(e_t), 3)) == (21.79, 0.688, 0.229)
    p = _problems(rho_o_0=0.45, rho_r_0=2.0)
    assert p == ["condition b of Sec. IV-A fails: rho_o_0 must exceed |e_o(0)| = 0.688 (it is 0.45)"]


def test_rho_o_corrected_but_rho_r_paper_fails_dynamic_condition_c():
    _, e_o, _ = _paper_geometry()
    r_d = 1.0 * 2.0 * math.atanh(e_o / 0.8)          # k_o T(e_o / rho_o)
    assert round(abs(r_d), 3) == 2.589
    p = _problems(rho_o_0=0.8, rho_r_0=2.0)
    assert len(p) == 1
    assert "condition c of the dynamic controller" in p[0]
    assert "rho_r_0 must exceed |r(0) - r_d(0)| = 2.589 rad/s" in p[0] and "(it is 2)" in p[0]


def _interior_peak():
    """rho_o rising fast while rho_t falls slowly: the sum peaks inside."""
    kw = dict(rho_o_0=0.1, rho_o_inf=0.8, l_o=10.0, rho_t_0=0.8, rho_t_inf=0.1, l_t=0.1)
    t = np.linspace(0, 50, 500_001)
    ro = (0.1 - 0.8) * np.exp(-10 * t) + 0.8
    rt = (0.8 - 0.1) * np.exp(-0.1 * t) + 0.1
    return kw, float(np.max(ro ** 2 + rt ** 2))


# condition -> (kwargs for _problems, fragments that the FIRST message must all contain).  Exactly one
# problem is expected, except where the case cannot avoid a second one (ALSO below).
IV_A_CASES = {
    "Assumption 1a": (dict(pos=(0.0, 0.0, 0.0), ref=(0.01, 0.0, 0.0), R=(1, 0, 0, 0, 1, 0, 0, 0, 1)),
                      ["Assumption 1a fails", "e_d(0) = 0.01 m must exceed rho_low = 0.05 m"]),
    "Assumption 1b": (dict(pos=(0.0, 0.0, 0.0), ref=(-20.0, 0.0, 0.0), R=(1, 0, 0, 0, 1, 0, 0, 0, 1)),
                      ["Assumption 1b fails", "theta_n(0) = 180.0 deg must be below 90 deg"]),
    "a (e_d(0) < rho_d(0))": (dict(rho_d_0=20.0),
                              ["condition a of Sec. IV-A fails", "rho_d_0 must exceed e_d(0) = 21.79 m",
                               "(it is 20)"]),
    "a (rho_low < rho_d)": (dict(rho_d_inf=0.05),
                            ["condition a of Sec. IV-A fails", "rho_d_inf = 0.05 must exceed rho_low = 0.05"]),
    "b (|e_o(0)| < rho_o(0))": (dict(rho_o_0=0.6),
                                ["condition b of Sec. IV-A fails", "rho_o_0 must exceed |e_o(0)| = 0.688"]),
    "b (rho_o(0) < 1)": (dict(rho_o_0=1.0, rho_t_0=0.1), ["condition b of Sec. IV-A fails", "rho_o_0 = 1.0 must be < 1"]),
    "c (|e_t(0)| < rho_t(0))": (dict(rho_t_0=0.2),
                                ["condition c of Sec. IV-A fails", "rho_t_0 must exceed |e_t(0)| = 0.229"]),
    "c (rho_t(0) < 1)": (dict(rho_t_0=1.0, rho_o_0=0.1), ["condition c of Sec. IV-A fails", "rho_t_0 = 1.0 must be < 1"]),
    "d (at t = 0)": (dict(rho_o_0=0.9), ["condition d of Sec. IV-A fails", "= 1.013 must be < 1",
                                          "with rho_t_0 = 0.45, use rho_o_0 < 0.893"]),
    "dynamic a": (dict(uqr=(3.0, 0.0, 0.0)), ["condition a of the dynamic controller (Sec. IV-A) fails",
                                               "rho_u_0 must exceed |u(0) - u_d(0)| = 2.112 m/s", "(it is 2)"]),
    "dynamic b": (dict(uqr=(0.0, 3.2, 0.0)), ["condition b of the dynamic controller (Sec. IV-A) fails",
                                               "rho_q_0 must exceed |q(0) - q_d(0)| = 2.075 rad/s"]),
    "dynamic c": (dict(uqr=(0.0, 0.0, 0.5)), ["condition c of the dynamic controller (Sec. IV-A) fails",
                                               "rho_r_0 must exceed |r(0) - r_d(0)| = 3.089 rad/s", "(it is 3)"]),
    "gain k_d > 0": (dict(k_d=0.0), ["k_d = 0.0 must be > 0 (positive control gain"]),
    "gain k_r > 0": (dict(k_r=-100.0), ["k_r = -100.0 must be > 0 (positive control gain"]),
    "rho_q_inf > 0": (dict(rho_q_inf=0.0), ["rho_q_inf = 0.0 must be > 0"]),
    "rho_u_0 > 0": (dict(rho_u_0=-1.0), ["rho_u_0 = -1.0 must be > 0"]),
    "rho_low > 0": (dict(rho_low=0.0), ["rho_low = 0.0 must be > 0"]),
    "l_t >= 0": (dict(l_t=-0.5), ["l_t = -0.5 must be >= 0"]),
    "finite": (dict(k_q=float("inf")), ["k_q = inf is not a finite number"]),
}
#: rho_o(0) >= 1 or rho_t(0) >= 1 also breaks condition d (rho_o^2 + rho_t^2 >= 1): two problems.
ALSO = {"b (rho_o(0) < 1)": "condition d of Sec. IV-A fails", "c (rho_t(0) < 1)": "condition d of Sec. IV-A fails"}


@pytest.mark.parametrize("case", list(IV_A_CASES))
def test_every_sec_iv_a_condition_is_detected_with_its_message(case):
    kwargs, fragments = IV_A_CASES[case]
    problems = _problems(**kwargs)
    assert len(problems) == 1 + (case in ALSO), problems
    if case in ALSO:
        assert ALSO[case] in problems[1]
    missing = [f for f in fragments if f not in problems[0]]
    assert not missing, f"{problems[0]!r} lacks {missing}"


def test_dynamic_condition_values_match_the_oracle():
    """The numbers quoted above (2.112, 2.075, 3.089) from the numpy law."""
    P = PpcParams()
    _, _, (u_d, q_d, r_d), _, _ = oracle_law(P, 0.0, PAPER_P0, R_YAW90, (0, 0, 0), PAPER_REF0)
    assert (round(3.0 - u_d, 3), round(3.2 - q_d, 3), round(0.5 - r_d, 3)) == (2.112, 2.075, 3.089)


def test_condition_d_peak_inside_the_horizon_is_found():
    kw, peak = _interior_peak()
    assert peak > 1.0 and 0.8 ** 2 + 0.1 ** 2 < 1.0 and 0.1 ** 2 + 0.8 ** 2 < 1.0   # ends are fine
    assert PpcParams(**kw).peak_orientation_sum() == pytest.approx(peak, rel=1e-3)
    problems = PpcParams(**kw).problems()
    assert len(problems) == 1 and "condition d of Sec. IV-A fails" in problems[0]
    assert f"= {peak:.4g} must be < 1" in problems[0]


# =========================================================================== disturbances

def oracle_draws(P: dist.DisturbanceParams):
    rng = random.Random(P.seed)
    out = []
    for gain in P.gains():
        dof = []
        for _ in range(P.n_sines):
            a = rng.uniform(P.amp_min, P.amp_max)
            w = rng.uniform(P.freq_min, P.freq_max)
            dof.append((gain * a, w, rng.uniform(0.0, 2.0 * math.pi)))
        out.append(tuple(dof))
    return tuple(out)


def test_wave_draws_follow_the_documented_contract():
    P = dist.DisturbanceParams(seed=42, n_sines=4, gain_K=0.25)
    assert dist.draw_waves(P) == oracle_draws(P)


def test_same_seed_is_bitwise_the_same_and_different_seeds_differ():
    t = np.linspace(0, 200, 401)
    a = [dist.waves(x, dist.draw_waves(dist.DisturbanceParams(seed=7))) for x in t]
    b = [dist.waves(x, dist.draw_waves(dist.DisturbanceParams(seed=7))) for x in t]
    c = [dist.waves(x, dist.draw_waves(dist.DisturbanceParams(seed=8))) for x in t]
    assert a == b
    assert np.all(np.abs(np.array(a) - np.array(c)).max(axis=0) > 0.05)    # every DOF differs

    def drift(seed):
        d = dist.CurrentDrift(dist.DisturbanceParams(seed=seed, gm_speed_sigma=0.2, gm_dir_sigma=0.1))
        out = []
        for _ in range(500):
            d.advance(0.1)
            out.append(d.current())
        return out

    assert drift(3) == drift(3) and drift(3) != drift(4)


def test_amplitudes_and_frequencies_in_range_and_waves_are_sums_of_sines():
    P = dist.DisturbanceParams(seed=5, n_sines=50, amp_min=0.2, amp_max=0.7, freq_min=0.02, freq_max=0.05,
                               gain_X=2.0, gain_N=0.5)
    table = dist.draw_waves(P)
    for gain, dof in zip(P.gains(), table):
        a, w, ph = np.array(dof).T
        assert np.all((a >= gain * 0.2) & (a <= gain * 0.7))
        assert np.all((w >= 0.02) & (w <= 0.05))
        assert np.all((ph >= 0) & (ph < 2 * math.pi))
        assert a.max() - a.min() > 0.5 * gain * 0.5       # the range is actually used
    for t in (0.0, 3.3, 117.0):
        expect = [sum(a * math.sin(w * t + p) for a, w, p in dof) for dof in table]
        assert_allclose(dist.waves(t, table), expect, rtol=1e-14, atol=1e-14)


def test_gauss_markov_drift_matches_exact_discretization_and_statistics():
    P = dist.DisturbanceParams(seed=9, gm_speed_sigma=0.3, gm_dir_sigma=0.2, gm_tau=10.0)
    d = dist.CurrentDrift(P)
    rng = random.Random(P.seed + dist.GM_SEED_OFFSET)
    h = 1.0
    a = math.exp(-h / P.gm_tau)
    b = math.sqrt(1 - a * a)
    dV = dpsi = 0.0
    speeds, dirs = [], []
    for _ in range(40_000):
        d.advance(h)
        dV = dV * a + 0.3 * b * rng.gauss(0, 1)
        dpsi = dpsi * a + 0.2 * b * rng.gauss(0, 1)
        assert (d.dV, d.dpsi) == (dV, dpsi)
        speeds.append(dV)
        dirs.append(dpsi)
        c = d.current()
        assert math.hypot(*c) == pytest.approx(abs(2.5 + dV), rel=1e-12)       # |delta_v| = V + dV
        assert math.atan2(c[1], c[0]) == pytest.approx(math.atan2(-2.5, 0) + dpsi, abs=1e-9) or abs(dpsi) > 3
    # stationary std = sigma; 40,000 steps of 1 s over tau = 10 s: about 2000 independent samples
    assert np.std(speeds) == pytest.approx(0.3, rel=0.1)
    assert np.std(dirs) == pytest.approx(0.2, rel=0.1)


def test_disturbance_parameter_problems():
    p = dist.DisturbanceParams(amp_min=2.0, amp_max=1.0).problems()
    assert p == ["amp_min = 2.0 must be <= amp_max = 1.0"]
    assert dist.DisturbanceParams(freq_min=0.2, freq_max=0.1).problems() == \
        ["freq_min = 0.2 must be <= freq_max = 0.1"]
    assert "gm_tau = 0.0 must be > 0 s" in dist.DisturbanceParams(gm_tau=0.0).problems()
    assert dist.DisturbanceParams().problems() == []


# =========================================================================== trajectories

def test_default_trajectory_is_the_papers_helix():
    tr = Trajectory(TrajectoryParams())
    for t in np.linspace(0, 200, 201):
        assert_allclose(tr(t), [-50 * math.cos(0.02 * math.pi * t), 0.15 * math.pi * t,
                                50 * math.sin(0.02 * math.pi * t)], rtol=0, atol=1e-12)


def test_general_helix_geometry():
    P = TrajectoryParams(center_x=1.0, center_y=2.0, center_z=-3.0, radius=7.0, omega=0.3, phase=0.4,
                         axial_speed=0.5, axis_x=0.0, axis_y=0.0, axis_z=2.0, start_x=1.0, start_y=1.0, start_z=5.0)
    tr = Trajectory(P)
    c, a = np.array([1.0, 2.0, -3.0]), np.array([0.0, 0.0, 1.0])
    e1 = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    for t in np.linspace(0, 30, 61):
        p = np.array(tr(t))
        rel = p - c - 0.5 * t * a
        assert rel @ a == pytest.approx(0.0, abs=1e-12)           # in the plane normal to the axis
        assert np.linalg.norm(rel) == pytest.approx(7.0, rel=1e-13)
        ang = 0.3 * t + 0.4
        assert_allclose(rel, 7.0 * (math.cos(ang) * e1 + math.sin(ang) * np.cross(a, e1)), atol=1e-12)


def test_line_mode():
    P = TrajectoryParams(shape=LINE, center_x=5.0, center_y=-1.0, center_z=2.0, axis_x=3.0, axis_y=4.0,
                         axis_z=0.0, axial_speed=2.0, radius=50.0)
    tr = Trajectory(P)
    for t in (0.0, 1.0, 12.5):
        assert_allclose(tr(t), [5.0 + 2.0 * t * 0.6, -1.0 + 2.0 * t * 0.8, 2.0], atol=1e-13)
    assert TrajectoryParams(shape=2).problems() == ["shape = 2 must be 0 (helix) or 1 (line)"]
    assert TrajectoryParams(shape=HELIX, start_x=0.0, start_y=3.0).problems()[0].startswith(
        "start_x, start_y, start_z must not be parallel to the axis")


def test_funnel_monitor_against_an_independent_count():
    """Episodes, peaks and first exit of FunnelMonitor against a numpy
    formulation of the same definitions on a random xi history."""
    from auvppc.control import CHANNELS
    from auvppc.funnel import NO_EXIT_CHANNEL, NO_EXIT_TIME, FunnelMonitor

    rng = np.random.default_rng(7)
    xi = rng.uniform(-1.3, 1.3, (400, 6)) * (rng.uniform(size=(400, 1)) < 0.2)   # mostly inside
    t = 0.01 * np.arange(400)
    mon = FunnelMonitor()
    assert (mon.first_exit_time, mon.first_exit_channel) == (NO_EXIT_TIME, NO_EXIT_CHANNEL) == (-1.0, 0)
    events = []
    for k in range(400):
        violated = tuple(c for c, x in zip(CHANNELS, xi[k]) if not -1.0 < x < 1.0)
        events.append(mon.update(float(t[k]), list(xi[k]), violated))
    out = (np.abs(xi) >= 1.0).any(axis=1)
    starts = out & ~np.concatenate(([False], out[:-1]))
    ends = ~out & np.concatenate(([False], out[:-1]))
    assert mon.violations == int(starts.sum()) > 1
    assert [k for k, e in enumerate(events) if e == 1] == list(np.flatnonzero(starts))
    assert [k for k, e in enumerate(events) if e == -1] == list(np.flatnonzero(ends))
    first = int(np.flatnonzero(out)[0])
    assert mon.first_exit_time == t[first]
    assert mon.first_exit_channel == int(np.flatnonzero(np.abs(xi[first]) >= 1.0)[0]) + 1
    assert mon.peaks == list(np.abs(xi).max(axis=0))
    copy = FunnelMonitor()
    copy.set_state(mon.get_state())
    assert copy.get_state() == mon.get_state()
