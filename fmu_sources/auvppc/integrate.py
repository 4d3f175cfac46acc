"""Fixed-step RK4 with a unit quaternion, and the substeps that cover one communication step.

One classical RK4 step of ``xdot = rhs(t, x, U, par)`` with ``U`` held,
followed by a projection of the quaternion ``x[3:7]`` back onto the unit
sphere, is what both plants (:mod:`auvppc.plant`, :mod:`auvppc.remus100`)
integrate; :func:`advance` covers ``[t, t + h]`` with :func:`substeps` equal
steps of at most ``h_int`` that land exactly on ``t + h``.  The floating-point
operations and their order are fixed (the paper figures are compared bit for
bit): ``x + h k`` per entry, ``x + h/6 (k1 + 2 (k2 + k3) + k4)`` per entry, ``h / 6`` once.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

State = tuple[float, ...]
Rhs = Callable[[float, Sequence[float], Sequence[float], Any], Sequence[float]]
Step = Callable[[float, Sequence[float], Sequence[float], Any, float], State]


def rk4_unit_quaternion(rhs: Rhs, n: int) -> Step:
    """``step(t, x, U, par, h)``: one classical RK4 step of ``rhs`` over ``n`` states with ``U``
    held, then ``x[3:7]`` (a quaternion) renormalized.

    The step is generated once per ``(rhs, n)`` as Python source unrolled over the ``n``
    entries (the stages ``x + h k``, the combination ``x + h/6 (k1 + 2 (k2 + k3) + k4)``
    and the renormalization in one function, every entry a local): the same floating-point
    operations in the same order as the loop over the entries it replaces, about 20 % less
    time per step outside ``rhs`` (``benchmarks/fmu_step.py``, "core").

    Parameters
    ----------
    rhs : callable
        Pure right-hand side ``rhs(t, x, U, par) -> xdot`` (``n`` floats).
    n : int
        State size (at least 7); ``x[3:7]`` must be the unit quaternion.
    """
    if not (isinstance(n, int) and n >= 7):
        raise ValueError(f"rk4_unit_quaternion: n = {n!r} must be an int >= 7 (x[3:7] is the quaternion)")

    def ks(j: int) -> str:
        return ", ".join(f"k{j}_{i}" for i in range(n))

    def stage(j: int, hv: str) -> str:
        return ", ".join(f"x{i} + {hv} * k{j}_{i}" for i in range(n))

    lines = [
        "def step(t, x, U, par, h):",
        "    hh = 0.5 * h",
        "    " + ", ".join(f"x{i}" for i in range(n)) + ", = x",
        f"    {ks(1)}, = rhs(t, x, U, par)",
        f"    {ks(2)}, = rhs(t + hh, ({stage(1, 'hh')},), U, par)",
        f"    {ks(3)}, = rhs(t + hh, ({stage(2, 'hh')},), U, par)",
        f"    {ks(4)}, = rhs(t + h, ({stage(3, 'h')},), U, par)",
        "    h6 = h / 6.0",
        *(f"    y{i} = x{i} + h6 * (k1_{i} + 2.0 * (k2_{i} + k3_{i}) + k4_{i})" for i in range(n)),
        "    s = 1.0 / sqrt(y3 * y3 + y4 * y4 + y5 * y5 + y6 * y6)",
        "    return (y0, y1, y2, y3 * s, y4 * s, y5 * s, y6 * s, " + ", ".join(f"y{i}" for i in range(7, n)) + ",)",
    ]
    name = f"{getattr(rhs, '__module__', '')}.{getattr(rhs, '__name__', 'rhs')}"
    ns: dict[str, Any] = {"rhs": rhs, "sqrt": math.sqrt}
    exec(compile("\n".join(lines) + "\n", f"<auvppc.integrate.rk4 {name} {n}>", "exec"), ns)
    step = ns["step"]
    step.__doc__ = f"One classical RK4 step of {name} ({n} states) with U held, then the quaternion x[3:7] renormalized."
    return step


def substeps(h: float, h_int: float) -> int:
    """Number of equal substeps of at most ``h_int`` that cover ``h``.

    A relative slack of 1e-9 keeps h = h_int (up to rounding) one substep.
    """
    n = math.ceil(h / h_int * (1.0 - 1e-9))  # an int (OverflowError for inf, ValueError for NaN)
    return n if n > 1 else 1  # max(1, n), without the builtin's per-call argument parsing


def advance(step: Step, t: float, x: Sequence[float], U: Sequence[float], par: Any,
            h: float, h_int: float) -> State:
    """Integrate ``[t, t + h]`` with :func:`substeps` equal calls of ``step``, landing
    exactly on ``t + h``; ``U`` is held constant (zero-order hold)."""
    n = substeps(h, h_int)
    if n == 1:  # the usual step (h <= h_int): the loop's one call, the same arguments (t + 0 * dt is t + 0.0, h / 1 is h)
        return step(t + 0.0, x, U, par, h)
    dt = h / n
    for i in range(n):
        x = step(t + i * dt, x, U, par, dt)
    return x
