"""Desired trajectories p_d(t) (position only: the PPC law uses no derivative).

Helix (paper Sec. V with the defaults)::

    p_d(t) = c + radius (cos(w t + phase) e1 + sin(w t + phase) e2) + v_ax t a

where ``a`` is the unit axis, ``e1`` the start direction ``s`` made
orthogonal to ``a`` and normalized, and ``e2 = a x e1``.  With c = 0,
a = +y, s = -x, radius 50 m, w = 0.02 pi rad/s, v_ax = 0.15 pi m/s this is
x = -50 cos(0.02 pi t), y = 0.15 pi t, z = 50 sin(0.02 pi t).

Line: ``p_d(t) = c + v_ax t a``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .checks import field_type_problems

HELIX = 0
LINE = 1


@dataclass(frozen=True)
class TrajectoryParams:
    shape: int = HELIX           # 0 helix, 1 straight line
    center_x: float = 0.0        # m
    center_y: float = 0.0        # m
    center_z: float = 0.0        # m
    radius: float = 50.0         # m, paper
    omega: float = 0.02 * math.pi    # rad/s, paper
    phase: float = 0.0           # rad
    axial_speed: float = 0.15 * math.pi  # m/s, paper
    axis_x: float = 0.0
    axis_y: float = 1.0          # paper: the helix advances along +y
    axis_z: float = 0.0
    start_x: float = -1.0        # paper: x_d(0) = -50
    start_y: float = 0.0
    start_z: float = 0.0

    def problems(self) -> list[str]:
        out = field_type_problems(self, integers=("shape",))
        if not out and self.shape not in (HELIX, LINE):
            out.append(f"shape = {self.shape!r} must be 0 (helix) or 1 (line)")
        if out:
            return out
        if self.radius < 0:
            out.append(f"radius = {self.radius!r} must be >= 0 m")
        a = (self.axis_x, self.axis_y, self.axis_z)
        na = math.sqrt(sum(c * c for c in a))
        if na == 0.0:
            out.append("axis_x, axis_y, axis_z must not all be 0 (the helix axis / line direction)")
        elif self.shape == HELIX and self.radius > 0:
            s = (self.start_x, self.start_y, self.start_z)
            dot = sum(x * y for x, y in zip(s, a)) / na
            perp = [x - dot * y / na for x, y in zip(s, a)]
            if math.sqrt(sum(c * c for c in perp)) < 1e-9:
                out.append("start_x, start_y, start_z must not be parallel to the axis "
                           "(they give the direction of the radius at t = 0)")
        return out


class Trajectory:
    """Evaluates p_d(t) for a :class:`TrajectoryParams`."""

    def __init__(self, params: TrajectoryParams):
        P = params
        self.params = P
        na = math.sqrt(P.axis_x ** 2 + P.axis_y ** 2 + P.axis_z ** 2)
        a = (P.axis_x / na, P.axis_y / na, P.axis_z / na)
        s = (P.start_x, P.start_y, P.start_z)
        dot = sum(x * y for x, y in zip(s, a))
        e1 = [x - dot * y for x, y in zip(s, a)]
        n1 = math.sqrt(sum(c * c for c in e1)) or 1.0
        e1 = tuple(c / n1 for c in e1)
        e2 = (a[1] * e1[2] - a[2] * e1[1], a[2] * e1[0] - a[0] * e1[2], a[0] * e1[1] - a[1] * e1[0])
        self.c = (P.center_x, P.center_y, P.center_z)
        self.a, self.e1, self.e2 = a, e1, e2
        self.radius = P.radius if P.shape == HELIX else 0.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        P = self.params
        ph = P.omega * t + P.phase
        cr, sr = self.radius * math.cos(ph), self.radius * math.sin(ph)
        s = P.axial_speed * t
        c, a, e1, e2 = self.c, self.a, self.e1, self.e2
        return (c[0] + cr * e1[0] + sr * e2[0] + s * a[0],
                c[1] + cr * e1[1] + sr * e2[1] + s * a[1],
                c[2] + cr * e1[2] + sr * e2[2] + s * a[2])
