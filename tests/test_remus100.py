"""Tests of the REMUS 100 plant core (:mod:`auvppc.remus100`) and its FMU.

Oracles written here, separately from the code under test:

- the equations of motion in Fossen's matrix form with numpy:
  ``M = H(r_g)^T M_CG H(r_g) + M_A``, ``C(nu) = m2c(M, nu)`` with the Munk
  entries of C_A scaled one by one, ``D`` diagonal, the cross-flow drag as
  the literal loop over 21 strips, the restoring forces ``g(eta)`` from the
  Euler angles (scipy's rotation), the lift and drag rotated from flow axes,
  and Euler-angle kinematics ``Theta' = T(Theta) nu_2`` (no quaternion);
- the derived constants against the figures of ``shared/notes/remus100.md``
  (measured by running Fossen's PVS): mass diagonal, damping, CD_0,
  CL_alpha, Hoerner's coefficient, bollard thrust, steady surge speed;
- the turning circle integrated with scipy's ``solve_ivp`` on the oracle.

The maneuvering figures (ITTC 7.5-04-02-01 / IMO MSC.137(76) practice) are
printed as a markdown table with ``pytest -s``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from auvppc import remus100 as core
from auvppc import so3
from auvppc.remus100 import REMUS100, Remus100Params

D2R = math.pi / 180.0
I9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


# =========================================================================== oracle

def S(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def m2c(M, nu):
    """Coriolis matrix from the inertia matrix (Fossen 2021, eq. (3.46))."""
    M = 0.5 * (M + M.T)
    a1 = M[:3, :3] @ nu[:3] + M[:3, 3:] @ nu[3:]
    a2 = M[3:, :3] @ nu[:3] + M[3:, 3:] @ nu[3:]
    C = np.zeros((6, 6))
    C[:3, 3:] = -S(a1)
    C[3:, :3] = -S(a1)
    C[3:, 3:] = -S(a2)
    return C


class Oracle:
    """Fossen's REMUS 100 in matrix form, from the raw parameters."""

    MUNK = ((4, 0), (0, 4), (4, 2), (2, 4), (5, 0), (0, 5), (5, 1), (1, 5))

    def __init__(self, p: Remus100Params = REMUS100):
        self.p = p
        rg = np.array([0.0, 0.0, p.z_g])
        H = np.eye(6)
        H[:3, 3:] = S(rg).T
        MRB = H.T @ np.diag([p.m, p.m, p.m, p.Ix, p.Iy, p.Iz]) @ H
        self.MRB = MRB
        self.MA = np.diag([p.MA_11, p.MA_22, p.MA_33, p.MA_44, p.MA_55, p.MA_66])
        self.M = MRB + self.MA
        self.W = p.m * p.g
        self.B = p.B_over_W * self.W
        self.rg = rg
        M = self.M
        w_roll = math.sqrt(self.W * p.z_g / M[3, 3])
        w_pitch = math.sqrt(self.W * p.z_g / M[4, 4])
        self.D = np.diag([M[0, 0] / p.T_surge, M[1, 1] / p.T_sway, M[2, 2] / p.T_heave,
                          M[3, 3] * 2 * p.zeta_roll * w_roll, M[4, 4] * 2 * p.zeta_pitch * w_pitch,
                          M[5, 5] / p.T_yaw])
        self.Sarea = p.S_ratio * p.L * p.diam
        self.CD_0 = p.Cd_hull * math.pi * (p.diam / 2) ** 2 / self.Sarea
        AR = p.diam ** 2 / self.Sarea
        self.AR = AR
        self.CL_alpha = math.pi * AR / (1 + math.sqrt(1 + (AR / 2) ** 2))

    def crossflow(self, nu_r):
        p = self.p
        dx = p.L / 20
        Y = N = Z = Mm = 0.0
        for i in range(21):
            xL = -p.L / 2 + i * dx
            U = nu_r[1] + xL * nu_r[5]
            Y -= 0.5 * p.rho * p.diam * p.cd_2d * abs(U) * U * dx
            N -= 0.5 * p.rho * p.diam * p.cd_2d * xL * abs(U) * U * dx
            if p.crossflow_vertical:
                Uz = nu_r[2] - xL * nu_r[4]
                Z -= 0.5 * p.rho * p.diam * p.cd_2d * abs(Uz) * Uz * dx
                Mm += 0.5 * p.rho * p.diam * p.cd_2d * xL * abs(Uz) * Uz * dx
        return np.array([0.0, Y, Z, 0.0, Mm, N])

    def liftdrag(self, nu_r):
        p = self.p
        U_r = np.linalg.norm(nu_r[:3])
        alpha = math.atan2(nu_r[2], nu_r[0])
        CL = self.CL_alpha * alpha
        CD = self.CD_0 + CL ** 2 / (math.pi * p.e_oswald * self.AR)
        Fd = 0.5 * p.rho * U_r ** 2 * self.Sarea * CD
        Fl = 0.5 * p.rho * U_r ** 2 * self.Sarea * CL
        return np.array([-math.cos(alpha) * Fd + math.sin(alpha) * Fl, 0.0,
                         -math.sin(alpha) * Fd - math.cos(alpha) * Fl, 0.0, 0.0, 0.0])

    def gvect(self, phi, theta):
        W, B, zg = self.W, self.B, self.p.z_g
        sth, cth, sph, cph = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
        return np.array([(W - B) * sth, -(W - B) * cth * sph, -(W - B) * cth * cph,
                         zg * W * cth * sph, zg * W * sth, 0.0])

    def actuators(self, n, dr, ds, nu_r):
        p = self.p
        U_r = np.linalg.norm(nu_r[:3])
        Va = p.w_a * U_r
        nps = n / 60
        if nps > 0:
            Xp = p.rho * p.D_prop ** 4 * (p.KT_0 * abs(nps) * nps
                                         + (p.KT_max - p.KT_0) / p.J_max * (Va / p.D_prop) * abs(nps))
            Kp = p.rho * p.D_prop ** 5 * (p.KQ_0 * abs(nps) * nps
                                         + (p.KQ_max - p.KQ_0) / p.J_max * (Va / p.D_prop) * abs(nps))
        else:
            Xp = p.rho * p.D_prop ** 4 * p.KT_0 * abs(nps) * nps
            Kp = p.rho * p.D_prop ** 5 * p.KQ_0 * abs(nps) * nps
        U_rh2 = nu_r[0] ** 2 + nu_r[1] ** 2
        U_rv2 = nu_r[0] ** 2 + nu_r[2] ** 2
        Xr = -0.5 * p.rho * U_rh2 * p.A_r * p.CL_delta_r * dr ** 2
        Xs = -0.5 * p.rho * U_rv2 * p.A_s * p.CL_delta_s * ds ** 2
        Yr = -0.5 * p.rho * U_rh2 * p.A_r * p.CL_delta_r * dr
        Zs = -0.5 * p.rho * U_rv2 * p.A_s * p.CL_delta_s * ds
        return np.array([(1 - p.t_prop) * Xp + Xr + Xs, Yr, Zs, p.k_Q * Kp, -p.x_s * Zs, p.x_r * Yr])

    def nudot(self, R, phi, theta, nu, act, wave, vc):
        p = self.p
        vcb = R.T @ vc
        nu_c = np.concatenate([vcb, np.zeros(3)])
        nu_r = nu - nu_c
        CA = m2c(self.MA, nu_r)
        for i, j in self.MUNK:
            CA[i, j] *= p.k_munk
        C = m2c(self.MRB, nu_r) + CA
        D = self.D.copy()
        e = math.exp(-p.k_U * np.linalg.norm(nu_r[:3]))
        D[0, 0] *= e
        D[1, 1] *= e
        tau = (self.actuators(*act, nu_r) + self.liftdrag(nu_r) + self.crossflow(nu_r) + wave
               - (C + D) @ nu_r - self.gvect(phi, theta))
        Dnu_c = np.concatenate([-np.cross(nu[3:], vcb), np.zeros(3)])
        return Dnu_c + np.linalg.solve(self.M, tau)

    def actdot(self, act, cmd):
        p = self.p
        n_c = np.clip(cmd[0], -p.n_max, p.n_max)
        dr_c = np.clip(cmd[1], -p.delta_max_r, p.delta_max_r)
        ds_c = np.clip(cmd[2], -p.delta_max_s, p.delta_max_s)
        return np.array([(n_c - act[0]) / p.T_n, (dr_c - act[1]) / p.T_delta, (ds_c - act[2]) / p.T_delta])

    def euler_rhs(self, t, y, cmd, wave=np.zeros(6), vc=np.zeros(3)):
        """y = (x, y, z, phi, theta, psi, nu(6), n, delta_r, delta_s)."""
        phi, theta, psi = y[3:6]
        R = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        nu = y[6:12]
        cp, sp, ct, tt = math.cos(phi), math.sin(phi), math.cos(theta), math.tan(theta)
        T = np.array([[1, sp * tt, cp * tt], [0, cp, -sp], [0, sp / ct, cp / ct]])
        return np.concatenate([R @ nu[:3], T @ nu[3:], self.nudot(R, phi, theta, nu, y[12:15], wave, vc),
                               self.actdot(y[12:15], cmd)])


def random_state(rng, current=True):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    nu = np.concatenate([rng.uniform(-1, 2.5, 1), rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.5, 0.5, 3)])
    act = [rng.uniform(-1600, 1600), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)]
    x = np.concatenate([rng.uniform(-50, 50, 3), q, nu, act])
    U = np.concatenate([[rng.uniform(-2000, 2000)], rng.uniform(-0.5, 0.5, 2), rng.uniform(-3, 3, 6),
                        rng.uniform(-1, 1, 3) if current else np.zeros(3)])
    return x, U


def oracle_from_core_state(o: Oracle, x, U):
    """(p', Theta'(via R'), nu', act') of the oracle at a core state."""
    q = x[3:7]
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    psi, theta, phi = Rotation.from_matrix(R).as_euler("ZYX")
    nu = np.asarray(x[7:13])
    nud = o.nudot(R, phi, theta, nu, x[13:16], np.asarray(U[3:9]), np.asarray(U[9:12]))
    return R @ nu[:3], R @ S(nu[3:]), nud, o.actdot(x[13:16], U[0:3])


def quat_rate_to_Rdot(q, qd):
    """dR/dt from dq/dt through R(q) = (q0^2 - |qv|^2) I + 2 qv qv^T + 2 q0 S(qv)."""
    q0, qv, qd0, qdv = q[0], np.asarray(q[1:]), qd[0], np.asarray(qd[1:])
    return (2 * (q0 * qd0 - qv @ qdv) * np.eye(3) + 2 * (np.outer(qdv, qv) + np.outer(qv, qdv))
            + 2 * (qd0 * S(qv) + q0 * S(qdv)))


# =========================================================================== constants

def test_derived_constants_match_fossens_figures():
    o = Oracle()
    assert_allclose(np.diag(o.M), [31.87, 60.47, 60.47, 0.158, 7.466, 7.454], rtol=2e-3)
    assert_allclose(np.diag(o.MA), [0.839, 29.44, 29.44, 0.0336, 3.426, 3.426], rtol=2e-3)
    assert_allclose(np.diag(o.D), [1.593, 3.023, 3.023, 0.589, 10.79, 7.454], rtol=2e-3)
    assert o.CD_0 == pytest.approx(0.0560, rel=2e-3)
    assert o.CL_alpha == pytest.approx(0.266, rel=2e-3)
    assert o.AR == pytest.approx(0.170, rel=3e-3)
    assert REMUS100.cd_2d == pytest.approx(1.198, rel=1e-3)
    assert REMUS100.m == pytest.approx(31.03, rel=1e-3)
    assert o.W == pytest.approx(304.4, rel=1e-3)
    assert o.W * REMUS100.z_g == pytest.approx(6.09, rel=1e-3)  # pitch restoring moment


def test_bollard_thrust_at_1525_rpm_is_104_6_N():
    c = REMUS100.compile()
    X, Y, Z, K, M, N = core.actuator_forces(1525.0, 0.0, 0.0, 0.0, 0.0, 0.0, c)
    assert X == pytest.approx(104.6, rel=0.01)
    assert (Y, Z, M, N) == (0.0, 0.0, 0.0, 0.0)
    X25, *_ = core.actuator_forces(1525.0, 0.0, 0.0, 2.5, 0.0, 0.0, c)
    assert X25 == pytest.approx(41.2, rel=0.01)   # thrust at 2.5 m/s after the 0.9 factor (notes)


def test_fin_moment_authority_matches_the_notes():
    c = REMUS100.compile()
    for U, N_ref, M_ref in ((1.0, 0.71, 1.0), (1.5, 1.6, 2.25), (2.5, 4.5, 6.3)):
        _, _, _, _, M, N = core.actuator_forces(0.0, 15 * D2R, 15 * D2R, U, 0.0, 0.0, c)
        assert abs(N) == pytest.approx(N_ref, rel=0.03)
        assert abs(M) == pytest.approx(M_ref, rel=0.03)


# =========================================================================== right-hand side

@pytest.mark.parametrize("k_munk, vertical", [(0.0, False), (1.0, False), (0.37, True)])
def test_rhs_matches_the_numpy_matrix_formulation(k_munk, vertical):
    p = dataclasses.replace(REMUS100, k_munk=k_munk, crossflow_vertical=vertical, B_over_W=1.03)
    c = p.compile()
    o = Oracle(p)
    rng = np.random.default_rng(11)
    for _ in range(40):
        x, U = random_state(rng)
        d = core.rhs(0.0, tuple(x), tuple(U), c)
        pd, Rd, nud, actd = oracle_from_core_state(o, x, U)
        assert_allclose(d[0:3], pd, rtol=1e-12, atol=1e-12)
        assert_allclose(quat_rate_to_Rdot(x[3:7], d[3:7]), Rd, atol=1e-12)
        assert_allclose(d[7:13], nud, rtol=1e-10, atol=1e-10)
        assert_allclose(d[13:16], actd, rtol=1e-12, atol=1e-12)


def test_munk_factor_changes_only_the_munk_terms():
    x, U = random_state(np.random.default_rng(3), current=False)
    c0 = dataclasses.replace(REMUS100, k_munk=0.0).compile()
    c1 = dataclasses.replace(REMUS100, k_munk=1.0).compile()
    d0, d1 = core.rhs(0, tuple(x), tuple(U), c0), core.rhs(0, tuple(x), tuple(U), c1)
    A11, A22 = REMUS100.MA_11, REMUS100.MA_22
    u, v = x[7], x[8]
    # the yaw Munk moment -(A22 - A11) u v enters r' through 1/M66 only
    assert d1[12] - d0[12] == pytest.approx(-(A22 - A11) * u * v / (REMUS100.Iz + REMUS100.MA_66), rel=1e-9)
    assert d1[0:7] == d0[0:7]


@pytest.mark.parametrize("a, b", [(0.3, 0.0), (-0.2, 0.0), (0.1, 0.5), (0.1, -0.5), (-0.4, 0.2),
                                  (0.0, 1.0), (0.8, 1.0), (-0.8, -1.0), (2.0, 0.01), (1e-3, -3.0)])
def test_closed_form_crossflow_equals_the_strip_loop(a, b):
    o = Oracle()
    ref = o.crossflow(np.array([0.0, a, 0.0, 0.0, 0.0, b]))
    F, G = core.crossflow(a, b, REMUS100.compile())
    assert F == pytest.approx(ref[1], rel=1e-12, abs=1e-13)
    assert G == pytest.approx(ref[5], rel=1e-12, abs=1e-13)


def test_current_rotated_by_the_full_rotation_drifts_with_the_water():
    """A vehicle at rest in the water (nu = R^T v_c), pitched and yawed, with
    no restoring moment (z_g = 0): every hydrodynamic force is zero, so it
    moves with the 3-D current.  Rotating the current by the yaw only would
    leave a relative velocity and forces."""
    p = dataclasses.replace(REMUS100, z_g=0.0)
    c = p.compile()
    R = so3.euler_zyx_to_rot(0.2, 0.4, 1.1)
    vc = np.array([0.3, -0.5, 0.2])
    nu = np.array(R).reshape(3, 3).T @ vc
    x = core.initial_state((0, 0, 0), R, tuple(nu) + (0, 0, 0), (0, 0, 0))
    U = (0.0,) * 9 + tuple(vc)
    d = core.rhs(0.0, x, U, c)
    assert_allclose(d[0:3], vc, atol=1e-14)
    assert_allclose(d[3:16], 0.0, atol=1e-14)
    assert_allclose(core.relative_velocity(x, U), 0.0, atol=1e-15)


def test_rhs_does_not_mutate_its_arguments():
    x, U = random_state(np.random.default_rng(5))
    xl, Ul = list(x), list(U)
    core.rhs(0.0, xl, Ul, REMUS100.compile())
    assert xl == list(x) and Ul == list(U)


# =========================================================================== verification

def steady(n_rpm=1525.0, T=120.0, dt=0.02, u0=0.0):
    c = REMUS100.compile()
    x = core.initial_state((0, 0, 0), I9, (u0, 0, 0, 0, 0, 0), (n_rpm, 0, 0))
    U = (n_rpm, 0.0, 0.0) + (0.0,) * 9
    return core.advance(0.0, x, U, c, T, dt)


def test_steady_surge_speed_at_1525_rpm_is_2_554_m_s():
    x = steady()
    assert x[7] == pytest.approx(2.554, rel=0.01)
    # steady: the surge balance thrust = drag holds at that speed
    c = REMUS100.compile()
    assert abs(core.rhs(0, x, (1525.0,) + (0.0,) * 11, c)[7]) < 1e-4


def test_integration_converges_at_fourth_order_and_h_int_10ms_is_accurate():
    """A 20 s rudder-and-stern-plane manoeuvre from 1.5 m/s at h_int = 40,
    20, 10 ms against 1.25 ms."""
    c = REMUS100.compile()
    x0 = core.initial_state((0, 0, 0), I9, (1.5, 0, 0, 0, 0, 0), (1000, 0, 0))
    U = (1525.0, 10 * D2R, -5 * D2R) + (0.0,) * 6 + (0.2, -0.1, 0.0)
    ref = np.array(core.advance(0.0, x0, U, c, 20.0, 0.00125))
    errs = [np.max(np.abs(np.array(core.advance(0.0, x0, U, c, 20.0, h)) - ref)[:3]) for h in (0.04, 0.02, 0.01)]
    assert errs[2] < 1e-5                      # position error at 10 ms, m
    order = math.log2(errs[0] / errs[1])
    assert 3.5 < order < 4.6, errs


# --------------------------------------------------------------------------- maneuvers

def _heading(x):
    R = core.rotation(x)
    return math.atan2(R[3], R[0])


def approach_state(n_rpm=1525.0):
    """Straight, steady course at n_rpm (ITTC: approach at steady speed)."""
    return steady(n_rpm, T=80.0, u0=2.5)


def turning_circle(delta_deg=15.0, T=150.0, dt=0.02):
    """Rudder step at t = 0 from a steady straight approach along +x; the
    figures of ITTC 7.5-04-02-01 (advance and transfer at 90 deg, tactical
    diameter at 180 deg, steady diameter and yaw rate at the end)."""
    c = REMUS100.compile()
    x = approach_state()
    x = (0.0, 0.0, x[2]) + x[3:]
    psi0 = _heading(x)
    U = (1525.0, delta_deg * D2R, 0.0) + (0.0,) * 9
    t, out, unwrap, prev = 0.0, {}, 0.0, psi0
    xs, ys, rs = [], [], []
    for k in range(int(round(T / dt))):
        x1 = core.rk4_step(t, x, U, c, dt)
        psi = _heading(x1)
        d = (psi - prev + math.pi) % (2 * math.pi) - math.pi
        unwrap += d
        prev = psi
        for key, ang in (("a90", 90.0), ("a180", 180.0)):
            if key not in out and unwrap >= ang * D2R:
                f = (ang * D2R - (unwrap - d)) / d           # linear interpolation within the step
                out[key] = (x[0] + f * (x1[0] - x[0]), x[1] + f * (x1[1] - x[1]), t + f * dt)
        x, t = x1, t + dt
        xs.append(x[0])
        ys.append(x[1])
        rs.append(x[12])
    # steady phase: the last full turn
    u_ss, r_ss = x[7], x[12]
    n_last = int(round(2 * math.pi / abs(r_ss) / dt))
    X, Y = np.array(xs[-n_last:]), np.array(ys[-n_last:])
    D_steady = 0.5 * ((X.max() - X.min()) + (Y.max() - Y.min()))
    U_ss = math.hypot(x[7], x[8])
    return {"advance": out["a90"][0], "transfer": out["a90"][1], "t90": out["a90"][2],
            "tactical": out["a180"][1], "t180": out["a180"][2], "D_steady": D_steady,
            "r_ss": r_ss, "U_ss": U_ss, "u_ss": u_ss, "drift": math.atan2(x[8], x[7]),
            "D_kin": 2 * U_ss / abs(r_ss)}


def zigzag(delta_deg=10.0, psi_deg=10.0, T=100.0, dt=0.01):
    """10/10 zig-zag (ITTC 7.5-04-02-01): rudder +delta; when the heading
    change reaches +psi, rudder -delta; at -psi, +delta; and so on.
    Overshoot angle = heading excursion beyond the switching heading after
    each execute."""
    c = REMUS100.compile()
    x = approach_state()
    psi0 = _heading(x)
    sign = 1.0
    U = (1525.0, sign * delta_deg * D2R, 0.0) + (0.0,) * 9
    t, switches, peaks, unwrap, prev = 0.0, [], [], 0.0, psi0
    ext = None
    for _ in range(int(round(T / dt))):
        x = core.rk4_step(t, x, U, c, dt)
        t += dt
        psi = _heading(x)
        unwrap += (psi - prev + math.pi) % (2 * math.pi) - math.pi
        prev = psi
        h = unwrap / D2R
        if sign > 0 and h >= psi_deg or sign < 0 and h <= -psi_deg:
            if ext is not None:
                peaks.append(ext)
            switches.append(t)
            sign = -sign
            U = (1525.0, sign * delta_deg * D2R, 0.0) + (0.0,) * 9
            ext = (h, t)
        elif ext is not None and (h > ext[0] if sign < 0 else h < ext[0]):
            ext = (h, t)
        if len(peaks) >= 3:
            break
    o1 = peaks[0][0] - psi_deg
    o2 = -psi_deg - peaks[1][0]
    return {"t_10": switches[0], "overshoot1": o1, "t_overshoot1": peaks[0][1], "overshoot2": o2,
            "t_overshoot2": peaks[1][1], "period": peaks[2][1] - peaks[0][1]}


@pytest.fixture(scope="module")
def maneuvers():
    return turning_circle(), zigzag()


def test_turning_circle_and_zigzag_figures_are_physical(maneuvers):
    tc, zz = maneuvers
    L = REMUS100.L
    print("\n| turning circle, rudder 15 deg, 1525 rpm | value |\n|---|---|")
    for k, unit, scale in (("advance", "m", 1), ("transfer", "m", 1), ("tactical", "m", 1),
                           ("D_steady", "m", 1), ("D_kin", "m", 1), ("t90", "s", 1), ("t180", "s", 1),
                           ("r_ss", "deg/s", 1 / D2R), ("U_ss", "m/s", 1), ("drift", "deg", 1 / D2R)):
        print(f"| {k} [{unit}] | {tc[k] * scale:.4g} |")
    print("\n| zig-zag 10/10, 1525 rpm | value |\n|---|---|")
    for k, unit in (("t_10", "s"), ("overshoot1", "deg"), ("t_overshoot1", "s"), ("overshoot2", "deg"),
                    ("t_overshoot2", "s"), ("period", "s")):
        print(f"| {k} [{unit}] | {zz[k]:.4g} |")
    # turning: a steady starboard turn, tactical diameter a few lengths
    assert tc["r_ss"] > 0
    assert 2 * L < tc["tactical"] < 40 * L
    assert 0.5 * L < tc["advance"] < 30 * L
    assert tc["transfer"] < tc["tactical"]
    assert tc["D_steady"] < tc["tactical"] * 1.05
    assert tc["D_steady"] == pytest.approx(tc["D_kin"], rel=0.02)   # geometric = 2 U / r
    assert tc["U_ss"] < 2.554                                      # speed loss in the turn
    # zig-zag: overshoots positive and of a plausible size, in order
    assert 0.0 < zz["overshoot1"] < 15.0
    assert 0.0 < zz["overshoot2"] < 20.0
    assert zz["t_10"] < zz["t_overshoot1"] < zz["t_overshoot2"]


def test_turning_circle_matches_the_euler_angle_oracle(maneuvers):
    """The same rudder step integrated with solve_ivp (DOP853) on the numpy
    oracle in Euler angles: trajectory and tactical figures agree."""
    tc, _ = maneuvers
    o = Oracle()
    x = approach_state()
    R = np.array(core.rotation(x)).reshape(3, 3)
    psi, theta, phi = Rotation.from_matrix(R).as_euler("ZYX")
    y0 = np.concatenate([[0.0, 0.0, x[2], phi, theta, psi], x[7:16]])
    cmd = (1525.0, 15 * D2R, 0.0)
    sol = solve_ivp(lambda t, y: o.euler_rhs(t, y, cmd), (0, 60.0), y0, method="DOP853", rtol=1e-9,
                    atol=1e-9, dense_output=True)
    assert sol.success
    ts = np.linspace(0, 60, 6001)
    Y = sol.sol(ts)
    psi_u = np.unwrap(Y[5]) - psi
    i180 = np.argmax(psi_u >= math.pi)
    f = (math.pi - psi_u[i180 - 1]) / (psi_u[i180] - psi_u[i180 - 1])
    tactical = Y[1, i180 - 1] + f * (Y[1, i180] - Y[1, i180 - 1])
    i90 = np.argmax(psi_u >= math.pi / 2)
    f = (math.pi / 2 - psi_u[i90 - 1]) / (psi_u[i90] - psi_u[i90 - 1])
    advance = Y[0, i90 - 1] + f * (Y[0, i90] - Y[0, i90 - 1])
    assert tactical == pytest.approx(tc["tactical"], rel=1e-3)
    assert advance == pytest.approx(tc["advance"], rel=1e-3)


# =========================================================================== parameters

def test_impossible_parameters_name_the_parameter_the_value_and_the_fix():
    p = dataclasses.replace(REMUS100, m=-1.0, T_yaw=0.0, k_munk=1.5, z_g=0.5, x_r=0.3,
                            delta_max_r=2.0, Iy=float("nan"))
    msgs = p.problems()
    assert "m = -1.0 kg must be > 0" in msgs
    assert "T_yaw = 0.0 s must be > 0" in msgs
    assert "k_munk = 1.5 must be in [0, 1]" in msgs
    assert "Iy = nan is not a finite number" in msgs
    assert any(m.startswith("z_g = 0.5 m must be in [0, diam/2)") for m in msgs)
    assert any(m.startswith("x_r = 0.3 m must be in [-L, 0)") for m in msgs)
    assert any(m.startswith("delta_max_r = 2.0 rad must be < pi/2") for m in msgs)
    assert not REMUS100.problems()
    assert core.actuator_state_problems(2000.0, 0.0, 0.3, REMUS100) == [
        "n0 = 2000.0 rpm must be within +-n_max = 1525.0 rpm",
        f"delta_s0 = 0.3 rad must be within +-delta_max_s = {REMUS100.delta_max_s!r} rad"]


def test_every_parameter_has_a_unit():
    assert set(core.PARAM_UNITS) == set(core.PARAM_NAMES)
