"""Model-free prescribed performance controller, eqs. (11)-(18) and (15)-(16).

Errors, eqs. (11)-(14), with ``o`` and ``t`` the 2nd and 3rd columns of R::

    e = p_d - p,  e_d = |e|,  e_o = (e . o) / e_d,  e_t = (e . t) / e_d

Kinematic law, eq. (15) (the signs of (15); eq. (19) of the paper swaps
gains and signs, a typo, see docs/facts.md §1)::

    u_d = k_d T(xi_d),   q_d = -k_t T(e_t / rho_t),   r_d = +k_o T(e_o / rho_o)

Dynamic law, eq. (16)::

    X = -k_u T((u - u_d)/rho_u),  M = -k_q T((q - q_d)/rho_q),
    N = -k_r T((r - r_d)/rho_r)

Only the pose, the actuated velocities u, q, r and the desired position are
used: no model parameter, no v, w, p, no derivative of the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .checks import field_type_problems
from .funnel import CHANNELS, XI_SAT, FunnelMonitor, PerformanceFunction  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class PpcParams:
    """Gains and performance functions of the PPC law.

    Defaults are the paper's Sec. V values with the two smallest corrections
    that make its own initial state admissible (docs/facts.md §1):

    - ``rho_o_0 = 0.8`` instead of 0.45: |e_o(0)| = 0.688 breaks condition b,
      and condition d (rho_o^2 + rho_t^2 < 1) caps rho_o(0) at 0.89;
    - ``rho_r_0 = 3`` instead of 2: then r_d(0) = -2.59 rad/s and condition
      c of the dynamic controller needs rho_r(0) > 2.59.
    """

    k_d: float = 5.0      # m/s, paper Sec. V
    k_o: float = 1.0      # rad/s, paper Sec. V
    k_t: float = 1.0      # rad/s, paper Sec. V
    k_u: float = 500.0    # N, paper Sec. V
    k_q: float = 100.0    # N.m, paper Sec. V
    k_r: float = 100.0    # N.m, paper Sec. V
    rho_d_0: float = 40.0   # m, paper
    rho_d_inf: float = 0.1  # m, paper
    l_d: float = 0.1        # 1/s, paper
    rho_o_0: float = 0.8    # 1, corrected (paper: 0.45)
    rho_o_inf: float = 0.01
    l_o: float = 1.0
    rho_t_0: float = 0.45
    rho_t_inf: float = 0.01
    l_t: float = 1.0
    rho_u_0: float = 2.0    # m/s, paper
    rho_u_inf: float = 0.1
    l_u: float = 1.0
    rho_q_0: float = 2.0    # rad/s, paper
    rho_q_inf: float = 0.1
    l_q: float = 1.0
    rho_r_0: float = 3.0    # rad/s, corrected (paper: 2)
    rho_r_inf: float = 0.1
    l_r: float = 1.0
    rho_low: float = 0.05   # m, paper (underline rho_d)

    def funnel(self, ch: str) -> PerformanceFunction:
        """Performance function of channel ``ch`` in d, o, t, u, q, r."""
        return PerformanceFunction(getattr(self, f"rho_{ch}_0"), getattr(self, f"rho_{ch}_inf"),
                                   getattr(self, f"l_{ch}"))

    def problems(self) -> list[str]:
        """Problems with the parameters alone (no state needed); empty if none."""
        out = field_type_problems(self)
        if out:
            return out
        for ch in CHANNELS:
            k = getattr(self, f"k_{ch}")
            if not k > 0:
                out.append(f"k_{ch} = {k!r} must be > 0 (positive control gain, Sec. IV-A)")
            for suffix in ("0", "inf"):
                val = getattr(self, f"rho_{ch}_{suffix}")
                if not val > 0:
                    out.append(f"rho_{ch}_{suffix} = {val!r} must be > 0 (performance functions are positive)")
            lam = getattr(self, f"l_{ch}")
            if not lam >= 0:
                out.append(f"l_{ch} = {lam!r} must be >= 0 (a decaying or constant funnel)")
        if not self.rho_low > 0:
            out.append(f"rho_low = {self.rho_low!r} must be > 0 (it keeps e_d away from 0)")
        for suffix in ("0", "inf"):
            val = getattr(self, f"rho_d_{suffix}")
            if not val > self.rho_low:
                out.append(f"condition a of Sec. IV-A fails: rho_d_{suffix} = {val!r} must exceed "
                           f"rho_low = {self.rho_low!r}")
        for ch, cond in (("o", "b"), ("t", "c")):
            val = getattr(self, f"rho_{ch}_0")
            if not val < 1:
                out.append(f"condition {cond} of Sec. IV-A fails: rho_{ch}_0 = {val!r} must be < 1")
        if self.l_o < 0 or self.l_t < 0:
            return out  # reported above; rho_o, rho_t grow without bound (and exp overflows)
        peak = self.peak_orientation_sum()
        if not peak < 1:
            cap = math.sqrt(max(0.0, 1.0 - self.rho_t_0 ** 2))
            out.append(f"condition d of Sec. IV-A fails: max_t rho_o^2 + rho_t^2 = {peak:.4g} must be < 1; "
                       f"with rho_t_0 = {self.rho_t_0:g}, use rho_o_0 < {cap:.3f}")
        return out

    def peak_orientation_sum(self) -> float:
        """max over t >= 0 of rho_o(t)^2 + rho_t(t)^2 (condition d).

        Both functions are exponentials, so the sum is smooth; its maximum is
        found on t = 0, t -> inf and a dense logarithmic grid in between.
        """
        fo, ft = self.funnel("o"), self.funnel("t")
        lmax = max(self.l_o, self.l_t, 1e-12)
        best = max(fo.rho_0 ** 2 + ft.rho_0 ** 2, fo.rho_inf ** 2 + ft.rho_inf ** 2)
        for i in range(400):
            t = 1e-3 / lmax * 10.0 ** (i * 8.0 / 399)
            best = max(best, fo(t) ** 2 + ft(t) ** 2)
        return best


def errors(x: float, y: float, z: float, R: Sequence[float],
           xd: float, yd: float, zd: float) -> tuple[float, float, float, float]:
    """(e_d, e_o, e_t, cos theta_n) of eqs. (11)-(14).

    ``cos theta_n = (e . n) / e_d`` is the heading of Assumption 1b.  At
    e_d = 0 the directions are undefined and 0 is returned for them.
    """
    ex, ey, ez = xd - x, yd - y, zd - z
    e_d = math.sqrt(ex * ex + ey * ey + ez * ez)
    if e_d == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    inv = 1.0 / e_d
    e_o = (ex * R[1] + ey * R[4] + ez * R[7]) * inv
    e_t = (ex * R[2] + ey * R[5] + ez * R[8]) * inv
    c_n = (ex * R[0] + ey * R[3] + ez * R[6]) * inv
    return e_d, e_o, e_t, c_n


def _outside(xi: float, ch: str, violated: list[str]) -> float:
    """+-XI_SAT for an ``xi`` with |xi| >= 1 (or NaN), with ``ch`` appended to ``violated``: the
    law's saturated value where ``xi`` itself is used inside the funnel (``evaluate`` calls this
    only then, so the common case costs one comparison, no call)."""
    violated.append(ch)
    return XI_SAT if xi > 0 else -XI_SAT


class PpcLaw:
    """Evaluates eqs. (15)-(16) at one instant.

    :meth:`evaluate` returns ``(tau, err, cmd, xi, rho, violated)`` with

    - ``tau = (X, M, N)`` in N, N.m;
    - ``err = (e_d, e_o, e_t)``;
    - ``cmd = (u_d, q_d, r_d)``;
    - ``xi``: normalized errors (d, o, t, u, q, r), *before* saturation;
    - ``rho``: performance functions (d, o, t, u, q, r) at ``t``;
    - ``violated``: tuple of the channel names whose |xi| >= 1.  Those xi are
      saturated to +-XI_SAT for the law itself, so the output stays finite.
    """

    def __init__(self, params: PpcParams):
        self.params = params
        P = params
        self._k = (P.k_d, P.k_o, P.k_t, P.k_u, P.k_q, P.k_r)
        self._f = tuple((getattr(P, f"rho_{c}_0") - getattr(P, f"rho_{c}_inf"),
                         getattr(P, f"rho_{c}_inf"), getattr(P, f"l_{c}")) for c in CHANNELS)
        self._rho_low = P.rho_low

    def rho(self, t: float) -> tuple[float, ...]:
        """All six performance functions at ``t``."""
        exp = math.exp
        return tuple([a * exp(-lam * t) + b for a, b, lam in self._f])

    def evaluate(self, t: float, x: float, y: float, z: float, R: Sequence[float],
                 u: float, q: float, r: float, xd: float, yd: float, zd: float):
        log = math.log
        k_d, k_o, k_t, k_u, k_q, k_r = self._k
        # self.rho(t), inlined (the same operations): this runs once per step
        exp = math.exp
        (ad, bd, ld), (ao, bo, lo), (at, bt, lt), (au, bu, lu), (aq, bq, lq), (ar, br, lr) = self._f
        rd, ro, rt = ad * exp(-ld * t) + bd, ao * exp(-lo * t) + bo, at * exp(-lt * t) + bt
        ru, rq, rr = au * exp(-lu * t) + bu, aq * exp(-lq * t) + bq, ar * exp(-lr * t) + br
        low = self._rho_low
        e_d, e_o, e_t, _ = errors(x, y, z, R, xd, yd, zd)
        xd_ = (e_d - 0.5 * (rd + low)) / (0.5 * (rd - low))
        xo = e_o / ro
        xt = e_t / rt
        violated = []
        # s_c = xi_c inside the funnel, else saturated (and c recorded) by _outside
        s_d = xd_ if -1.0 < xd_ < 1.0 else _outside(xd_, "d", violated)
        s_o = xo if -1.0 < xo < 1.0 else _outside(xo, "o", violated)
        s_t = xt if -1.0 < xt < 1.0 else _outside(xt, "t", violated)
        u_d = k_d * log((1.0 + s_d) / (1.0 - s_d))
        q_d = -k_t * log((1.0 + s_t) / (1.0 - s_t))
        r_d = k_o * log((1.0 + s_o) / (1.0 - s_o))
        xu = (u - u_d) / ru
        xq = (q - q_d) / rq
        xr = (r - r_d) / rr
        s_u = xu if -1.0 < xu < 1.0 else _outside(xu, "u", violated)
        s_q = xq if -1.0 < xq < 1.0 else _outside(xq, "q", violated)
        s_r = xr if -1.0 < xr < 1.0 else _outside(xr, "r", violated)
        X = -k_u * log((1.0 + s_u) / (1.0 - s_u))
        M = -k_q * log((1.0 + s_q) / (1.0 - s_q))
        N = -k_r * log((1.0 + s_r) / (1.0 - s_r))
        return ((X, M, N), (e_d, e_o, e_t), (u_d, q_d, r_d),
                (xd_, xo, xt, xu, xq, xr), (rd, ro, rt, ru, rq, rr), tuple(violated))


def admissibility_problems(params: PpcParams, pos: Sequence[float], R: Sequence[float],
                           uqr: Sequence[float], ref: Sequence[float]) -> list[str]:
    """Check Assumption 1 and conditions a-d (kinematic) and a-c (dynamic)
    of Sec. IV-A at t = 0.

    Each problem names the condition and the smallest (or largest) value of a
    performance function that would satisfy it.  Returns [] if admissible.
    """
    out = params.problems()
    if out:
        return out
    P = params
    e_d, e_o, e_t, c_n = errors(pos[0], pos[1], pos[2], R, ref[0], ref[1], ref[2])
    if not e_d > P.rho_low:
        out.append(f"Assumption 1a fails: e_d(0) = {e_d:.4g} m must exceed rho_low = {P.rho_low:g} m; "
                   f"start the vehicle farther from the reference or lower rho_low")
    if not c_n > 0.0:
        ang = math.degrees(math.acos(max(-1.0, min(1.0, c_n))))
        out.append(f"Assumption 1b fails: the heading angle theta_n(0) = {ang:.1f} deg must be below 90 deg "
                   f"(the surge axis must point toward the reference); turn R0 toward the reference")
    if not e_d < P.rho_d_0:
        out.append(f"condition a of Sec. IV-A fails: rho_d_0 must exceed e_d(0) = {e_d:.4g} m "
                   f"(it is {P.rho_d_0:g})")
    if not abs(e_o) < P.rho_o_0:
        out.append(f"condition b of Sec. IV-A fails: rho_o_0 must exceed |e_o(0)| = {abs(e_o):.3f} "
                   f"(it is {P.rho_o_0:g})")
    if not abs(e_t) < P.rho_t_0:
        out.append(f"condition c of Sec. IV-A fails: rho_t_0 must exceed |e_t(0)| = {abs(e_t):.3f} "
                   f"(it is {P.rho_t_0:g})")
    if out:
        return out  # the desired velocities are undefined: stop here
    law = PpcLaw(P)
    _, _, (u_d, q_d, r_d), _, _, _ = law.evaluate(0.0, pos[0], pos[1], pos[2], R, uqr[0], uqr[1], uqr[2],
                                                  ref[0], ref[1], ref[2])
    for ch, cond, val, des, unit in (("u", "a", uqr[0], u_d, "m/s"), ("q", "b", uqr[1], q_d, "rad/s"),
                                     ("r", "c", uqr[2], r_d, "rad/s")):
        gap = abs(val - des)
        rho0 = getattr(P, f"rho_{ch}_0")
        if not gap < rho0:
            out.append(f"condition {cond} of the dynamic controller (Sec. IV-A) fails: rho_{ch}_0 must exceed "
                       f"|{ch}(0) - {ch}_d(0)| = {gap:.3f} {unit} (it is {rho0:g})")
    return out
