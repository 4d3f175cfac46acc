"""Performance functions and the funnel transformation of the PPC scheme.

Exponential performance function (Sec. II-A)::

    rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf

Transformation used by eqs. (15)-(16) and (23)::

    T(xi) = ln((1 + xi) / (1 - xi)),   defined for |xi| < 1.

Normalized errors, eqs. (17)-(18)::

    xi_d = (e_d - (rho_d + rho_low)/2) / ((rho_d - rho_low)/2)
    xi_o = e_o / rho_o,   xi_t = e_t / rho_t,   xi_u = (u - u_d) / rho_u, ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Where a saturated normalized error is held, just inside the funnel:
#: |xi| <= XI_SAT, so that |T(xi)| <= ln((2 - 1e-3) / 1e-3) = 7.6.  Our choice.
XI_SAT = 1.0 - 1e-3


@dataclass(frozen=True)
class PerformanceFunction:
    """rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf."""

    rho_0: float
    rho_inf: float
    l: float

    def __call__(self, t: float) -> float:
        return (self.rho_0 - self.rho_inf) * math.exp(-self.l * t) + self.rho_inf

    def bounds(self) -> tuple[float, float]:
        """(min, max) of rho over t >= 0 (monotone between rho_0 and rho_inf)."""
        return (min(self.rho_0, self.rho_inf), max(self.rho_0, self.rho_inf))


def T(xi: float) -> float:
    """ln((1 + xi) / (1 - xi)); raises ValueError outside (-1, 1)."""
    if not -1.0 < xi < 1.0:
        raise ValueError(f"T(xi) needs |xi| < 1, got xi = {xi!r}")
    return math.log((1.0 + xi) / (1.0 - xi))


def xi_d(e_d: float, rho_d: float, rho_low: float) -> float:
    """Normalized distance error of eq. (17)."""
    half = 0.5 * (rho_d - rho_low)
    return (e_d - (rho_d + rho_low) * 0.5) / half


def saturate(xi: float) -> float:
    """Clamp ``xi`` into [-XI_SAT, XI_SAT]."""
    if xi > XI_SAT:
        return XI_SAT
    if xi < -XI_SAT:
        return -XI_SAT
    return xi
