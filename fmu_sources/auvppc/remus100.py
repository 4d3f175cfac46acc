"""REMUS 100 at actuator level: Fossen's 6-DOF model with propeller, fins and actuator lags.

Written from the equations of Fossen, *Handbook of Marine Craft
Hydrodynamics and Motion Control*, 2nd ed. (2021), with the vehicle data of
his Python Vehicle Simulator (``vehicles/remus100.py``, 2025) and MSS
(``remus100.m``); every value and its source is in :class:`Remus100Params`.

Equations (body frame b at the centre of origin CO = centre of buoyancy,
NED inertial frame; Fossen 2021 eqs. (8.1)-(8.3) with an irrotational
current, Property 8.1)::

    p'      = R nu_1                                   position, over ground
    q'      = 0.5 q (x) (0, nu_2)                      unit quaternion, R = R(q)
    nu_c    = [R^T v_c ; 0]                            the inertial current, full R^T
    nu_r    = nu - nu_c                                velocity through the water
    M nu_r' + C_RB(nu_r) nu_r + C_A(nu_r) nu_r + D(nu_r) nu_r + g(R)
            = tau_act + tau_liftdrag + tau_crossflow + tau_wave
    nu'     = nu_r' - [nu_2 x R^T v_c ; 0]             (v_c constant over a step)
    n'      = (sat(n_c) - n) / T_n                     propeller, rpm
    delta'  = (sat(delta_c) - delta) / T_delta         rudder and stern planes

- ``M = M_RB + M_A``: M_RB of the spheroid about the CO with the CG at
  r_g = (0, 0, z_g) (eq. (3.44)); M_A = diag(MA_11 .. MA_66) from Lamb's
  k-factors (Sec. 8.4.2).  M couples surge with pitch and sway with roll
  through m z_g; it is inverted once, in 2x2 blocks.
- ``C(nu) nu`` from the momentum ``M nu`` (eq. (3.46), Fossen's ``m2c``):
  ``[nu_2 x P_1 ; nu_1 x P_1 + nu_2 x P_2]``.  The added-mass terms that
  couple u with w/q and v/r (the Munk moments (A_22 - A_11) u v and
  (A_11 - A_33) u w and their force counterparts) are scaled by ``k_munk``;
  0 is Fossen's model (PVS zeroes them because they destabilize a model
  without quadratic rotational damping), 1 is the full added-mass Coriolis.
- ``D``: linear, diag(M_11/T_surge, M_22/T_sway, M_33/T_heave,
  2 zeta_roll w_roll M_44, 2 zeta_pitch w_pitch M_55, M_66/T_yaw) with D_11
  and D_22 scaled by exp(-k_U U_r) (they vanish at speed where drag and
  lift dominate); quadratic damping is the body drag, the cross-flow drag
  and the fin drag below.
- Body lift and drag (``forceLiftDrag``, Beard & McLain 2012):
  alpha = atan2(w_r, u_r), CL = CL_alpha alpha, CD = CD_0 + CL^2/(pi e AR),
  rotated from flow to body axes; X and Z only.
- Cross-flow drag (strip theory, Hoerner's 2-D coefficient): the sum over
  21 strips x_i = -L/2 + i L/20 of -1/2 rho T C_D |v_r + x_i r| (v_r + x_i r)
  dx (sway, and x_i times it for yaw), evaluated in closed form (exactly the
  same sum); optionally the same in heave and pitch (MSS's newer model).
- Hydrostatics: ``-g = [(W - B) k ; W r_g x k]`` with k = R^T e_3 (the
  third row of R): no Euler angles.
- Propeller (Allen et al. 2000, Wageningen B-series, KT and KQ linear in J_a):
  for n > 0, X = rho D^4 (KT_0 n|n| + (KT_max - KT_0)/J_max (V_a/D)|n|),
  otherwise X = rho D^4 KT_0 n|n|; the roll torque likewise with D^5 and KQ,
  scaled by ``k_Q``; V_a = w_a U_r; thrust deduction (1 - t).
- Fins: Y_r = -1/2 rho U_rh^2 A_r CL_r delta_r, Z_s = -1/2 rho U_rv^2 A_s
  CL_s delta_s, drag -1/2 rho U^2 A CL delta^2 each; N = x_r Y_r,
  M = -x_s Z_s (moment of a force at x: (r x F)).

Deviations from PVS (each also in :class:`Remus100Params`): the current is
rotated by the full R^T (PVS: by the yaw only) and the kinematics are a unit
quaternion integrated with RK4 (PVS: Euler angles, forward Euler); the
propeller advance speed uses the speed through the water U_r (PVS: over
ground; equal without current); the actuator limits saturate the commands
in front of the lags (PVS clips the lagged state each step: the same in
continuous time).

State ``x`` (16): ``(x, y, z, q0, q1, q2, q3, u, v, w, p, q, r, n,
delta_r, delta_s)`` in m, 1, m/s, rad/s, rpm, rad; ``nu`` is over ground.
Input ``U`` (12): ``(n_c, delta_r_c, delta_s_c, X_w, Y_w, Z_w, K_w, M_w,
N_w, v_cx, v_cy, v_cz)``: commands in rpm and rad, the wave wrench in the
body frame (N, N.m), the current in the inertial frame (m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple, Sequence

from . import integrate
from .checks import field_type_problems
from .so3 import quat_to_rot, rot_to_quat

N_STATE = 16
N_INPUT = 12

# --------------------------------------------------------------------------- defaults

_RHO = 1026.0            # kg/m^3, sea water (PVS)
_L = 1.6                 # m, length (PVS, Prestero 2001)
_DIAM = 0.19             # m, diameter (PVS)
_A = _L / 2.0            # m, spheroid semi-axes (Fossen 2021 Sec. 8.4.2)
_B = _DIAM / 2.0
_MASS = 4.0 / 3.0 * math.pi * _RHO * _A * _B ** 2        # 31.03 kg, neutrally buoyant spheroid
_IX = 2.0 / 5.0 * _MASS * _B ** 2                        # kg m^2, spheroid about its axis
_IY = 1.0 / 5.0 * _MASS * (_A ** 2 + _B ** 2)            # kg m^2, spheroid about a transverse axis


def _lamb_k_factors(a: float, b: float) -> tuple[float, float, float]:
    """Lamb's k-factors (k1, k2, k') of a prolate spheroid with semi-axes
    a > b (Fossen 2021, eqs. (8.101)-(8.105))."""
    e = math.sqrt(1.0 - (b / a) ** 2)
    lg = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e ** 2) / e ** 3 * (0.5 * lg - e)
    beta0 = 1.0 / e ** 2 - (1.0 - e ** 2) / (2.0 * e ** 3) * lg
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    kp = e ** 4 * (beta0 - alpha0) / ((2.0 - e ** 2) * (2.0 * e ** 2 - (2.0 - e ** 2) * (beta0 - alpha0)))
    return k1, k2, kp


_K1, _K2, _KP = _lamb_k_factors(_A, _B)


def _hoerner_cd_2d(b_over_2t: float) -> float:
    """Hoerner's 2-D cross-flow drag coefficient at B/2T = 0.5 (a circle):
    linear interpolation of his digitized curve between (0.4933, 1.2108) and
    (0.5585, 1.0836), the two table points around 0.5 (Fossen 2021 Fig. 6.x,
    PVS ``Hoerner``)."""
    x0, y0, x1, y1 = 0.4933, 1.2108, 0.5585, 1.0836
    return y0 + (b_over_2t - x0) * (y1 - y0) / (x1 - x0)


#: Unit of every parameter of :class:`Remus100Params` (FMI unit strings).
PARAM_UNITS = {
    "rho": "kg/m3", "g": "m/s2", "L": "m", "diam": "m", "m": "kg", "Ix": "kg.m2", "Iy": "kg.m2",
    "Iz": "kg.m2", "z_g": "m", "B_over_W": "1", "MA_11": "kg", "MA_22": "kg", "MA_33": "kg",
    "MA_44": "kg.m2", "MA_55": "kg.m2", "MA_66": "kg.m2", "k_munk": "1", "T_surge": "s", "T_sway": "s",
    "T_heave": "s", "zeta_roll": "1", "zeta_pitch": "1", "T_yaw": "s", "k_U": "s/m", "Cd_hull": "1",
    "S_ratio": "1", "e_oswald": "1", "cd_2d": "1", "crossflow_vertical": "", "D_prop": "m", "t_prop": "1",
    "w_a": "1", "J_max": "1", "KT_0": "1", "KT_max": "1", "KQ_0": "1", "KQ_max": "1", "k_Q": "1",
    "A_r": "m2", "A_s": "m2", "CL_delta_r": "1/rad", "CL_delta_s": "1/rad", "x_r": "m", "x_s": "m",
    "delta_max_r": "rad", "delta_max_s": "rad", "n_max": "rpm", "T_delta": "s", "T_n": "s",
}


def _u(name: str) -> str:
    unit = PARAM_UNITS.get(name, "")
    return "" if unit in ("", "1") else " " + unit


#: Parameter names that must be > 0.
POSITIVE = ("rho", "g", "L", "diam", "m", "Ix", "Iy", "Iz", "MA_11", "MA_22", "MA_33", "MA_44", "MA_55",
            "MA_66", "T_surge", "T_sway", "T_heave", "zeta_roll", "zeta_pitch", "T_yaw", "Cd_hull",
            "e_oswald", "cd_2d", "D_prop", "J_max", "KT_0", "KQ_0", "A_r", "A_s", "CL_delta_r",
            "CL_delta_s", "delta_max_r", "delta_max_s", "n_max", "T_delta", "T_n")


@dataclass(frozen=True)
class Remus100Params:
    """Every parameter of the REMUS 100 plant, with its unit and source.

    "PVS" is Fossen's Python Vehicle Simulator, ``vehicles/remus100.py``
    (2025); "Fossen" is the Handbook (2021).  Derived defaults are computed
    from the defaults above them (they do not follow a changed L or diam).
    """

    # environment
    rho: float = _RHO            # kg/m^3, water density (PVS)
    g: float = 9.81              # m/s^2 (PVS)
    # geometry
    L: float = _L                # m, length (PVS)
    diam: float = _DIAM          # m, diameter (PVS); also the draft T of the cross-flow strips
    # rigid body, about the CO (= CB)
    m: float = _MASS             # kg, 4/3 pi rho a b^2 = 31.03 (PVS; its docstring's 31.9 is not this)
    Ix: float = _IX              # kg m^2, 2/5 m b^2 about the CG (PVS)
    Iy: float = _IY              # kg m^2, 1/5 m (a^2 + b^2) about the CG (PVS)
    Iz: float = _IY              # kg m^2, = Iy (PVS)
    z_g: float = 0.02            # m, CG below the CO, r_g = (0, 0, z_g) (PVS)
    B_over_W: float = 1.0        # 1, buoyancy over weight W = m g; 1 = neutral (PVS: B = W)
    # added mass, Fossen's M_A = diag(...) (positive), Lamb's k-factors
    MA_11: float = _MASS * _K1   # kg, 0.839 (PVS)
    MA_22: float = _MASS * _K2   # kg, 29.44 (PVS)
    MA_33: float = _MASS * _K2   # kg, 29.44 (PVS)
    MA_44: float = 0.3 * _IX     # kg m^2, r44 = 0.3 of Ix (PVS)
    MA_55: float = _KP * _IY     # kg m^2, k' Iy = 3.426 (PVS)
    MA_66: float = _KP * _IY     # kg m^2, k' Iy (PVS)
    k_munk: float = 0.0          # 1, scale on the Munk terms of C_A: 0 = Fossen's PVS model, 1 = full
    # linear damping (low speed), Fossen 2021 Sec. 8.4.2 / PVS
    T_surge: float = 20.0        # s, D_11 = M_11 / T_surge (PVS)
    T_sway: float = 20.0         # s, D_22 = M_22 / T_sway (PVS)
    T_heave: float = 20.0        # s, D_33 = M_33 / T_heave (PVS: = T_sway)
    zeta_roll: float = 0.3       # 1, D_44 = 2 zeta_roll w_roll M_44 (PVS)
    zeta_pitch: float = 0.8      # 1, D_55 = 2 zeta_pitch w_pitch M_55 (PVS)
    T_yaw: float = 1.0           # s, D_66 = M_66 / T_yaw (PVS)
    k_U: float = 3.0             # s/m, D_11 and D_22 scaled by exp(-k_U U_r) (PVS)
    # body lift and drag (forceLiftDrag; Allen et al. 2000 for Cd)
    Cd_hull: float = 0.42        # 1, hull drag on the frontal area pi b^2 (PVS, Allen et al. 2000)
    S_ratio: float = 0.7         # 1, lifting area S = S_ratio L diam (PVS)
    e_oswald: float = 0.7        # 1, Oswald efficiency (PVS gnc.forceLiftDrag)
    # cross-flow drag
    cd_2d: float = _hoerner_cd_2d(0.5)   # 1, Hoerner's 2-D coefficient at B/2T = 0.5: 1.198 (PVS)
    crossflow_vertical: bool = False     # also in heave and pitch (MSS newer model); False as PVS
    # propeller (Allen et al. 2000 via PVS; Wageningen B-series, 3 blades, BAR 0.718)
    D_prop: float = 0.14         # m, 5.5 in (PVS)
    t_prop: float = 0.1          # 1, thrust deduction (PVS)
    w_a: float = 0.944           # 1, V_a = w_a U_r, i.e. wake fraction 0.056 (PVS, Allen et al. 2000)
    J_max: float = 0.6632        # 1, J_a at 1525 rpm and 2.5 m/s, where KT_max, KQ_max hold (PVS)
    KT_0: float = 0.4566         # 1, KT at J_a = 0 (PVS, MSS wageningen)
    KT_max: float = 0.1798       # 1, KT at J_max (PVS)
    KQ_0: float = 0.0700         # 1, KQ at J_a = 0 (PVS)
    KQ_max: float = 0.0312       # 1, KQ at J_max (PVS)
    k_Q: float = 0.1             # 1, propeller roll torque scale "to match experiments" (PVS: K_prop / 10)
    # fins
    A_r: float = 0.0133          # m^2, rudder pair area, 2 x 0.00665 (PVS)
    A_s: float = 0.0133          # m^2, stern-plane pair area, 2 x 0.00665 (PVS)
    CL_delta_r: float = 0.5      # 1/rad, rudder lift slope (PVS)
    CL_delta_s: float = 0.7      # 1/rad, stern-plane lift slope (PVS)
    x_r: float = -_A             # m, rudder position along x, -L/2 (PVS)
    x_s: float = -_A             # m, stern-plane position along x, -L/2 (PVS)
    # actuators
    delta_max_r: float = math.radians(15.0)   # rad, rudder limit (PVS; MSS: 20 deg)
    delta_max_s: float = math.radians(15.0)   # rad, stern-plane limit (PVS; MSS: 20 deg)
    n_max: float = 1525.0        # rpm, propeller limit (PVS)
    T_delta: float = 0.1         # s, fin time constant (PVS)
    T_n: float = 1.0             # s, propeller time constant (PVS)

    def problems(self) -> list[str]:
        """Human-readable problems (what, which parameter, how to fix); empty if admissible."""
        out = [p for p in field_type_problems(self) if not p.startswith("crossflow_vertical = ")]
        if not isinstance(self.crossflow_vertical, bool):
            out.append(f"crossflow_vertical = {self.crossflow_vertical!r} must be a bool")
        bad = {p.split(" = ", 1)[0] for p in out}
        ok = lambda n: n not in bad  # noqa: E731
        for n in POSITIVE:
            val = getattr(self, n)
            if ok(n) and not val > 0.0:
                out.append(f"{n} = {val!r}{_u(n)} must be > 0")
        for n, lo, hi in (("k_munk", 0.0, 1.0), ("t_prop", 0.0, 0.99), ("w_a", 0.0, 2.0),
                          ("S_ratio", 0.0, 1.0), ("B_over_W", 0.5, 1.5), ("k_U", 0.0, 100.0),
                          ("k_Q", 0.0, 1.0)):
            val = getattr(self, n)
            if ok(n) and not lo <= val <= hi:
                out.append(f"{n} = {val!r}{_u(n)} must be in [{lo:g}, {hi:g}]")
        if ok("delta_max_r") and self.delta_max_r >= math.pi / 2:
            out.append(f"delta_max_r = {self.delta_max_r!r} rad must be < pi/2 (fins stall long before)")
        if ok("delta_max_s") and self.delta_max_s >= math.pi / 2:
            out.append(f"delta_max_s = {self.delta_max_s!r} rad must be < pi/2 (fins stall long before)")
        if ok("z_g") and not 0.0 <= self.z_g < 0.5 * self.diam:
            out.append(f"z_g = {self.z_g!r} m must be in [0, diam/2) (the CG inside the hull, at or below "
                       f"the CB, else the vehicle has no roll and pitch stability)")
        for n in ("x_r", "x_s"):
            val = getattr(self, n)
            if ok(n) and ok("L") and not -self.L <= val < 0.0:
                out.append(f"{n} = {val!r} m must be in [-L, 0) (fins aft of the CO)")
        if ok("KT_max") and not 0.0 <= self.KT_max < self.KT_0:
            out.append(f"KT_max = {self.KT_max!r} must be in [0, KT_0) (thrust falls with J_a)")
        if ok("KQ_max") and not 0.0 <= self.KQ_max < self.KQ_0:
            out.append(f"KQ_max = {self.KQ_max!r} must be in [0, KQ_0) (torque falls with J_a)")
        if not out:
            # positive definiteness of the two coupled 2x2 blocks
            m, zg = self.m, self.z_g
            d_uq = (m + self.MA_11) * (self.Iy + m * zg * zg + self.MA_55) - (m * zg) ** 2
            d_vp = (m + self.MA_22) * (self.Ix + m * zg * zg + self.MA_44) - (m * zg) ** 2
            if not d_uq > 0.0:
                out.append(f"the surge-pitch block of M is singular (det = {d_uq!r}); lower z_g or raise Iy")
            if not d_vp > 0.0:
                out.append(f"the sway-roll block of M is singular (det = {d_vp!r}); lower z_g or raise Ix")
        return out

    def compile(self) -> "Compiled":
        """The constants the right-hand side needs, derived once."""
        p = self
        m, zg = p.m, p.z_g
        M11, M22, M33 = m + p.MA_11, m + p.MA_22, m + p.MA_33
        M44 = p.Ix + m * zg * zg + p.MA_44
        M55 = p.Iy + m * zg * zg + p.MA_55
        M66 = p.Iz + p.MA_66
        W = m * p.g
        Bf = p.B_over_W * W
        w_roll = math.sqrt(W * zg / M44) if zg > 0 else 0.0
        w_pitch = math.sqrt(W * zg / M55) if zg > 0 else 0.0
        muq = m * zg
        det_uq = M11 * M55 - muq * muq
        det_vp = M22 * M44 - muq * muq
        S = p.S_ratio * p.L * p.diam
        b = 0.5 * p.diam
        AR = p.diam ** 2 / S
        rhoD4 = p.rho * p.D_prop ** 4
        dx = p.L / 20.0
        x0 = -0.5 * p.L
        xs = [x0 + i * dx for i in range(21)]
        P0, P1, P2, P3 = [0.0], [0.0], [0.0], [0.0]
        for xi in xs:
            P0.append(P0[-1] + 1.0)
            P1.append(P1[-1] + xi)
            P2.append(P2[-1] + xi * xi)
            P3.append(P3[-1] + xi * xi * xi)
        return Compiled(
            m=m, zg=zg, Ixo=p.Ix + m * zg * zg, Iyo=p.Iy + m * zg * zg, Iz=p.Iz,
            A11=p.MA_11, A22=p.MA_22, A33=p.MA_33, A44=p.MA_44, A55=p.MA_55, A66=p.MA_66,
            k_munk=float(p.k_munk),
            iuu=M55 / det_uq, iuq=-muq / det_uq, iqq=M11 / det_uq,
            ivv=M44 / det_vp, ivp=muq / det_vp, ipp=M22 / det_vp,
            iww=1.0 / M33, irr=1.0 / M66,
            D11=M11 / p.T_surge, D22=M22 / p.T_sway, D33=M33 / p.T_heave,
            D44=M44 * 2.0 * p.zeta_roll * w_roll, D55=M55 * 2.0 * p.zeta_pitch * w_pitch,
            D66=M66 / p.T_yaw, k_U=p.k_U,
            WmB=W - Bf, Wzg=W * zg,
            qS=0.5 * p.rho * S, CD_0=p.Cd_hull * math.pi * b * b / S,
            CL_alpha=math.pi * AR / (1.0 + math.sqrt(1.0 + (AR / 2.0) ** 2)),
            k_ind=1.0 / (math.pi * p.e_oswald * AR),
            k_cf=0.5 * p.rho * p.diam * p.cd_2d * dx, cf_vertical=bool(p.crossflow_vertical),
            cf_x0=x0, cf_dx=dx, cf_P0=tuple(P0), cf_P1=tuple(P1), cf_P2=tuple(P2), cf_P3=tuple(P3),
            kT2=rhoD4 * p.KT_0, kT1=rhoD4 * (p.KT_max - p.KT_0) / p.J_max / p.D_prop,
            kQ2=p.k_Q * rhoD4 * p.D_prop * p.KQ_0,
            kQ1=p.k_Q * rhoD4 * p.D_prop * (p.KQ_max - p.KQ_0) / p.J_max / p.D_prop,
            thrust=1.0 - p.t_prop, w_a=p.w_a,
            c_r=0.5 * p.rho * p.A_r * p.CL_delta_r, c_s=0.5 * p.rho * p.A_s * p.CL_delta_s,
            x_r=p.x_r, x_s=p.x_s,
            dmax_r=p.delta_max_r, dmax_s=p.delta_max_s, n_max=p.n_max,
            iT_d=1.0 / p.T_delta, iT_n=1.0 / p.T_n,
        )


class Compiled(NamedTuple):
    """Derived constants of :class:`Remus100Params` (SI units; n in rpm).

    ``iuu, iuq, iqq`` and ``ivv, ivp, ipp`` are the inverses of the coupled
    2x2 blocks of M (surge-pitch, sway-roll); ``kT2 n^2 + kT1 V_a n`` is the
    forward thrust with n in rev/s, ``kQ2, kQ1`` the scaled roll torque;
    ``c_r, c_s`` are 1/2 rho A CL_delta of the fins; ``cf_P*`` prefix sums of
    x_i^k over the 21 cross-flow strips.
    """

    m: float
    zg: float
    Ixo: float
    Iyo: float
    Iz: float
    A11: float
    A22: float
    A33: float
    A44: float
    A55: float
    A66: float
    k_munk: float
    iuu: float
    iuq: float
    iqq: float
    ivv: float
    ivp: float
    ipp: float
    iww: float
    irr: float
    D11: float
    D22: float
    D33: float
    D44: float
    D55: float
    D66: float
    k_U: float
    WmB: float
    Wzg: float
    qS: float
    CD_0: float
    CL_alpha: float
    k_ind: float
    k_cf: float
    cf_vertical: bool
    cf_x0: float
    cf_dx: float
    cf_P0: tuple
    cf_P1: tuple
    cf_P2: tuple
    cf_P3: tuple
    kT2: float
    kT1: float
    kQ2: float
    kQ1: float
    thrust: float
    w_a: float
    c_r: float
    c_s: float
    x_r: float
    x_s: float
    dmax_r: float
    dmax_s: float
    n_max: float
    iT_d: float
    iT_n: float


#: Fossen's REMUS 100 (defaults).
REMUS100 = Remus100Params()
PARAM_NAMES = tuple(f.name for f in fields(Remus100Params))


# --------------------------------------------------------------------------- effects

def crossflow(a: float, b: float, c: Compiled) -> tuple[float, float]:
    """Cross-flow strip sums ``(F, G)`` with ``F = -k_cf sum_i |f_i| f_i`` and
    ``G = -k_cf sum_i x_i |f_i| f_i``, ``f_i = a + b x_i`` over the 21 strips
    ``x_i = -L/2 + i L/20`` (PVS ``crossFlowDrag``), in closed form.

    With ``a = v_r, b = r``: F is the sway force [N], G the yaw moment [N.m].
    The strips split where f changes sign; on each side the sums of f^2 and
    x f^2 follow from the prefix sums of 1, x, x^2, x^3.
    """
    P0, P1, P2, P3 = c.cf_P0, c.cf_P1, c.cf_P2, c.cf_P3
    if b == 0.0:
        k = 0
        s_lo, s_hi = 0.0, (1.0 if a > 0.0 else -1.0)
    else:
        tk = (-a / b - c.cf_x0) / c.cf_dx
        # NaN (a state gone non-finite) takes the first branch: int() of it would raise
        k = 0 if not tk > 0.0 else (21 if tk >= 21.0 else int(math.ceil(tk)))
        s_hi = 1.0 if b > 0.0 else -1.0
        s_lo = -s_hi
    aa, ab2, bb = a * a, 2.0 * a * b, b * b
    n_lo, x_lo, x2_lo, x3_lo = P0[k], P1[k], P2[k], P3[k]
    n_hi, x_hi, x2_hi, x3_hi = P0[21] - n_lo, P1[21] - x_lo, P2[21] - x2_lo, P3[21] - x3_lo
    F = s_lo * (aa * n_lo + ab2 * x_lo + bb * x2_lo) + s_hi * (aa * n_hi + ab2 * x_hi + bb * x2_hi)
    G = s_lo * (aa * x_lo + ab2 * x2_lo + bb * x3_lo) + s_hi * (aa * x_hi + ab2 * x2_hi + bb * x3_hi)
    k_cf = c.k_cf
    return -k_cf * F, -k_cf * G


def propeller(n: float, Va: float, c: Compiled) -> tuple[float, float]:
    """Open-water thrust [N] and (scaled) roll torque [N.m] at ``n`` [rpm] and
    advance speed ``Va`` [m/s], before the thrust deduction."""
    nr = n / 60.0
    if nr > 0.0:
        return c.kT2 * nr * nr + c.kT1 * Va * nr, c.kQ2 * nr * nr + c.kQ1 * Va * nr
    return c.kT2 * nr * abs(nr), c.kQ2 * nr * abs(nr)


def actuator_forces(n: float, dr: float, ds: float, ur: float, vr: float, wr: float,
                    c: Compiled) -> tuple[float, float, float, float, float, float]:
    """Actuator wrench (X, Y, Z, K, M, N) [N, N.m] at the actuator states
    ``n`` [rpm], ``dr``, ``ds`` [rad] and the velocity through the water."""
    uu = ur * ur
    U_rh2 = uu + vr * vr
    U_rv2 = uu + wr * wr
    Va = c.w_a * math.sqrt(U_rh2 + wr * wr)
    Xp, Kp = propeller(n, Va, c)
    Yr = -c.c_r * U_rh2 * dr
    Zs = -c.c_s * U_rv2 * ds
    X = c.thrust * Xp + Yr * dr + Zs * ds      # fin drag -1/2 rho U^2 A CL delta^2 = Y_r delta_r
    return X, Yr, Zs, Kp, -c.x_s * Zs, c.x_r * Yr


def current_body(x: Sequence[float], cx: float, cy: float, cz: float) -> tuple[float, float, float]:
    """The inertial current rotated into the body frame, R^T v_c [m/s]."""
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = quat_to_rot(x[3], x[4], x[5], x[6])
    return (r11 * cx + r21 * cy + r31 * cz, r12 * cx + r22 * cy + r32 * cz, r13 * cx + r23 * cy + r33 * cz)


def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


# --------------------------------------------------------------------------- right-hand side

def rhs(t: float, x: Sequence[float], U: Sequence[float], c: Compiled) -> tuple[float, ...]:
    """Right-hand side ``dx/dt`` of the module's equations; pure, never mutates.

    Parameters
    ----------
    t : float
        Time in s (time-invariant; kept for the signature).
    x : sequence of 16 floats
        State, see the module docstring.
    U : sequence of 12 floats
        Commands, wave wrench and inertial current, see the module docstring.
    c : Compiled
        :meth:`Remus100Params.compile`.
    """
    (m, zg, Ixo, Iyo, Iz, A11, A22, A33, A44, A55, A66, k_munk, iuu, iuq, iqq, ivv, ivp, ipp, iww, irr, D11,
     D22, D33, D44, D55, D66, k_U, WmB, Wzg, qS, CD_0, CL_alpha, k_ind, k_cf, cf_vertical, cf_x0, cf_dx,
     cf_P0, cf_P1, cf_P2, cf_P3, kT2, kT1, kQ2, kQ1, thrust, w_a, c_r, c_s, x_r, x_s, dmax_r, dmax_s, n_max,
     iT_d, iT_n) = c
    _, _, _, q0, q1, q2, q3, u, v, w, p, q, r, n, dr, ds = x
    n_c, dr_c, ds_c, Xw, Yw, Zw, Kw, Mw, Nw, cx, cy, cz = U
    # R(q), body to inertial
    q00, q11, q22, q33 = q0 * q0, q1 * q1, q2 * q2, q3 * q3
    q01, q02, q03, q12, q13, q23 = q0 * q1, q0 * q2, q0 * q3, q1 * q2, q1 * q3, q2 * q3
    r11, r12, r13 = q00 + q11 - q22 - q33, 2.0 * (q12 - q03), 2.0 * (q13 + q02)
    r21, r22, r23 = 2.0 * (q12 + q03), q00 - q11 + q22 - q33, 2.0 * (q23 - q01)
    r31, r32, r33 = 2.0 * (q13 - q02), 2.0 * (q23 + q01), q00 - q11 - q22 + q33
    # current in the body frame (full R^T) and velocity through the water
    ucb = r11 * cx + r21 * cy + r31 * cz
    vcb = r12 * cx + r22 * cy + r32 * cz
    wcb = r13 * cx + r23 * cy + r33 * cz
    ur, vr, wr = u - ucb, v - vcb, w - wcb
    uu, vv, ww = ur * ur, vr * vr, wr * wr
    U_r2 = uu + vv + ww
    U_r = math.sqrt(U_r2)
    # actuators: propeller and fins at their (lagged) states
    Va = w_a * U_r
    nr = n / 60.0
    if nr > 0.0:
        Xp = kT2 * nr * nr + kT1 * Va * nr
        Kp = kQ2 * nr * nr + kQ1 * Va * nr
    else:
        Xp = kT2 * nr * abs(nr)
        Kp = kQ2 * nr * abs(nr)
    U_rh2 = uu + vv
    U_rv2 = uu + ww
    Yr = -c_r * U_rh2 * dr
    Zs = -c_s * U_rv2 * ds
    X = thrust * Xp + Yr * dr + Zs * ds + Xw
    Y = Yr + Yw
    Z = Zs + Zw
    K = Kp + Kw
    M = -x_s * Zs + Mw
    N = x_r * Yr + Nw
    # body lift and drag
    if U_r2 > 0.0:
        alpha = math.atan2(wr, ur)
        Uxz = math.sqrt(uu + ww)
        ca, sa = (ur / Uxz, wr / Uxz) if Uxz > 0.0 else (1.0, 0.0)
        CL = CL_alpha * alpha
        qS = qS * U_r2
        F_drag = qS * (CD_0 + k_ind * CL * CL)
        F_lift = qS * CL
        X += -ca * F_drag + sa * F_lift
        Z += -sa * F_drag - ca * F_lift
    # cross-flow drag
    Ycf, Ncf = crossflow(vr, r, c)
    Y += Ycf
    N += Ncf
    if cf_vertical:
        Zcf, Gcf = crossflow(wr, -q, c)       # local heave velocity w_r - x q
        Z += Zcf
        M -= Gcf                              # moment of Z at x about y: -x Z
    # linear damping
    e = math.exp(-k_U * U_r)
    X -= D11 * e * ur
    Y -= D22 * e * vr
    Z -= D33 * wr
    K -= D44 * p
    M -= D55 * q
    N -= D66 * r
    # rigid-body Coriolis C_RB(nu_r) nu_r from the momentum M_RB nu_r (r_g = (0, 0, z_g))
    a1, a2, a3 = m * (ur + q * zg), m * (vr - p * zg), m * wr
    b1, b2, b3 = -m * zg * vr + Ixo * p, m * zg * ur + Iyo * q, Iz * r
    X -= q * a3 - r * a2
    Y -= r * a1 - p * a3
    Z -= p * a2 - q * a1
    K -= (vr * a3 - wr * a2) + (q * b3 - r * b2)
    M -= (wr * a1 - ur * a3) + (r * b1 - p * b3)
    N -= (ur * a2 - vr * a1) + (p * b2 - q * b1)
    # added-mass Coriolis C_A(nu_r) nu_r, Munk terms scaled by k_munk
    km = k_munk
    X -= km * (A33 * wr * q - A22 * vr * r)
    Y -= -A33 * wr * p + km * A11 * ur * r
    Z -= A22 * vr * p - km * A11 * ur * q
    K -= (A33 - A22) * vr * wr + (A66 - A55) * q * r
    M -= km * (A11 - A33) * ur * wr + (A44 - A66) * p * r
    N -= km * (A22 - A11) * ur * vr + (A55 - A44) * p * q
    # hydrostatics: (W - B) k and W r_g x k, k = R^T e_3 = (r31, r32, r33)
    X += WmB * r31
    Y += WmB * r32
    Z += WmB * r33
    K -= Wzg * r32
    M += Wzg * r31
    # nu_r' = M^-1 (...); nu' = nu_r' - nu_2 x (R^T v_c)
    return (
        r11 * u + r12 * v + r13 * w,
        r21 * u + r22 * v + r23 * w,
        r31 * u + r32 * v + r33 * w,
        0.5 * (-q1 * p - q2 * q - q3 * r),
        0.5 * (q0 * p + q2 * r - q3 * q),
        0.5 * (q0 * q - q1 * r + q3 * p),
        0.5 * (q0 * r + q1 * q - q2 * p),
        iuu * X + iuq * M - (q * wcb - r * vcb),
        ivv * Y + ivp * K - (r * ucb - p * wcb),
        iww * Z - (p * vcb - q * ucb),
        ivp * Y + ipp * K,
        iuq * X + iqq * M,
        irr * N,
        (_clamp(n_c, n_max) - n) * iT_n,
        (_clamp(dr_c, dmax_r) - dr) * iT_d,
        (_clamp(ds_c, dmax_s) - ds) * iT_d,
    )


# --------------------------------------------------------------------------- integration

#: One classical RK4 step of :func:`rhs` with ``U`` held, then the quaternion
#: renormalized (a projection back onto the unit sphere): ``rk4_step(t, x, U, c, h)``.
rk4_step = integrate.rk4_unit_quaternion(rhs, N_STATE)
substeps = integrate.substeps


def advance(t: float, x: Sequence[float], U: Sequence[float], c: Compiled,
            h: float, h_int: float) -> tuple[float, ...]:
    """Integrate ``[t, t + h]`` with equal RK4 substeps of at most ``h_int``,
    landing exactly on ``t + h``; ``U`` is held (zero-order hold)."""
    return integrate.advance(rk4_step, t, x, U, c, h, h_int)


def initial_state(pos: Sequence[float], R: Sequence[float], nu: Sequence[float],
                  act: Sequence[float]) -> tuple[float, ...]:
    """State from position (3), row-major R (9), velocities over ground (6)
    and actuator states (n [rpm], delta_r, delta_s [rad])."""
    return tuple(float(a) for a in pos) + rot_to_quat(R) + tuple(float(a) for a in nu) + \
        tuple(float(a) for a in act)


def rotation(x: Sequence[float]) -> tuple[float, ...]:
    """Row-major R of a state vector."""
    return quat_to_rot(x[3], x[4], x[5], x[6])


def relative_velocity(x: Sequence[float], U: Sequence[float]) -> tuple[float, float, float]:
    """Velocity through the water (u_r, v_r, w_r) [m/s] at state ``x`` with
    the current of ``U``."""
    ucb, vcb, wcb = current_body(x, U[9], U[10], U[11])
    return x[7] - ucb, x[8] - vcb, x[9] - wcb


def actuator_state_problems(n0: float, dr0: float, ds0: float, c: Compiled | Remus100Params) -> list[str]:
    """Initial actuator states outside the amplitude limits."""
    p = c if isinstance(c, Remus100Params) else None
    n_max = p.n_max if p else c.n_max
    dmr = p.delta_max_r if p else c.dmax_r
    dms = p.delta_max_s if p else c.dmax_s
    out = []
    if not abs(n0) <= n_max:
        out.append(f"n0 = {n0!r} rpm must be within +-n_max = {n_max!r} rpm")
    if not abs(dr0) <= dmr:
        out.append(f"delta_r0 = {dr0!r} rad must be within +-delta_max_r = {dmr!r} rad")
    if not abs(ds0) <= dms:
        out.append(f"delta_s0 = {ds0!r} rad must be within +-delta_max_s = {dms!r} rad")
    return out
