"""6-DOF plant of the underactuated torpedo AUV, eqs. (3)-(10) of the paper.

Kinematics (3)-(4)::

    p' = R v + delta_v(t)             (3)  inertial current delta_v
    R' = R S(w)                       (4)  integrated as q' = 0.5 q (x) (0, w)

Dynamics (5)-(10), diagonal inertia with added mass, linear damping::

    m_u u' = m_v v r - m_w w q + X_u u + X + d_u                   (5)
    m_v v' = m_w w p - m_u u r + Y_v v + d_v                       (6)
    m_w w' = m_u u q - m_v v p + Z_w w + d_w                       (7)
    m_p p' = (m_v - m_w) v w + (m_q - m_r) q r + K_p p + d_p       (8)
    m_q q' = (m_w - m_u) u w + (m_r - m_p) r p + M_q q + M + d_q   (9)
    m_r r' = (m_u - m_v) u v + (m_p - m_q) p q + N_r r + N + d_r   (10)

Eq. (9) of the paper prints ``m_uu``; the coefficient defined in its text
is m_wu = m_w - m_u, which is also the Munk moment of a slender body.

State vector ``x`` (13): ``(x, y, z, q0, q1, q2, q3, u, v, w, p, q, r)``.
Input vector ``U`` (12): ``(X, M, N, d_u, d_v, d_w, d_p, d_q, d_r,
delta_x, delta_y, delta_z)`` in N, N.m and m/s.  Parameter tuple ``par``
(12): :meth:`VehicleParams.as_tuple`.
"""

from __future__ import annotations

from typing import Sequence

from . import integrate
from .so3 import quat_to_rot, rot_to_quat

N_STATE = 13
N_INPUT = 12


def rhs(t: float, x: Sequence[float], U: Sequence[float], par: Sequence[float]) -> tuple[float, ...]:
    """Right-hand side ``dx/dt`` of eqs. (3)-(10); pure, never mutates.

    Parameters
    ----------
    t : float
        Time in s (the plant is time-invariant; kept for the signature).
    x : sequence of 13 floats
        State, see module docstring.
    U : sequence of 12 floats
        Control wrench, wave wrench and inertial current.
    par : sequence of 12 floats
        ``(m_u, m_v, m_w, m_p, m_q, m_r, X_u, Y_v, Z_w, K_p, M_q, N_r)``.
    """
    _, _, _, q0, q1, q2, q3, u, v, w, p, q, r = x
    X, M, N, du, dv, dw, dp, dq, dr, cx, cy, cz = U
    m_u, m_v, m_w, m_p, m_q, m_r, X_u, Y_v, Z_w, K_p, M_q, N_r = par
    # R v with R = R(q): v + 2 q0 (qv x v) + 2 qv x (qv x v)
    tx = 2.0 * (q2 * w - q3 * v)
    ty = 2.0 * (q3 * u - q1 * w)
    tz = 2.0 * (q1 * v - q2 * u)
    return (
        u + q0 * tx + (q2 * tz - q3 * ty) + cx,
        v + q0 * ty + (q3 * tx - q1 * tz) + cy,
        w + q0 * tz + (q1 * ty - q2 * tx) + cz,
        0.5 * (-q1 * p - q2 * q - q3 * r),
        0.5 * (q0 * p + q2 * r - q3 * q),
        0.5 * (q0 * q - q1 * r + q3 * p),
        0.5 * (q0 * r + q1 * q - q2 * p),
        (m_v * v * r - m_w * w * q + X_u * u + X + du) / m_u,
        (m_w * w * p - m_u * u * r + Y_v * v + dv) / m_v,
        (m_u * u * q - m_v * v * p + Z_w * w + dw) / m_w,
        ((m_v - m_w) * v * w + (m_q - m_r) * q * r + K_p * p + dp) / m_p,
        ((m_w - m_u) * u * w + (m_r - m_p) * r * p + M_q * q + M + dq) / m_q,
        ((m_u - m_v) * u * v + (m_p - m_q) * p * q + N_r * r + N + dr) / m_r,
    )


#: One classical RK4 step of :func:`rhs` with ``U`` held, then the quaternion
#: renormalized (a projection back onto the unit sphere): ``rk4_step(t, x, U, par, h)``.
rk4_step = integrate.rk4_unit_quaternion(rhs, N_STATE)
substeps = integrate.substeps


def advance(t: float, x: Sequence[float], U: Sequence[float], par: Sequence[float],
            h: float, h_int: float) -> tuple[float, ...]:
    """Integrate ``[t, t + h]`` with equal RK4 substeps of at most ``h_int``,
    landing exactly on ``t + h``; ``U`` is held constant (zero-order hold)."""
    return integrate.advance(rk4_step, t, x, U, par, h, h_int)


def initial_state(pos: Sequence[float], R: Sequence[float], nu: Sequence[float]) -> tuple[float, ...]:
    """State vector from position (3), row-major R (9) and velocities (6)."""
    return tuple(pos) + rot_to_quat(R) + tuple(nu)


def rotation(x: Sequence[float]) -> tuple[float, ...]:
    """Row-major R of a state vector."""
    return quat_to_rot(x[3], x[4], x[5], x[6])
