"""Wrench allocation for the REMUS 100: (X, M, N) -> propeller speed and fin angles.

Inverts the actuator model of :mod:`auvppc.remus100` with the same
parameters (one source of truth, :class:`~auvppc.remus100.Remus100Params`)::

    N = x_r Y_r = -x_r c_r U_rh^2 delta_r        ->  delta_r = -N / (x_r c_r U_rh^2)
    M = -x_s Z_s = x_s c_s U_rv^2 delta_s        ->  delta_s =  M / (x_s c_s U_rv^2)
    X = (1 - t) T(n, V_a) - c_r U_rh^2 delta_r^2 - c_s U_rv^2 delta_s^2

with ``c = 1/2 rho A CL_delta``, ``U_rh^2 = u^2 + v^2``, ``U_rv^2 = u^2 +
w^2`` (measured velocity through the water), ``V_a = w_a |(u, v, w)|`` and
the thrust map ``T(n) = a n^2 - b V_a n`` for n > 0 [rev/s]
(``a = rho D^4 KT_0``, ``b = rho D^4 (KT_0 - KT_max) / (J_max D) > 0``),
``T(n) = -a n^2`` for n <= 0.  The fins are allocated first (their drag
is then part of the surge demand), the thrust last:

- ``T >= T_min = -(b V_a)^2 / (4 a)``: the larger root
  ``n = (b V_a + sqrt((b V_a)^2 + 4 a T)) / (2 a)`` (forward branch, the
  branch that is continuous through T = 0 and increasing in T);
- ``T < T_min``: reverse, ``n = -sqrt(-T / a)``.

Speed floor.  Fin lift goes as U^2: the exact inverse needs a fin angle
that grows as 1/U^2 and is infinite at rest.  The angles are therefore
computed with ``max(U^2, U_min^2)`` (default U_min = 0.5 m/s, our choice:
below it the rudder at 15 deg makes at most 0.18 N m, less than 10 % of
its authority at the 1.5 m/s cruise speed, so nothing is lost by not
asking; and it keeps the command bounded while the vehicle accelerates
from rest).  Every command is then saturated at the actuator limits, and
the expected wrench ``alloc.*`` is the forward model at the saturated
commands and the *measured* speed (not the floored one), so it is what
the actuators would give in steady state (the lags T_delta = 0.1 s,
T_n = 1 s are not inverted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .remus100 import REMUS100, Remus100Params


@dataclass(frozen=True)
class AllocatorParams:
    """Allocator settings; the vehicle model comes from ``vehicle``."""

    U_min: float = 0.5                       # m/s, speed floor of the fin inversion (our choice, see module)
    vehicle: Remus100Params = REMUS100       # the plant's parameters (one source of truth)

    def problems(self) -> list[str]:
        """Human-readable problems (what, which parameter, how to fix); empty if admissible."""
        out = []
        if not (isinstance(self.U_min, (int, float)) and not isinstance(self.U_min, bool)
                and math.isfinite(self.U_min) and self.U_min > 0.0):
            out.append(f"U_min = {self.U_min!r} m/s must be a finite number > 0 (the fin inversion "
                       f"divides by max(U, U_min)^2)")
        out += self.vehicle.problems()
        return out


class Allocation(NamedTuple):
    """Result of :func:`allocate` (commands, expected wrench, saturation flags)."""

    n: float          # rpm
    delta_r: float    # rad
    delta_s: float    # rad
    X: float          # N
    M: float          # N.m
    N: float          # N.m
    sat_n: bool
    sat_delta_r: bool
    sat_delta_s: bool


_tuple_new = tuple.__new__


class Allocator:
    """The inverse actuator model of one vehicle, constants derived once."""

    def __init__(self, params: AllocatorParams = AllocatorParams()):
        problems = params.problems()
        if problems:
            raise ValueError("allocator: " + "; ".join(problems))
        p = params.vehicle
        self.params = params
        self._c = p.compile()
        rhoD4 = p.rho * p.D_prop ** 4
        self._a = rhoD4 * p.KT_0                                   # N s^2
        self._b = rhoD4 * (p.KT_0 - p.KT_max) / (p.J_max * p.D_prop)  # N s^2 / m, > 0
        self._U2_min = params.U_min ** 2
        c = self._c
        # the constants of allocate(), read once here (an attribute of the compiled NamedTuple
        # costs a generic lookup per read); each product or negation is the one allocate() made
        # of them, so every result is bit-identical
        self._k = (c.x_r * c.c_r, c.x_s * c.c_s, c.dmax_r, c.dmax_s, -c.c_r, -c.c_s, c.w_a, c.thrust,
                   c.n_max, c.kT2, c.kT1, -c.x_s, c.x_r, self._U2_min)

    def thrust_command(self, T: float, Va: float) -> float:
        """Propeller speed [rpm] (unsaturated) whose open-water thrust at
        advance speed ``Va`` [m/s] is ``T`` [N], see the module docstring."""
        a, bV = self._a, self._b * Va
        disc = bV * bV + 4.0 * a * T
        if disc >= 0.0:
            return 60.0 * (bV + math.sqrt(disc)) / (2.0 * a)
        return -60.0 * math.sqrt(-T / a)

    def allocate(self, X: float, M: float, N: float, u: float, v: float = 0.0, w: float = 0.0) -> Allocation:
        """Commands for the wrench (X [N], M [N.m], N [N.m]) at the measured
        velocity through the water (u, v, w) [m/s]."""
        (xr_cr, xs_cs, dmax_r, dmax_s, neg_c_r, neg_c_s, w_a, thrust, n_max, kT2, kT1, neg_x_s, x_r,
         U2_min) = self._k
        U_rh2 = u * u + v * v
        U_rv2 = u * u + w * w
        # max(U2, U2_min) by the builtin's comparison (max(a, b) is b if b > a else a), without its
        # argument parsing: the same result, NaN included
        dr = -N / (xr_cr * (U2_min if U2_min > U_rh2 else U_rh2))
        ds = M / (xs_cs * (U2_min if U2_min > U_rv2 else U_rv2))
        sat_r = abs(dr) > dmax_r
        sat_s = abs(ds) > dmax_s
        if sat_r:
            dr = math.copysign(dmax_r, dr)
        if sat_s:
            ds = math.copysign(dmax_s, ds)
        Yr = neg_c_r * U_rh2 * dr
        Zs = neg_c_s * U_rv2 * ds
        X_fin = Yr * dr + Zs * ds
        Va = w_a * math.sqrt(U_rh2 + w * w)
        n = self.thrust_command((X - X_fin) / thrust, Va)
        sat_n = abs(n) > n_max
        if sat_n:
            n = math.copysign(n_max, n)
        nr = n / 60.0
        Tp = (kT2 * nr * nr + kT1 * Va * nr) if nr > 0.0 else kT2 * nr * abs(nr)
        # tuple.__new__ directly: what Allocation(...) does, without its Python-level __new__
        return _tuple_new(Allocation, (n, dr, ds, thrust * Tp + X_fin, neg_x_s * Zs, x_r * Yr,
                                       sat_n, sat_r, sat_s))
