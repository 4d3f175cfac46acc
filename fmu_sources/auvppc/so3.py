"""Rotations: unit quaternions and rotation matrices (no Euler singularities).

``R = [n o t]`` maps body to inertial coordinates; its columns are the body
axes n (surge), o (transverse), t (vertical) in the inertial frame.  Matrices
are row-major 9-tuples ``(R11, R12, R13, R21, ..., R33)``.  Quaternions are
``(q0, q1, q2, q3)`` with scalar first, Hamilton convention, so that
``R(q)`` maps body to inertial and ``dq/dt = 0.5 q (x) (0, w)`` reproduces
eq. (4), ``dR/dt = R S(w)``.
"""

from __future__ import annotations

import math
from typing import Sequence

Mat9 = tuple  # row-major 3x3


def quat_to_rot(q0: float, q1: float, q2: float, q3: float) -> tuple[float, ...]:
    """Rotation matrix of a unit quaternion, row-major 9-tuple."""
    q00, q11, q22, q33 = q0 * q0, q1 * q1, q2 * q2, q3 * q3
    q01, q02, q03 = q0 * q1, q0 * q2, q0 * q3
    q12, q13, q23 = q1 * q2, q1 * q3, q2 * q3
    return (
        q00 + q11 - q22 - q33, 2.0 * (q12 - q03), 2.0 * (q13 + q02),
        2.0 * (q12 + q03), q00 - q11 + q22 - q33, 2.0 * (q23 - q01),
        2.0 * (q13 - q02), 2.0 * (q23 + q01), q00 - q11 - q22 + q33,
    )


def rot_to_quat(R: Sequence[float]) -> tuple[float, float, float, float]:
    """Unit quaternion of a rotation matrix (Shepperd's method), q0 >= 0."""
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = R
    tr = r11 + r22 + r33
    if tr >= r11 and tr >= r22 and tr >= r33:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = (0.25 * s, (r32 - r23) / s, (r13 - r31) / s, (r21 - r12) / s)
    elif r11 >= r22 and r11 >= r33:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r22 - r33, 0.0))
        q = ((r32 - r23) / s, 0.25 * s, (r12 + r21) / s, (r13 + r31) / s)
    elif r22 >= r33:
        s = 2.0 * math.sqrt(max(1.0 + r22 - r11 - r33, 0.0))
        q = ((r13 - r31) / s, (r12 + r21) / s, 0.25 * s, (r23 + r32) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + r33 - r11 - r22, 0.0))
        q = ((r21 - r12) / s, (r13 + r31) / s, (r23 + r32) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[0] < 0.0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)


def orthonormality_error(R: Sequence[float]) -> float:
    """max |R^T R - I| over all entries."""
    err = 0.0
    for i in range(3):
        for j in range(3):
            s = R[i] * R[j] + R[3 + i] * R[3 + j] + R[6 + i] * R[6 + j]
            err = max(err, abs(s - (1.0 if i == j else 0.0)))
    return err


def det3(R: Sequence[float]) -> float:
    """Determinant of a row-major 3x3 matrix."""
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = R
    return (r11 * (r22 * r33 - r23 * r32) - r12 * (r21 * r33 - r23 * r31)
            + r13 * (r21 * r32 - r22 * r31))


def rotation_problem(R: Sequence[float], tol: float = 1e-6, name: str = "R0") -> str | None:
    """Why ``R`` is not a proper rotation, or None if it is one.

    ``R`` must be orthonormal within ``tol`` (max entry of |R^T R - I|) and
    have determinant +1 (within ``tol``).
    """
    if len(R) != 9 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in R):
        return f"{name} must be 9 finite numbers (row-major), got {list(R)!r}"
    err = orthonormality_error(R)
    det = det3(R)
    if err > tol:
        return (f"{name} is not orthonormal: max |R^T R - I| = {err:.3g} > {tol:g}; "
                f"give a proper rotation matrix, e.g. [[0,-1,0],[1,0,0],[0,0,1]] (yaw +90 deg)")
    if abs(det - 1.0) > tol:
        return (f"{name} has determinant {det:.6g}, not +1 (it is a reflection, not a rotation); "
                f"e.g. the paper's [0 1 0; 1 0 0; 0 0 1] is improper: use "
                f"[[0,-1,0],[1,0,0],[0,0,1]] (yaw +90 deg) or [[0,1,0],[1,0,0],[0,0,-1]]")
    return None


def rot_to_euler_zyx(R: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX convention, for display only.

    Singular at pitch = +-90 deg (only the angles are; the state is not).
    """
    r11, _, _, r21, _, _, r31, r32, r33 = R
    s = -r31
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    return math.atan2(r32, r33), math.asin(s), math.atan2(r21, r11)


def euler_zyx_to_rot(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """Row-major R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    )
