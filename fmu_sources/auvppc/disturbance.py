"""Ocean disturbances: an inertial current delta_v(t) of eq. (3) and body
wave wrenches d_u ... d_r of eqs. (5)-(10).

Current::

    delta_v(t) = (V + dV(t)) * Rz(dpsi(t)) c_hat,   V = |c0|, c_hat = c0 / V

where ``c0`` is the constant current (default (0, -2.5, 0) m/s, paper
Sec. V) and ``dV``, ``dpsi`` are optional first-order Gauss-Markov drifts of
speed and direction (off by default), advanced exactly over each step::

    s_{k+1} = s_k exp(-h/T) + sigma sqrt(1 - exp(-2h/T)) n_k,  n_k ~ N(0, 1)

Waves: per DOF j in (X, Y, Z, K, M, N), ``n_sines`` sinusoids::

    d_j(t) = g_j * sum_i a_ji sin(w_ji t + phi_ji)

with ``a ~ U[amp_min, amp_max]``, ``w ~ U[freq_min, freq_max]`` in rad/s
(the paper gives [0.01, 0.1] without a unit; we read rad/s) and
``phi ~ U[0, 2 pi)``.

Draws (the contract that an independent implementation must follow)::

    rng = random.Random(seed)
    for j in X, Y, Z, K, M, N:
        for i in range(n_sines):
            a = rng.uniform(amp_min, amp_max)
            w = rng.uniform(freq_min, freq_max)
            phi = rng.uniform(0.0, 2 pi)

and the Gauss-Markov drift uses its own ``random.Random(seed + 7919)``, one
``gauss(0, 1)`` for speed and then one for direction per step.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from .checks import field_type_problems

WAVE_DOFS = ("X", "Y", "Z", "K", "M", "N")
GM_SEED_OFFSET = 7919
#: Most sinusoids per DOF (our choice): :func:`waves` costs 6 n_sines sines per call, about
#: 60 us per step at this bound (n_sines = 10**6 would take seconds per step).
N_SINES_MAX = 100
#: Seeds are FMI Integers >= 0 (our choice: one seed, one draw, whatever the host).
SEED_MIN, SEED_MAX = 0, 2 ** 31 - 1


@dataclass(frozen=True)
class DisturbanceParams:
    """Current and wave parameters (defaults: paper Sec. V)."""

    current_x: float = 0.0      # m/s, paper
    current_y: float = -2.5     # m/s, paper
    current_z: float = 0.0      # m/s, paper
    gm_speed_sigma: float = 0.0     # m/s, stationary std of dV; 0 = off
    gm_dir_sigma: float = 0.0       # rad, stationary std of dpsi; 0 = off
    gm_tau: float = 100.0           # s, correlation time of both drifts, our choice
    n_sines: int = 3                # paper
    amp_min: float = 0.1            # N or N.m, paper
    amp_max: float = 1.0            # N or N.m, paper
    freq_min: float = 0.01          # rad/s, paper (unit not stated there)
    freq_max: float = 0.1           # rad/s, paper
    gain_X: float = 1.0
    gain_Y: float = 1.0
    gain_Z: float = 1.0
    gain_K: float = 1.0
    gain_M: float = 1.0
    gain_N: float = 1.0
    seed: int = 1

    def problems(self) -> list[str]:
        out = field_type_problems(self, integers=("n_sines", "seed"))
        if out:
            return out
        if self.n_sines < 0:
            out.append(f"n_sines = {self.n_sines} must be >= 0")
        elif self.n_sines > N_SINES_MAX:
            out.append(f"n_sines = {self.n_sines} must be <= {N_SINES_MAX} (the cost grows as 6 n_sines sines "
                       f"per step)")
        if not SEED_MIN <= self.seed <= SEED_MAX:
            out.append(f"seed = {self.seed} must be in [{SEED_MIN}, {SEED_MAX}] (a non-negative FMI Integer)")
        if not self.amp_min <= self.amp_max:
            out.append(f"amp_min = {self.amp_min!r} must be <= amp_max = {self.amp_max!r}")
        if not self.freq_min <= self.freq_max:
            out.append(f"freq_min = {self.freq_min!r} must be <= freq_max = {self.freq_max!r}")
        if self.freq_min < 0:
            out.append(f"freq_min = {self.freq_min!r} must be >= 0 rad/s")
        for name in ("gm_speed_sigma", "gm_dir_sigma"):
            if getattr(self, name) < 0:
                out.append(f"{name} = {getattr(self, name)!r} must be >= 0 (0 turns the drift off)")
        if not self.gm_tau > 0:
            out.append(f"gm_tau = {self.gm_tau!r} must be > 0 s")
        return out

    def gains(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, f"gain_{d}")) for d in WAVE_DOFS)


def draw_waves(params: DisturbanceParams) -> tuple[tuple[tuple[float, float, float], ...], ...]:
    """Per DOF (X..N), a tuple of ``(amplitude, omega, phase)`` triples,
    amplitude already multiplied by the DOF's gain."""
    rng = random.Random(params.seed)
    gains = params.gains()
    out = []
    for j in range(len(WAVE_DOFS)):
        sines = []
        for _ in range(params.n_sines):
            a = rng.uniform(params.amp_min, params.amp_max)
            w = rng.uniform(params.freq_min, params.freq_max)
            phi = rng.uniform(0.0, 2.0 * math.pi)
            sines.append((gains[j] * a, w, phi))
        out.append(tuple(sines))
    return tuple(out)


def waves(t: float, table) -> tuple[float, ...]:
    """Wave wrench (X, Y, Z, K, M, N) at time ``t`` from :func:`draw_waves`."""
    sin = math.sin
    out = []
    for dof in table:  # plain loops: a comprehension is a function call per DOF
        acc = 0  # the additions of sum(), in its order: 0 + x_0 + x_1 + ... (int 0 for no sines)
        for a, w, phi in dof:
            acc = acc + a * sin(w * t + phi)
        out.append(acc)
    return tuple(out)


class CurrentDrift:
    """First-order Gauss-Markov drift of current speed and direction.

    Holds its own state and RNG; :meth:`advance` moves it over one step.
    """

    def __init__(self, params: DisturbanceParams):
        self.params = params
        self.rng = random.Random(params.seed + GM_SEED_OFFSET)
        self.dV = 0.0
        self.dpsi = 0.0
        # the params are frozen: whether the drift is on is known once (read twice per step)
        self._active = params.gm_speed_sigma > 0.0 or params.gm_dir_sigma > 0.0

    @property
    def active(self) -> bool:
        return self._active

    def advance(self, h: float) -> None:
        if not self._active:
            return
        P = self.params
        a = math.exp(-h / P.gm_tau)
        b = math.sqrt(max(0.0, 1.0 - a * a))
        self.dV = self.dV * a + P.gm_speed_sigma * b * self.rng.gauss(0.0, 1.0)
        self.dpsi = self.dpsi * a + P.gm_dir_sigma * b * self.rng.gauss(0.0, 1.0)

    def current(self) -> tuple[float, float, float]:
        P = self.params
        cx, cy, cz = P.current_x, P.current_y, P.current_z
        if not self._active:
            return (cx, cy, cz)
        V = math.sqrt(cx * cx + cy * cy + cz * cz)
        if V == 0.0:
            return (cx, cy, cz)
        s = (V + self.dV) / V
        c, sn = math.cos(self.dpsi), math.sin(self.dpsi)
        return (s * (c * cx - sn * cy), s * (sn * cx + c * cy), s * cz)

    def get_state(self):
        return (self.dV, self.dpsi, self.rng.getstate())

    def set_state(self, state) -> None:
        self.dV, self.dpsi, rs = state
        self.rng.setstate(rs)
