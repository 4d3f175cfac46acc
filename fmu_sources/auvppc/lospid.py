"""A conventional baseline: LOS guidance and PID loops tuned by pole placement.

The controller sees exactly what the PPC law (:mod:`auvppc.control`) sees:
the position p, the rotation R = [n o t] (body to inertial), the actuated
velocities u, q, r and the desired position p_d(t); no v, w, p and no
derivative of the reference.  Unlike PPC it uses model knowledge: its gains
come from pole placement on a nominal model.  The defaults are the
215-kg torpedo of :data:`auvppc.vehicle.TORPEDO_215`; the project's tuning
rule (``cosim.compare.tuning.lospid_rule``, docs/baseline.md) derives the nominal
model, poles and limits of any other vehicle, and gives these defaults on
the torpedo.

It is a sampled controller: evaluated at t_k on the inputs at t_k, the
wrench held over [t_k, t_k + h]; its filter and integrators advance by
forward Euler over the step (:meth:`LosPidLaw.advance`).

1. Reference velocity estimate (a filtered backward difference of p_d)::

       f_k  = (p_d(t_k) - p_d(t_{k-1})) / (t_k - t_{k-1})
       vh_k = vh_{k-1} + a_k (f_k - vh_{k-1}),   a_k = dt / (T_f + dt)

   the backward-Euler form of T_f vh' = p_d' - vh (stable for any step), with
   vh = 0 at the first sample (nothing is known of p_d' then).

2. Kinematic guidance: a commanded inertial velocity with PI action on the
   position error e = p_d - p (z is its integral, z' = e)::

       v_c = vh + k_e e + k_z z

   If the attitude and surge loops were ideal (p' = v_c + delta, delta a
   constant current) the error would obey z'' + k_e z' + k_z z = -delta: a
   unit mass with no damping and no spring, so Fossen's pole placement
   (below, m = 1, d = k = 0, applied to z) gives k_z = w_p^2 and
   k_e = 2 zeta_p w_p, and z learns the current: k_z z -> -delta.

   LOS reading: v_c points from p to the look-ahead point
   p_los = p_d + (vh + k_z z) / k_e, i.e. pure pursuit of a point that leads
   p_d by the look-ahead time 1/k_e along the estimated reference velocity
   (look-ahead distance Delta = |vh| / k_e) and is shifted by the integral
   correction (the role of the integral in Fossen's ALOS).  The LOS direction
   is d = v_c / |v_c| (d = n if v_c = 0), its elevation clipped to
   +-theta_max.  Anti-windup: z is frozen while the speed command is
   saturated, and |k_z z| <= v_int_max.

3. Surge speed loop.  The desired surge speed is the along-axis part of the
   commanded velocity, saturated, and slowed while the vehicle turns::

       u_d = sat(n . v_c, u_min, u_max) (max(b_n, 0))^turn_slowdown
       n . v_c = n.(vh + k_z z) + k_e (e . n)

   (a reference speed plus a gain times the along-track error e . n;
   b_n = n . d is the cosine of the angle from n to the LOS direction).  The
   slow-down (cos^2 by default; our choice) is what lets the nominal vehicle
   turn before it is fast: without it, the full thrust takes it to 5 m/s
   within a second of the paper's start, 45 deg off its course, where the
   Munk moment (m_u - m_v) u v exceeds the 760 N m torque limit and it
   tumbles.  At steady state b_n = 1 - O(1e-7): no effect.  Then
   X = -(Kp_u e_u + Ki_u I_u), e_u = u - u_d, I_u' = e_u.  On the nominal
   surge model m_u u' - X_u u = X this gives
   m_u s^2 + (Kp_u - X_u) s + Ki_u; placing it at w_u, zeta_u is Fossen's
   formula for the integrated speed error x = I_u (the along-axis position
   of the vehicle relative to a virtual point moving at u_d):
   Ki_u = m_u w_u^2 (Fossen's Kp) and Kp_u = 2 zeta_u w_u m_u + X_u
   (Fossen's Kd); Fossen's third gain (on the integral of x) is not used.

4. Attitude errors, from R without Euler angles.  With b = R^T d, the LOS
   direction in body axes (b_n, b_o, b_t)::

       e_psi   = atan2(-b_o, b_n)                  yaw-plane error (about t)
       e_theta = atan2( b_t, hypot(b_n, b_o))      elevation error (about o)

   At zero roll they are ssa(psi - psi_d) and theta - theta_d.  They never
   use psi or theta of R, so they do not care about roll (the unactuated
   roll drifts freely here) nor about pitch +-90 deg: the only degenerate
   direction is d = +-t (straight "up" in body axes), where e_psi = 0 and
   e_theta = +-pi/2 turns n toward d.  The signs follow n' = r o - q t
   (docs/facts.md §1): r must follow b_o and q oppose b_t.  For
   display, ``psi_d = atan2(d_y, d_x)`` and
   ``theta_d = atan2(-d_z, hypot(d_x, d_y))`` (ZYX; psi_d is arbitrary
   when d is vertical, which the elevation clip prevents).

5. Attitude PID at wrench level, Fossen's ``PIDpolePlacement`` on the
   nominal decoupled models m_q theta'' - M_q theta' = M and
   m_r psi'' - N_r psi' = N (spring k = 0)::

       Kp = m w^2 - k,   Kd = 2 zeta w m - d,   Ki = w Kp / 10
       M = -(Kp_q e_theta + Kd_q q + Ki_q I_theta),   I_theta' = e_theta
       N = -(Kp_r e_psi   + Kd_r r + Ki_r I_psi),     I_psi'   = e_psi

   with d = -M_q, -N_r > 0; the derivative acts on the measured rate (no
   derivative kick from the LOS angles).  The nominal model ignores the
   Munk moments and the coupling through sway and heave: that is the model
   error a conventional design lives with.

6. Saturation and anti-windup.  |X| <= X_max, |M| <= M_max, |N| <= N_max;
   each loop's integrator is frozen while its output is saturated in the
   direction the error drives it (conditional integration), and clamped so
   that its own term never exceeds the limit.

State (a tuple, saved whole in the FMU state)::

    (t_prev, pdx, pdy, pdz, vhx, vhy, vhz, zx, zy, zz, I_u, I_theta, I_psi, started)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .checks import field_type_problems

#: index of each entry of the state tuple (see the module docstring)
STATE_NAMES = ("t_prev", "pd_x", "pd_y", "pd_z", "vh_x", "vh_y", "vh_z", "z_x", "z_y", "z_z",
               "I_u", "I_theta", "I_psi", "started")
#: the diagnostics of :meth:`LosPidLaw.evaluate`, in order
DIAG_NAMES = ("e_d", "e_o", "e_t", "e_psi", "e_theta", "e_u", "psi_d", "theta_d", "u_d",
              "vh_x", "vh_y", "vh_z", "vi_x", "vi_y", "vi_z", "sat_X", "sat_M", "sat_N")


def pid_pole_placement(m: float, d: float, k: float, wn: float, zeta: float) -> tuple[float, float, float]:
    """Fossen's PID pole placement for ``m x'' + d x' + k x = tau``.

    Parameters
    ----------
    m : float
        Mass or inertia, in kg or kg m^2 (> 0).
    d : float
        Linear damping coefficient, positive for a dissipative system (kg/s
        or kg m^2/s); the SNAME derivative is -d (X_u = -d).
    k : float
        Spring coefficient (N/m or N m/rad); 0 here.
    wn : float
        Natural frequency of the closed loop, rad/s (> 0).
    zeta : float
        Relative damping ratio (> 0).

    Returns
    -------
    (Kp, Kd, Ki)
        ``Kp = m wn^2 - k``, ``Kd = 2 zeta wn m - d``, ``Ki = wn Kp / 10``
        (Fossen 2021, Sec. 15.3; PythonVehicleSimulator ``PIDpolePlacement``).
    """
    Kp = m * wn * wn - k
    Kd = 2.0 * zeta * wn * m - d
    return Kp, Kd, wn / 10.0 * Kp


@dataclass(frozen=True)
class LosPidParams:
    """Design parameters of the baseline: a nominal model, closed-loop poles
    and limits.  The gains follow from them (:meth:`gains`); nothing here
    is tuned per scenario.

    Sources: the nominal model is :data:`auvppc.vehicle.TORPEDO_215`
    (docs/facts.md §3); the poles and limits are the tuning rule's
    output on that vehicle and the paper's mission (``cosim.compare.tuning.lospid_rule``,
    ``docs/baseline.md``), which sets all of them for other vehicles.
    """

    # nominal model: the 215-kg torpedo, auvppc.vehicle.TORPEDO_215 (docs/facts.md §3)
    m_u: float = 215.0      # kg, surge inertia with added mass
    X_u: float = -70.0      # kg/s, linear surge damping
    m_q: float = 80.0       # kg m^2, pitch inertia with added mass
    M_q: float = -50.0      # kg m^2/s, linear pitch damping
    m_r: float = 80.0       # kg m^2, yaw inertia with added mass
    N_r: float = -50.0      # kg m^2/s, linear yaw damping
    # closed-loop poles, our choice, tuned once on the nominal vehicle (docs/baseline.md):
    # attitude: the smallest integer wn for which the nominal *coupled* sway-yaw (heave-pitch)
    # linear model, Munk moment included, keeps every mode but the sway (heave) mode at
    # zeta >= 0.7 for all u in [0, u_max]; wn = 7 gives 0.63, wn = 2 is unstable above 3 m/s
    wn_q: float = 8.0       # rad/s, pitch loop -> Kp_q = 5120 N m/rad, Kd_q = 1230 N m s/rad, Ki_q = 4096
    zeta_q: float = 1.0     # 1, critical damping (Fossen's usual choice)
    wn_r: float = 8.0       # rad/s, yaw loop -> Kp_r = 5120, Kd_r = 1230, Ki_r = 4096 (same units)
    zeta_r: float = 1.0     # 1
    # position loop: a third of the slowest nominal attitude pole at the design speed
    # (|-2.14 +- 0.46j| = 2.19 rad/s at u = 4.32 m/s, the paper's helix through its current)
    wn_p: float = 0.7       # rad/s -> k_e = 1.4 1/s, k_z = 0.49 1/s^2
    zeta_p: float = 1.0     # 1
    # surge speed loop: faster than the position loop, slower than the attitude loops
    wn_u: float = 2.0       # rad/s -> Kp_u = 790 N s/m, Ki_u = 860 N/m
    zeta_u: float = 1.0     # 1
    # estimator and guidance limits (our choice)
    T_f: float = 0.1        # s, time constant of the reference-velocity filter
    u_min: float = 0.0      # m/s, smallest desired surge speed (no reversing)
    u_max: float = 6.0      # m/s, largest desired surge speed (the helix needs 4.32 through the water)
    theta_max: float = 1.3  # rad, largest LOS elevation (74.5 deg; the helix needs 47 deg)
    v_int_max: float = 4.0  # m/s, bound of the integral correction |k_z z| (the current it can learn)
    turn_slowdown: float = 2.0  # 1, u_d is scaled by cos(angle from n to d)^turn_slowdown (0 = off)
    # actuator limits: the largest wrench PPC's saturated law can give, k T(XI_SAT) with
    # T(XI_SAT) = ln(1.999/0.001) = 7.6 (auvppc.funnel), so neither controller gets more
    # actuator than the other; with 400 N m the yaw loop loses to the Munk moment and diverges
    X_max: float = 3800.0   # N, PPC: k_u = 500 N -> 3800 N
    M_max: float = 760.0    # N m, PPC: k_q = 100 N m -> 760 N m
    N_max: float = 760.0    # N m, PPC: k_r = 100 N m -> 760 N m

    def problems(self) -> list[str]:
        """Problems with the parameters; empty if none."""
        out = field_type_problems(self)
        if out:
            return out
        for name in ("m_u", "m_q", "m_r"):
            if not getattr(self, name) > 0:
                out.append(f"{name} = {getattr(self, name)!r} must be > 0 (a nominal mass or inertia)")
        for name in ("X_u", "M_q", "N_r"):
            if not getattr(self, name) <= 0:
                out.append(f"{name} = {getattr(self, name)!r} must be <= 0 (nominal linear damping)")
        for name in ("wn_p", "zeta_p", "wn_u", "zeta_u", "wn_q", "zeta_q", "wn_r", "zeta_r",
                     "X_max", "M_max", "N_max", "v_int_max"):
            if not getattr(self, name) > 0:
                out.append(f"{name} = {getattr(self, name)!r} must be > 0")
        if not self.turn_slowdown >= 0:
            out.append(f"turn_slowdown = {self.turn_slowdown!r} must be >= 0 (0 = no slowing in turns)")
        if not self.T_f >= 0:
            out.append(f"T_f = {self.T_f!r} s must be >= 0 (0 = unfiltered difference)")
        if not 0 < self.theta_max < 0.5 * math.pi:
            out.append(f"theta_max = {self.theta_max!r} rad must be in (0, pi/2): the LOS direction "
                       f"must not go vertical")
        if not 0 <= self.u_min < self.u_max:
            out.append(f"u_min = {self.u_min!r} and u_max = {self.u_max!r} m/s must satisfy 0 <= u_min < u_max")
        if out:
            return out
        g = self.gains()
        for name, val, fix in (("Kp_u", g.Kp_u, "raise wn_u or zeta_u (2 zeta_u wn_u m_u must exceed -X_u)"),
                               ("Kd_q", g.Kd_q, "raise wn_q or zeta_q (2 zeta_q wn_q m_q must exceed -M_q)"),
                               ("Kd_r", g.Kd_r, "raise wn_r or zeta_r (2 zeta_r wn_r m_r must exceed -N_r)")):
            if not val >= 0:
                out.append(f"pole placement gives {name} = {val:.4g} < 0 (the nominal damping alone is "
                           f"faster than the poles asked for); {fix}")
        return out

    def gains(self) -> "LosPidGains":
        """The gains, from Fossen's pole placement on the nominal model."""
        # position loop on z = int e: unit mass, no damping, no spring
        k_z, k_e, _ = pid_pole_placement(1.0, 0.0, 0.0, self.wn_p, self.zeta_p)
        # surge loop on x = int (u - u_d): Fossen's (Kp, Kd) become (Ki_u, Kp_u)
        Ki_u, Kp_u, _ = pid_pole_placement(self.m_u, -self.X_u, 0.0, self.wn_u, self.zeta_u)
        Kp_q, Kd_q, Ki_q = pid_pole_placement(self.m_q, -self.M_q, 0.0, self.wn_q, self.zeta_q)
        Kp_r, Kd_r, Ki_r = pid_pole_placement(self.m_r, -self.N_r, 0.0, self.wn_r, self.zeta_r)
        return LosPidGains(k_e, k_z, Kp_u, Ki_u, Kp_q, Kd_q, Ki_q, Kp_r, Kd_r, Ki_r)


@dataclass(frozen=True)
class LosPidGains:
    """Gains derived by :meth:`LosPidParams.gains` (never set directly)."""

    k_e: float    # 1/s, position error -> commanded velocity
    k_z: float    # 1/s^2, integral of the position error -> commanded velocity
    Kp_u: float   # N s/m, surge speed error -> X
    Ki_u: float   # N/m, integral of the surge speed error -> X
    Kp_q: float   # N m/rad
    Kd_q: float   # N m s/rad
    Ki_q: float   # N m/(rad s)
    Kp_r: float   # N m/rad
    Kd_r: float   # N m s/rad
    Ki_r: float   # N m/(rad s)


class LosPidLaw:
    """The baseline as two pure functions of an immutable state tuple:
    :meth:`evaluate` (outputs at t_k) and :meth:`advance` (state at t_k + h).
    """

    def __init__(self, params: LosPidParams):
        problems = params.problems()
        if problems:
            raise ValueError("LosPidLaw: " + "; ".join(problems))
        self.params = params
        self.g = params.gains()

    @staticmethod
    def initial_state(t0: float, ref: Sequence[float]) -> tuple:
        """State at the first sample t0: p_d(t0) known, its rate not."""
        return (float(t0), float(ref[0]), float(ref[1]), float(ref[2]),
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)

    def evaluate(self, s: tuple, t: float, x: float, y: float, z: float, R: Sequence[float],
                 u: float, q: float, r: float, xd: float, yd: float, zd: float) -> tuple:
        """Outputs at ``t`` on the inputs at ``t`` and the state ``s``; pure.

        ``R`` is row-major (R11, R12, ..., R33), positions in m, u in m/s,
        q and r in rad/s.  Returns ``(tau, diag, upd)``:

        - ``tau = (X, M, N)`` in N and N m, saturated;
        - ``diag``: :data:`DIAG_NAMES`, the errors (e_d, e_o, e_t exactly as
          PPC's eqs. (11)-(14), for comparison), the LOS angles, the speed
          command, the estimated reference velocity, the integral correction
          k_z z and three saturation flags;
        - ``upd``: what :meth:`advance` needs (private).
        """
        P, g = self.params, self.g
        t_prev, pdx, pdy, pdz, vx, vy, vz, zx, zy, zz, I_u, I_th, I_ps, started = s
        # 1. reference velocity estimate
        dt = t - t_prev
        if started and dt > 0.0:
            a = dt / (P.T_f + dt)
            vx += a * ((xd - pdx) / dt - vx)
            vy += a * ((yd - pdy) / dt - vy)
            vz += a * ((zd - pdz) / dt - vz)
        # 2. kinematic guidance
        ex, ey, ez = xd - x, yd - y, zd - z
        kz = g.k_z
        ix, iy, iz = kz * zx, kz * zy, kz * zz
        cx = vx + g.k_e * ex + ix
        cy = vy + g.k_e * ey + iy
        cz = vz + g.k_e * ez + iz
        n1, n2, n3 = R[0], R[3], R[6]
        o1, o2, o3 = R[1], R[4], R[7]
        t1, t2, t3 = R[2], R[5], R[8]
        c = math.sqrt(cx * cx + cy * cy + cz * cz)
        if c > 0.0:
            dx, dy, dz = cx / c, cy / c, cz / c
        else:
            dx, dy, dz = n1, n2, n3
        hor = math.hypot(dx, dy)
        smax = math.sin(P.theta_max)
        if abs(dz) > smax:   # clip the elevation, keep the azimuth (or the vehicle's, if d is vertical)
            if hor < 1e-12:   # d vertical: take the azimuth of n (or of x if n is vertical too)
                dx, dy, hor = (n1, n2, math.hypot(n1, n2)) if math.hypot(n1, n2) > 1e-12 else (1.0, 0.0, 1.0)
            k = math.cos(P.theta_max) / hor
            dx, dy = dx * k, dy * k
            dz = math.copysign(smax, dz)
            hor = math.hypot(dx, dy)
        psi_d = math.atan2(dy, dx)
        theta_d = math.atan2(-dz, hor)
        # 3. attitude errors in body axes
        b_n = n1 * dx + n2 * dy + n3 * dz
        b_o = o1 * dx + o2 * dy + o3 * dz
        b_t = t1 * dx + t2 * dy + t3 * dz
        e_ps = math.atan2(-b_o, b_n)
        e_th = math.atan2(b_t, math.hypot(b_n, b_o))
        # 4. surge speed command (slowed while turning) and loop
        u_raw = n1 * cx + n2 * cy + n3 * cz
        speed_sat = not P.u_min <= u_raw <= P.u_max
        u_d = _clamp(u_raw, P.u_min, P.u_max)
        if b_n < 1.0:
            u_d *= (0.0 if 0.0 > b_n else b_n) ** P.turn_slowdown  # max(b_n, 0.0), see _clamp
        e_u = u - u_d
        X_raw = -(g.Kp_u * e_u + g.Ki_u * I_u)
        X = _clamp(X_raw, -P.X_max, P.X_max)
        # 5. attitude PID
        M_raw = -(g.Kp_q * e_th + g.Kd_q * q + g.Ki_q * I_th)
        N_raw = -(g.Kp_r * e_ps + g.Kd_r * r + g.Ki_r * I_ps)
        M = _clamp(M_raw, -P.M_max, P.M_max)
        N = _clamp(N_raw, -P.N_max, P.N_max)
        # PPC's errors, for comparison
        e_d = math.sqrt(ex * ex + ey * ey + ez * ez)
        if e_d > 0.0:
            e_o = (ex * o1 + ey * o2 + ez * o3) / e_d
            e_t = (ex * t1 + ey * t2 + ez * t3) / e_d
        else:
            e_o = e_t = 0.0
        sat = (X != X_raw, M != M_raw, N != N_raw)
        diag = (e_d, e_o, e_t, e_ps, e_th, e_u, psi_d, theta_d, u_d, vx, vy, vz, ix, iy, iz) + sat
        upd = (t, xd, yd, zd, vx, vy, vz, ex, ey, ez, speed_sat, e_u, e_th, e_ps, X_raw, M_raw, N_raw)
        return (X, M, N), diag, upd

    def advance(self, s: tuple, out: tuple, h: float) -> tuple:
        """State at t + h after :meth:`evaluate` gave ``out`` at t (forward
        Euler of the integrators, with the anti-windup of the docstring)."""
        P, g = self.params, self.g
        _, _, _, _, _, _, _, zx, zy, zz, I_u, I_th, I_ps, _ = s
        t, xd, yd, zd, vx, vy, vz, ex, ey, ez, speed_sat, e_u, e_th, e_ps, X_raw, M_raw, N_raw = out[2]
        if not speed_sat:
            zx, zy, zz = zx + h * ex, zy + h * ey, zz + h * ez
            lim = P.v_int_max / g.k_z
            nz = math.sqrt(zx * zx + zy * zy + zz * zz)
            if nz > lim:
                f = lim / nz
                zx, zy, zz = zx * f, zy * f, zz * f
        I_u = _integrate(I_u, e_u, h, X_raw, P.X_max, g.Ki_u)
        I_th = _integrate(I_th, e_th, h, M_raw, P.M_max, g.Ki_q)
        I_ps = _integrate(I_ps, e_ps, h, N_raw, P.N_max, g.Ki_r)
        return (t, xd, yd, zd, vx, vy, vz, zx, zy, zz, I_u, I_th, I_ps, True)


def _clamp(x: float, lo: float, hi: float) -> float:
    """``min(max(x, lo), hi)`` by the builtins' own comparisons (``max(a, b)`` is ``b if b > a
    else a``, ``min(a, b)`` is ``b if b < a else a``), so the same result, NaN included, without
    the builtins' argument parsing on every call."""
    x = lo if lo > x else x
    return hi if hi < x else x


def _integrate(I: float, e: float, h: float, raw: float, lim: float, Ki: float) -> float:
    """Conditional integration of ``I' = e`` for an output ``-(... + Ki I)``
    limited to +-lim: frozen while the output is saturated and e drives it
    further (the output moves by -Ki h e), and clamped to |Ki I| <= lim."""
    if (raw > lim and e < 0.0) or (raw < -lim and e > 0.0):
        return I
    I += h * e
    if Ki > 0.0:
        cap = lim / Ki
        if I > cap:
            I = cap
        elif I < -cap:
            I = -cap
    return I


def closed_loop_problems(params: LosPidParams, R: Sequence[float], tol: float = 1e-6) -> list[str]:
    """Problems with the parameters or with the initial rotation input
    (orthonormal within ``tol``, det +1); empty if none."""
    out = params.problems()
    n = [R[0], R[3], R[6]]
    o = [R[1], R[4], R[7]]
    t = [R[2], R[5], R[8]]
    dot = lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]  # noqa: E731
    worst = max(abs(dot(n, n) - 1), abs(dot(o, o) - 1), abs(dot(t, t) - 1),
                abs(dot(n, o)), abs(dot(n, t)), abs(dot(o, t)))
    if not worst <= tol:
        out.append(f"initial pose.R11..pose.R33 is not orthonormal (largest deviation of R^T R from I: "
                   f"{worst:.3g} > {tol:g}); connect the plant's rotation matrix")
    else:
        det = (n[0] * (o[1] * t[2] - o[2] * t[1]) - o[0] * (n[1] * t[2] - n[2] * t[1])
               + t[0] * (n[1] * o[2] - n[2] * o[1]))
        if det < 0:
            out.append("initial pose.R11..pose.R33 has determinant -1 (a reflection, not a rotation); "
                       "use a proper rotation")
    return out
