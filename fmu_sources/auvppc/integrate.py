"""Fixed-step RK4 with a unit quaternion, and the substeps that cover one communication step.

One classical RK4 step of ``xdot = rhs(t, x, U, par)`` with ``U`` held,
followed by a projection of the quaternion ``x[3:7]`` back onto the unit
sphere, is what both plants (:mod:`auvppc.plant`, :mod:`auvppc.remus100`)
integrate; :func:`advance` covers ``[t, t + h]`` with :func:`substeps` equal
steps of at most ``h_int`` that land exactly on ``t + h``.  The floating-point
operations and their order are fixed (the paper figures are compared bit for
bit): ``x + h k`` per entry, ``k1 + 2 (k2 + k3) + k4`` per entry, ``h / 6``.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

State = tuple[float, ...]
Rhs = Callable[[float, Sequence[float], Sequence[float], Any], Sequence[float]]
Step = Callable[[float, Sequence[float], Sequence[float], Any, float], State]


def unrolled_axpy(n: int) -> Callable[[Sequence[float], Sequence[float], float], State]:
    """``axpy(x, k, h) = x + h k`` for ``n``-vectors, as one unrolled tuple expression.

    Generated once per state size: a generator or ``map`` over ``zip`` costs
    about 2.5 times as much per call, and an RK4 step calls it four times.
    """
    if not (isinstance(n, int) and n > 0):
        raise ValueError(f"unrolled_axpy: n = {n!r} must be a positive int (the state size)")
    xs = ", ".join(f"x{i}" for i in range(n))
    ks = ", ".join(f"k{i}" for i in range(n))
    terms = ", ".join(f"x{i} + h * k{i}" for i in range(n))
    src = f"def axpy(x, k, h):\n    {xs}, = x\n    {ks}, = k\n    return ({terms},)\n"
    ns: dict[str, Any] = {}
    exec(compile(src, f"<auvppc.integrate.axpy{n}>", "exec"), ns)
    axpy = ns["axpy"]
    axpy.__doc__ = f"x + h k for {n}-vectors, unrolled."
    return axpy


def rk4_unit_quaternion(rhs: Rhs, n: int) -> Step:
    """``step(t, x, U, par, h)``: one classical RK4 step of ``rhs`` over ``n`` states with ``U``
    held, then ``x[3:7]`` (a quaternion) renormalized.

    Parameters
    ----------
    rhs : callable
        Pure right-hand side ``rhs(t, x, U, par) -> xdot`` (``n`` floats).
    n : int
        State size; ``x[3:7]`` must be the unit quaternion.
    """
    axpy = unrolled_axpy(n)
    sqrt = math.sqrt

    def step(t: float, x: Sequence[float], U: Sequence[float], par: Any, h: float) -> State:
        hh = 0.5 * h
        k1 = rhs(t, x, U, par)
        k2 = rhs(t + hh, axpy(x, k1, hh), U, par)
        k3 = rhs(t + hh, axpy(x, k2, hh), U, par)
        k4 = rhs(t + h, axpy(x, k3, h), U, par)
        y = axpy(x, [a + 2.0 * (b + c) + d for a, b, c, d in zip(k1, k2, k3, k4)], h / 6.0)
        q0, q1, q2, q3 = y[3], y[4], y[5], y[6]
        s = 1.0 / sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        return y[:3] + (q0 * s, q1 * s, q2 * s, q3 * s) + y[7:]

    step.__doc__ = (f"One classical RK4 step of {getattr(rhs, '__module__', '')}.{getattr(rhs, '__name__', 'rhs')} "
                    f"({n} states) with U held, then the quaternion x[3:7] renormalized.")
    return step


def substeps(h: float, h_int: float) -> int:
    """Number of equal substeps of at most ``h_int`` that cover ``h``.

    A relative slack of 1e-9 keeps h = h_int (up to rounding) one substep.
    """
    return max(1, int(math.ceil(h / h_int * (1.0 - 1e-9))))


def advance(step: Step, t: float, x: Sequence[float], U: Sequence[float], par: Any,
            h: float, h_int: float) -> State:
    """Integrate ``[t, t + h]`` with :func:`substeps` equal calls of ``step``, landing
    exactly on ``t + h``; ``U`` is held constant (zero-order hold)."""
    n = substeps(h, h_int)
    dt = h / n
    for i in range(n):
        x = step(t + i * dt, x, U, par, dt)
    return x
