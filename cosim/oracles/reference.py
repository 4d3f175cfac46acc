"""Continuous-time reference of the whole closed loop (verification oracle).

Why one module of about 1,000 lines: it is the independent second writing of
the paper's equations, and its value is that it shares nothing with the core.
One self-contained file (configuration, sources, plant, law, solver), whose
imports a test checks, keeps that independence auditable at a glance; about
half of it is this docstring and the parameter documentation.

A monolithic numpy/scipy model of plant, PPC law, waves, current and desired
trajectory, integrated with :func:`scipy.integrate.solve_ivp` at tight
tolerances.  It is a second, independent writing of the equations of the
source paper: it imports nothing from ``auvppc`` or ``fmu_sources``, uses a
rotation *matrix* state where the FMU plant uses a quaternion, and evaluates
the controller continuously (a static law inside the right-hand side) where
the co-simulation samples it.  The difference between the two is therefore a
measure of sampling and coupling error, not of a shared bug.

State (18)::

    y = (p (3), R (9, row-major, R_ij = y[3 + 3 i + j]), nu = (u, v, w, p, q, r) (6))

Kinematics, eqs. (3)-(4), with the constant inertial current ``delta_v``::

    p' = R v + delta_v                                              (3)
    R' = R S(w),  S(w) = [[0, -r, q], [r, 0, -p], [-q, p, 0]]       (4)

R is integrated directly as a matrix ODE (no re-orthonormalization); the
drift ``max |R^T R - I|`` is reported by :class:`ReferenceSolution`.

Dynamics, eqs. (5)-(10), in matrix form with ``M = diag(m_u .. m_r)``,
``M_v = diag(m_u, m_v, m_w)``, ``M_w = diag(m_p, m_q, m_r)``,
``D = diag(X_u .. N_r)``::

    M nu' = -[ S(w) M_v v ;  S(v) M_v v + S(w) M_w w ] + D nu + B tau + delta

where ``S(a) b = a x b``, ``B tau = (X, 0, 0, 0, M, N)`` and ``delta`` is the
wave wrench.  Expanded, row by row, this is exactly (5)-(10), e.g.
``m_q q' = (m_w - m_u) u w + (m_r - m_p) r p + M_q q + M + d_q`` (9).

Errors, eqs. (11)-(14), with ``n, o, t`` the columns of R::

    e = p_d - p,  e_d = |e|,  e_o = e.o / e_d,  e_t = e.t / e_d    (11)-(14)

Performance functions (Sec. II-A) and transformation::

    rho_i(t) = (rho_i_0 - rho_i_inf) exp(-l_i t) + rho_i_inf,  i in d, o, t, u, q, r
    T(x) = ln((1 + x) / (1 - x)) = 2 artanh(x)

Normalized errors, eqs. (17)-(18)::

    xi_d = (e_d - (rho_d + rho_low)/2) / ((rho_d - rho_low)/2)
    xi_o = e_o / rho_o,  xi_t = e_t / rho_t
    xi_u = (u - u_d) / rho_u,  xi_q = (q - q_d) / rho_q,  xi_r = (r - r_d) / rho_r

Kinematic law, eq. (15) (the signs of (15), not of (19): docs/facts.md §1)::

    u_d = k_d T(xi_d),  q_d = -k_t T(xi_t),  r_d = +k_o T(xi_o)     (15)

Dynamic law, eq. (16)::

    X = -k_u T(xi_u),  M = -k_q T(xi_q),  N = -k_r T(xi_r)          (16)

Waves (our reading of Sec. V): per DOF j in (X, Y, Z, K, M, N)::

    d_j(t) = g_j sum_i a_ji sin(w_ji t + phi_ji),  i = 1 .. n_sines

drawn, in this order, from ``rng = random.Random(seed)``::

    for j in X, Y, Z, K, M, N:
        for i in range(n_sines):
            a = rng.uniform(amp_min, amp_max)      # N or N m
            w = rng.uniform(freq_min, freq_max)    # rad/s
            phi = rng.uniform(0.0, 2 pi)           # rad

Desired trajectory (helix, shape 0; line, shape 1)::

    p_d(t) = c + radius (cos(w t + phase) e1 + sin(w t + phase) e2) + v_ax t a
    a = axis / |axis|,  e1 = unit(s - (s.a) a),  e2 = a x e1

which with the defaults is the paper's x_d = -50 cos(0.02 pi t),
y_d = 0.15 pi t, z_d = 50 sin(0.02 pi t) (Sec. V).

Funnel exits.  The solution exists only while every |xi| < 1 (Theorem 1).
A terminal event on ``xi_stop^2 - max_i xi_i^2`` stops the integration on
an *accepted* step and :func:`simulate` raises :class:`FunnelViolation`
naming the channel and the time.  The default stop level is
``XI_STOP = 1 - 1e-6``, not 1: T's gain ``2 / (1 - xi^2)`` diverges at the
boundary, so a failing loop may creep toward |xi| = 1 with ever smaller
explicit steps (measured on a loop with the sign of r_d flipped: 0.02 s of
simulated time, about 27 s of wall time and 0.8 million evaluations from
|xi_r| = 0.99999 to 1 - 1e-9; 0.2 s in all with the default), while no
sampled co-simulation could honour a margin of 1e-6 anyway; pass
``xi_stop=1.0`` for the literal condition.  Inside the right-hand side the
arguments of T are clipped to ``+-XI_SAT = 1 - 1e-9`` so that rejected
trial stages stay finite; accepted steps stop at ``xi_stop <= 1`` first,
so with the default they never reach the clip.  A funnel exit and
re-entry inside one accepted step would go unseen; steps at the default
tolerances are milliseconds long, far shorter than any funnel dynamics.

Not supported: the Gauss-Markov current drift of the disturbance FMU
(``gm_speed_sigma``, ``gm_dir_sigma`` > 0); it is a random process sampled
per communication step and has no continuous-time counterpart here.
"""

from __future__ import annotations

import difflib
import math
import random
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp

__all__ = [
    "CHANNELS",
    "WAVE_DOFS",
    "XI_SAT",
    "XI_STOP",
    "PLANT_DEFAULTS",
    "CONTROLLER_DEFAULTS",
    "DISTURBANCE_DEFAULTS",
    "REFERENCE_DEFAULTS",
    "IGNORED_PARAMETERS",
    "FunnelViolation",
    "ReferenceConfig",
    "ReferenceSolution",
    "WaveTable",
    "draw_waves",
    "wave_wrench",
    "desired_position",
    "skew",
    "plant_rhs",
    "controller",
    "simulate",
]

#: Channels of the PPC law, in the order of eqs. (17)-(18).
CHANNELS = ("d", "o", "t", "u", "q", "r")

#: Wave DOFs, in the order of the draws and of eqs. (5)-(10).
WAVE_DOFS = ("X", "Y", "Z", "K", "M", "N")

#: |xi| at which T's argument is clipped inside the right-hand side, so that
#: trial stages of rejected steps stay finite; with the default XI_STOP the
#: terminal event stops accepted steps before it (with xi_stop = 1, the last
#: accepted step may run clipped on 1 - 1e-9 < |xi| < 1).  Our choice.
XI_SAT = 1.0 - 1e-9

#: Default level of max |xi| at which :func:`simulate` declares a funnel
#: exit (module docstring, "Funnel exits").  Our choice.
XI_STOP = 1.0 - 1e-6

_MASSES = ("m_u", "m_v", "m_w", "m_p", "m_q", "m_r")
_DAMPINGS = ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r")
_R0 = tuple(f"R0_{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
_NU0 = ("u0", "v0", "w0", "p0", "q0", "r0")

#: Plant defaults: the 215-kg torpedo (Repoulias & Papadopoulos 2007; roll
#: pair m_p, K_p our choice, docs/facts.md §3) and the paper's initial
#: state (Sec. V) with R(0) corrected to a proper rotation, yaw +90 deg
#: (docs/facts.md §1).  Units: kg, kg m^2, kg/s, kg m^2/s, m, 1, m/s, rad/s.
PLANT_DEFAULTS: Mapping[str, float] = MappingProxyType({
    "m_u": 215.0, "m_v": 265.0, "m_w": 265.0,   # kg
    "m_p": 40.0, "m_q": 80.0, "m_r": 80.0,      # kg m^2 (m_p our choice)
    "X_u": -70.0, "Y_v": -100.0, "Z_w": -100.0,  # kg/s
    "K_p": -50.0, "M_q": -50.0, "N_r": -50.0,    # kg m^2/s (K_p our choice)
    "x0": -65.0, "y0": -15.0, "z0": 5.0,         # m, paper Sec. V
    "R0_11": 0.0, "R0_12": -1.0, "R0_13": 0.0,   # yaw +90 deg (paper's R(0) has det -1)
    "R0_21": 1.0, "R0_22": 0.0, "R0_23": 0.0,
    "R0_31": 0.0, "R0_32": 0.0, "R0_33": 1.0,
    "u0": 0.0, "v0": 0.0, "w0": 0.0,             # m/s, paper: starts at rest
    "p0": 0.0, "q0": 0.0, "r0": 0.0,             # rad/s
})

#: Controller defaults: paper Sec. V, with rho_o_0 = 0.8 (paper 0.45) and
#: rho_r_0 = 3 (paper 2) so that the paper's own initial state is admissible
#: (docs/facts.md §1).  Units: k_d m/s, k_o and k_t rad/s, k_u N,
#: k_q and k_r N m; rho_d and rho_low m, rho_o and rho_t 1, rho_u m/s,
#: rho_q and rho_r rad/s; l_i 1/s.
CONTROLLER_DEFAULTS: Mapping[str, float] = MappingProxyType({
    "k_d": 5.0, "k_o": 1.0, "k_t": 1.0,          # paper Sec. V
    "k_u": 500.0, "k_q": 100.0, "k_r": 100.0,    # paper Sec. V
    "rho_d_0": 40.0, "rho_d_inf": 0.1, "l_d": 0.1,   # paper
    "rho_o_0": 0.8, "rho_o_inf": 0.01, "l_o": 1.0,   # rho_o_0 corrected
    "rho_t_0": 0.45, "rho_t_inf": 0.01, "l_t": 1.0,  # paper
    "rho_u_0": 2.0, "rho_u_inf": 0.1, "l_u": 1.0,    # paper
    "rho_q_0": 2.0, "rho_q_inf": 0.1, "l_q": 1.0,    # paper
    "rho_r_0": 3.0, "rho_r_inf": 0.1, "l_r": 1.0,    # rho_r_0 corrected
    "rho_low": 0.05,                                  # m, paper (underline rho_d)
})

#: Disturbance defaults: current and waves of paper Sec. V (wave frequencies
#: read as rad/s); gains 1 and seed 1 our choice; Gauss-Markov drift off
#: (and not supported here).  Units: m/s, N or N m, rad/s, rad, s.
DISTURBANCE_DEFAULTS: Mapping[str, float] = MappingProxyType({
    "current_x": 0.0, "current_y": -2.5, "current_z": 0.0,   # m/s, paper
    "n_sines": 3,                                            # paper
    "amp_min": 0.1, "amp_max": 1.0,                          # N or N m, paper
    "freq_min": 0.01, "freq_max": 0.1,                       # rad/s, paper (unit not stated)
    "gain_X": 1.0, "gain_Y": 1.0, "gain_Z": 1.0,
    "gain_K": 1.0, "gain_M": 1.0, "gain_N": 1.0,
    "seed": 1,
    "gm_speed_sigma": 0.0,   # m/s, must stay 0 here
    "gm_dir_sigma": 0.0,     # rad, must stay 0 here
    "gm_tau": 100.0,         # s, irrelevant while the drift is off
})

#: Desired-trajectory defaults: the paper's helix (Sec. V).  Units: m, rad/s,
#: rad, m/s; axis and start are directions (normalized internally).
REFERENCE_DEFAULTS: Mapping[str, float] = MappingProxyType({
    "shape": 0,                      # 0 helix, 1 straight line
    "center_x": 0.0, "center_y": 0.0, "center_z": 0.0,   # m
    "radius": 50.0,                  # m, paper
    "omega": 0.02 * math.pi,         # rad/s, paper
    "phase": 0.0,                    # rad
    "axial_speed": 0.15 * math.pi,   # m/s, paper
    "axis_x": 0.0, "axis_y": 1.0, "axis_z": 0.0,         # paper: advances along +y
    "start_x": -1.0, "start_y": 0.0, "start_z": 0.0,     # paper: x_d(0) = -50 m
})

_DEFAULTS: Mapping[str, Mapping[str, float]] = MappingProxyType({
    "plant": PLANT_DEFAULTS,
    "controller": CONTROLLER_DEFAULTS,
    "disturbance": DISTURBANCE_DEFAULTS,
    "reference": REFERENCE_DEFAULTS,
})

#: FMU parameters accepted by :meth:`ReferenceConfig.from_overrides` and
#: ignored, because they have no meaning for a continuous-time reference:
#: ``h_int`` (the plant FMU's RK4 substep) and ``strict`` (the controller
#: FMU's reaction to a funnel exit; the reference always stops).
IGNORED_PARAMETERS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "plant": ("h_int",),
    "controller": ("strict",),
    "disturbance": (),
    "reference": (),
})

_INTEGER_KEYS = {"disturbance": ("n_sines", "seed"), "reference": ("shape",)}


class FunnelViolation(RuntimeError):
    """A normalized error left its funnel: |xi_channel| >= 1 at time ``t``.

    Attributes
    ----------
    channel : str
        One of ``d, o, t, u, q, r``.
    t : float
        Time of the exit, s.
    xi : float
        The normalized error there (``+-limit`` up to the event tolerance
        when found by the terminal event).
    limit : float
        The level |xi| reached: 1, or the ``xi_stop`` of :func:`simulate`.
    """

    def __init__(self, channel: str, t: float, xi: float, hint: str = "", limit: float = 1.0):
        self.channel = channel
        self.t = float(t)
        self.xi = float(xi)
        self.limit = float(limit)
        msg = (f"reference: prescribed performance lost on channel {channel}: "
               f"|xi_{channel}| = {abs(xi):.9g} >= {limit:.9g} at t = {t:.6g} s")
        if hint:
            msg += f"; {hint}"
        super().__init__(msg)


# ---------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------

def _as_number(group: str, key: str, val: Any) -> float | int:
    """Check one parameter value; integers for the integer keys."""
    if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)):
        raise ValueError(f"reference: {group}.{key} = {val!r} is not a number")
    if not math.isfinite(float(val)):
        raise ValueError(f"reference: {group}.{key} = {val!r} is not finite")
    if key in _INTEGER_KEYS.get(group, ()):
        if float(val) != int(val):
            raise ValueError(f"reference: {group}.{key} = {val!r} must be an integer")
        return int(val)
    return float(val)


def _problems(plant: Mapping[str, float], ctrl: Mapping[str, float],
              dist: Mapping[str, float], ref: Mapping[str, float]) -> list[str]:
    """Parameter problems, each naming the parameter and the fix."""
    out = []
    for k in _MASSES:
        if not plant[k] > 0.0:
            out.append(f"plant.{k} = {plant[k]!r} must be > 0 (a mass or inertia)")
    R0 = np.array([plant[k] for k in _R0]).reshape(3, 3)
    ortho = float(np.max(np.abs(R0.T @ R0 - np.eye(3))))
    det = float(np.linalg.det(R0))
    if ortho > 1e-9 or abs(det - 1.0) > 1e-9:
        out.append(f"plant.R0_11..R0_33 must be a proper rotation: max|R0^T R0 - I| = {ortho:.3g}, "
                   f"det R0 = {det:.6g} (the paper's [0 1 0; 1 0 0; 0 0 1] has det -1; "
                   f"use [[0,-1,0],[1,0,0],[0,0,1]])")
    for ch in CHANNELS:
        if not ctrl[f"k_{ch}"] > 0.0:
            out.append(f"controller.k_{ch} = {ctrl[f'k_{ch}']!r} must be > 0 (Sec. IV-A)")
        for suf in ("0", "inf"):
            if not ctrl[f"rho_{ch}_{suf}"] > 0.0:
                out.append(f"controller.rho_{ch}_{suf} = {ctrl[f'rho_{ch}_{suf}']!r} must be > 0")
        if not ctrl[f"l_{ch}"] >= 0.0:
            out.append(f"controller.l_{ch} = {ctrl[f'l_{ch}']!r} must be >= 0")
    if not ctrl["rho_low"] > 0.0:
        out.append(f"controller.rho_low = {ctrl['rho_low']!r} must be > 0")
    for suf in ("0", "inf"):
        if not ctrl[f"rho_d_{suf}"] > ctrl["rho_low"]:
            out.append(f"controller.rho_d_{suf} = {ctrl[f'rho_d_{suf}']!r} must exceed "
                       f"rho_low = {ctrl['rho_low']!r} (condition a of Sec. IV-A)")
    for k in ("gm_speed_sigma", "gm_dir_sigma"):
        if dist[k] != 0.0:
            out.append(f"disturbance.{k} = {dist[k]!r}: the Gauss-Markov current drift is not supported "
                       f"by the continuous reference; set gm_speed_sigma = gm_dir_sigma = 0")
    if dist["n_sines"] < 0:
        out.append(f"disturbance.n_sines = {dist['n_sines']} must be >= 0")
    if not dist["amp_min"] <= dist["amp_max"]:
        out.append(f"disturbance.amp_min = {dist['amp_min']!r} must be <= amp_max = {dist['amp_max']!r}")
    if not 0.0 <= dist["freq_min"] <= dist["freq_max"]:
        out.append(f"disturbance.freq_min = {dist['freq_min']!r} must satisfy "
                   f"0 <= freq_min <= freq_max = {dist['freq_max']!r} (rad/s)")
    if ref["shape"] not in (0, 1):
        out.append(f"reference.shape = {ref['shape']!r} must be 0 (helix) or 1 (line)")
    axis = np.array([ref["axis_x"], ref["axis_y"], ref["axis_z"]])
    if not np.linalg.norm(axis) > 0.0:
        out.append("reference.axis_x, axis_y, axis_z must not all be 0")
    elif ref["shape"] == 0 and ref["radius"] != 0.0:
        a = axis / np.linalg.norm(axis)
        s = np.array([ref["start_x"], ref["start_y"], ref["start_z"]])
        if np.linalg.norm(s - (s @ a) * a) < 1e-9:
            out.append("reference.start_x, start_y, start_z must not be parallel to the axis "
                       "(they give the radius direction at t = 0)")
    if ref["radius"] < 0.0:
        out.append(f"reference.radius = {ref['radius']!r} must be >= 0 m")
    return out


@dataclass(frozen=True)
class ReferenceConfig:
    """All parameters of the reference, keyed by the FMU parameter names.

    Build it with :meth:`from_overrides`; the four mappings are complete
    (every key of the matching ``*_DEFAULTS``) and read-only.

    Attributes
    ----------
    plant : mapping
        ``m_u .. m_r`` (kg, kg m^2), ``X_u .. N_r`` (kg/s, kg m^2/s),
        ``x0, y0, z0`` (m), ``R0_11 .. R0_33`` (row-major, body to inertial),
        ``u0 .. r0`` (m/s, rad/s).
    controller : mapping
        ``k_d .. k_r``, ``rho_<i>_0``, ``rho_<i>_inf``, ``l_<i>`` (1/s) for
        i in d, o, t, u, q, r, and ``rho_low`` (m).
    disturbance : mapping
        ``current_x/y/z`` (m/s), ``n_sines``, ``amp_min/max`` (N or N m),
        ``freq_min/max`` (rad/s), ``gain_X .. gain_N``, ``seed``,
        ``gm_speed_sigma`` and ``gm_dir_sigma`` (must be 0), ``gm_tau`` (s).
    reference : mapping
        ``shape`` (0 helix, 1 line), ``center_x/y/z`` (m), ``radius`` (m),
        ``omega`` (rad/s), ``phase`` (rad), ``axial_speed`` (m/s),
        ``axis_x/y/z``, ``start_x/y/z``.
    ignored : tuple of str
        ``"group.name"`` of the overrides that were accepted and ignored
        (see :data:`IGNORED_PARAMETERS`).

    Raises
    ------
    ValueError
        On a missing or unknown key, a non-finite value, an inadmissible
        parameter, or a Gauss-Markov drift (not supported).
    """

    plant: Mapping[str, float] = field(default_factory=lambda: dict(PLANT_DEFAULTS))
    controller: Mapping[str, float] = field(default_factory=lambda: dict(CONTROLLER_DEFAULTS))
    disturbance: Mapping[str, float] = field(default_factory=lambda: dict(DISTURBANCE_DEFAULTS))
    reference: Mapping[str, float] = field(default_factory=lambda: dict(REFERENCE_DEFAULTS))
    ignored: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        checked = {}
        for group, defaults in _DEFAULTS.items():
            given = getattr(self, group)
            unknown = [k for k in given if k not in defaults]
            if unknown:
                raise ValueError(_unknown_message(group, unknown[0]))
            missing = [k for k in defaults if k not in given]
            if missing:
                raise ValueError(f"reference: {group} parameters missing: {', '.join(missing)} "
                                 f"(build the config with ReferenceConfig.from_overrides)")
            checked[group] = {k: _as_number(group, k, given[k]) for k in defaults}
        problems = _problems(checked["plant"], checked["controller"],
                             checked["disturbance"], checked["reference"])
        if problems:
            raise ValueError("reference: invalid parameters:\n  " + "\n  ".join(problems))
        for group, vals in checked.items():
            object.__setattr__(self, group, MappingProxyType(vals))
        object.__setattr__(self, "ignored", tuple(self.ignored))

    @classmethod
    def from_overrides(cls, plant: Mapping[str, float] | None = None,
                       controller: Mapping[str, float] | None = None,
                       disturbance: Mapping[str, float] | None = None,
                       reference: Mapping[str, float] | None = None) -> "ReferenceConfig":
        """Defaults of this module with the given overrides merged on top.

        Parameters
        ----------
        plant, controller, disturbance, reference : mapping, optional
            FMU parameter name -> value.  Names in :data:`IGNORED_PARAMETERS`
            are accepted and dropped (recorded in :attr:`ignored`).

        Returns
        -------
        ReferenceConfig

        Raises
        ------
        ValueError
            Naming the first unknown key (with close matches), or any
            problem found by the constructor.
        """
        groups = {"plant": plant, "controller": controller,
                  "disturbance": disturbance, "reference": reference}
        merged: dict[str, dict[str, float]] = {}
        ignored: list[str] = []
        for group, over in groups.items():
            vals = dict(_DEFAULTS[group])
            for k, v in (over or {}).items():
                if k in IGNORED_PARAMETERS[group]:
                    ignored.append(f"{group}.{k}")
                elif k in vals:
                    vals[k] = v
                else:
                    raise ValueError(_unknown_message(group, k))
            merged[group] = vals
        return cls(ignored=tuple(ignored), **merged)


def _unknown_message(group: str, key: str) -> str:
    known = list(_DEFAULTS[group]) + list(IGNORED_PARAMETERS[group])
    close = difflib.get_close_matches(str(key), known, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else f"; known: {', '.join(known)}"
    return f"reference: unknown {group} parameter {key!r}{hint}"


# ---------------------------------------------------------------------------
# Disturbances and desired trajectory
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class WaveTable:
    """Wave sinusoids, one row per DOF (X, Y, Z, K, M, N).

    Attributes
    ----------
    amplitude : ndarray, shape (6, n_sines)
        ``g_j a_ji``, N for X, Y, Z and N m for K, M, N.
    omega : ndarray, shape (6, n_sines)
        rad/s.
    phase : ndarray, shape (6, n_sines)
        rad.
    """

    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray


def draw_waves(disturbance: Mapping[str, float]) -> WaveTable:
    """Draw the wave sinusoids with the project's contract (module docstring).

    Parameters
    ----------
    disturbance : mapping
        Needs ``seed, n_sines, amp_min, amp_max, freq_min, freq_max`` and
        ``gain_X .. gain_N``.

    Returns
    -------
    WaveTable
    """
    d = disturbance
    n = int(d["n_sines"])
    rng = random.Random(int(d["seed"]))
    amp = np.zeros((6, n))
    om = np.zeros((6, n))
    ph = np.zeros((6, n))
    for j, dof in enumerate(WAVE_DOFS):
        for i in range(n):
            amp[j, i] = rng.uniform(d["amp_min"], d["amp_max"])
            om[j, i] = rng.uniform(d["freq_min"], d["freq_max"])
            ph[j, i] = rng.uniform(0.0, 2.0 * math.pi)
        amp[j] *= float(d[f"gain_{dof}"])
    return WaveTable(amp, om, ph)


def wave_wrench(t: float | np.ndarray, table: WaveTable) -> np.ndarray:
    """Wave wrench ``(d_X, d_Y, d_Z, d_K, d_M, d_N)`` at time(s) ``t``.

    Parameters
    ----------
    t : float or ndarray, shape (...)
        Time, s.
    table : WaveTable

    Returns
    -------
    ndarray, shape (..., 6)
        N for the forces, N m for the moments.
    """
    t = np.asarray(t, dtype=float)[..., None, None]
    return np.sum(table.amplitude * np.sin(table.omega * t + table.phase), axis=-1)


def _trajectory_basis(ref: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(c, a, e1, e2) of the helix/line (module docstring)."""
    c = np.array([ref["center_x"], ref["center_y"], ref["center_z"]], dtype=float)
    a = np.array([ref["axis_x"], ref["axis_y"], ref["axis_z"]], dtype=float)
    a = a / np.linalg.norm(a)
    s = np.array([ref["start_x"], ref["start_y"], ref["start_z"]], dtype=float)
    e1 = s - (s @ a) * a
    n1 = np.linalg.norm(e1)
    e1 = e1 / n1 if n1 > 0.0 else np.zeros(3)
    e2 = np.cross(a, e1)
    return c, a, e1, e2


def desired_position(t: float | np.ndarray, reference: Mapping[str, float]) -> np.ndarray:
    """Desired position ``p_d(t)`` of the helix (shape 0) or line (shape 1).

    Parameters
    ----------
    t : float or ndarray, shape (...)
        Time, s.
    reference : mapping
        Trajectory parameters (see :data:`REFERENCE_DEFAULTS`).

    Returns
    -------
    ndarray, shape (..., 3)
        Inertial position, m.
    """
    c, a, e1, e2 = _trajectory_basis(reference)
    return _Trajectory(c, a, e1, e2, reference)(t)


class _Trajectory:
    """p_d(t) with the basis precomputed (used inside the right-hand side)."""

    def __init__(self, c: np.ndarray, a: np.ndarray, e1: np.ndarray, e2: np.ndarray,
                 ref: Mapping[str, float]):
        self.c, self.a, self.e1, self.e2 = c, a, e1, e2
        self.radius = float(ref["radius"]) if int(ref["shape"]) == 0 else 0.0
        self.omega = float(ref["omega"])
        self.phase = float(ref["phase"])
        self.v_ax = float(ref["axial_speed"])

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)[..., None]
        ph = self.omega * t + self.phase
        return (self.c + self.radius * (np.cos(ph) * self.e1 + np.sin(ph) * self.e2)
                + self.v_ax * t * self.a)


# ---------------------------------------------------------------------------
# Plant, eqs. (3)-(10)
# ---------------------------------------------------------------------------

def skew(a: Sequence[float]) -> np.ndarray:
    """Skew-symmetric matrix with ``skew(a) @ b = a x b`` (S of eq. (4)).

    Parameters
    ----------
    a : sequence of 3 floats

    Returns
    -------
    ndarray, shape (3, 3)
    """
    a1, a2, a3 = a
    return np.array([[0.0, -a3, a2], [a3, 0.0, -a1], [-a2, a1, 0.0]], dtype=float)


class _Vehicle:
    """Mass and damping diagonals as arrays (precomputed once)."""

    def __init__(self, vehicle: Mapping[str, float]):
        self.m = np.array([float(vehicle[k]) for k in _MASSES])
        self.d = np.array([float(vehicle[k]) for k in _DAMPINGS])
        self.m_lin = self.m[:3]
        self.m_ang = self.m[3:]


def _plant_rhs(state: np.ndarray, tau: Sequence[float], wave: np.ndarray, current: np.ndarray,
               veh: _Vehicle) -> np.ndarray:
    """Eqs. (3)-(10) in matrix form (module docstring); shape (18,)."""
    R = state[3:12].reshape(3, 3)
    nu = state[12:18]
    v = nu[:3]
    lin_ang = nu.tolist()
    Sv = skew(lin_ang[:3])                  # S(v)
    Sw = skew(lin_ang[3:])                  # S(w), eq. (4)
    Mnu = veh.m * nu
    Mv = Mnu[:3]
    gen = np.empty(6)                       # -C(nu) nu
    gen[:3] = -(Sw @ Mv)
    gen[3:] = -(Sv @ Mv) - (Sw @ Mnu[3:])
    gen += veh.d * nu
    gen += wave
    gen[0] += tau[0]                        # B tau = (X, 0, 0, 0, M, N)
    gen[4] += tau[1]
    gen[5] += tau[2]
    out = np.empty(18)
    out[0:3] = R @ v + current              # (3)
    out[3:12] = (R @ Sw).ravel()            # (4)
    out[12:18] = gen / veh.m                # (5)-(10)
    return out


def plant_rhs(t: float, state18: np.ndarray, tau3: np.ndarray, wave6: np.ndarray,
              current3: np.ndarray, vehicle_dict: Mapping[str, float]) -> np.ndarray:
    """Right-hand side of the plant, eqs. (3)-(10); pure, never mutates.

    Parameters
    ----------
    t : float
        Time, s (the plant is time-invariant; kept for the signature).
    state18 : array_like, shape (18,)
        ``(p (m), R row-major, nu = (u, v, w) m/s, (p, q, r) rad/s)``.
    tau3 : array_like, shape (3,)
        Control ``(X (N), M (N m), N (N m))``.
    wave6 : array_like, shape (6,)
        Wave wrench ``(d_X, d_Y, d_Z (N), d_K, d_M, d_N (N m))``.
    current3 : array_like, shape (3,)
        Inertial current ``delta_v``, m/s.
    vehicle_dict : mapping
        ``m_u .. m_r`` and ``X_u .. N_r`` (other keys are ignored).

    Returns
    -------
    ndarray, shape (18,)
        ``d state / dt``.
    """
    return _plant_rhs(np.asarray(state18, dtype=float), np.asarray(tau3, dtype=float),
                      np.asarray(wave6, dtype=float), np.asarray(current3, dtype=float),
                      _Vehicle(vehicle_dict))


# ---------------------------------------------------------------------------
# Controller, eqs. (11)-(18)
# ---------------------------------------------------------------------------

class _Gains:
    """Gains and performance-function constants as arrays (order CHANNELS)."""

    def __init__(self, ctrl: Mapping[str, float]):
        self.k = np.array([float(ctrl[f"k_{c}"]) for c in CHANNELS])
        rho0 = np.array([float(ctrl[f"rho_{c}_0"]) for c in CHANNELS])
        self.rho_inf = np.array([float(ctrl[f"rho_{c}_inf"]) for c in CHANNELS])
        self.rho_span = rho0 - self.rho_inf
        self.lam = np.array([float(ctrl[f"l_{c}"]) for c in CHANNELS])
        self.rho_low = float(ctrl["rho_low"])

    def rho(self, t: np.ndarray) -> np.ndarray:
        """All six performance functions, shape (..., 6)."""
        return self.rho_span * np.exp(-self.lam * t[..., None]) + self.rho_inf


def _T(x: np.ndarray) -> np.ndarray:
    """T(x) = ln((1 + x)/(1 - x)) = 2 artanh(x)."""
    return 2.0 * np.arctanh(x)


def _law(t: float | np.ndarray, state: np.ndarray, p_d: np.ndarray, g: _Gains,
         clip: bool) -> dict[str, np.ndarray]:
    """Eqs. (11)-(18), vectorized over leading axes of ``state`` (..., 18).

    Returns the errors, raw normalized errors, funnels, commands and
    torques.  With ``clip`` the arguments of T are clipped to +-XI_SAT
    (used inside the right-hand side only); without it, they are not, and
    T of |xi| >= 1 is never reached because callers check first.
    """
    t = np.asarray(t, dtype=float)
    e = p_d - state[..., 0:3]
    e_d = np.sqrt(np.sum(e * e, axis=-1))
    inv = 1.0 / np.maximum(e_d, 1e-300)
    e_n = np.sum(e * state[..., 3:12:3], axis=-1) * inv   # column n = (R11, R21, R31)
    e_o = np.sum(e * state[..., 4:12:3], axis=-1) * inv   # column o
    e_t = np.sum(e * state[..., 5:12:3], axis=-1) * inv   # column t
    rho = g.rho(t)
    rho_d, rho_o, rho_t, rho_u, rho_q, rho_r = np.moveaxis(rho, -1, 0)
    k_d, k_o, k_t, k_u, k_q, k_r = g.k
    low = g.rho_low

    def T(x: np.ndarray) -> np.ndarray:
        return _T(np.clip(x, -XI_SAT, XI_SAT)) if clip else _T(x)

    xi_d = (e_d - 0.5 * (rho_d + low)) / (0.5 * (rho_d - low))   # (17)
    xi_o = e_o / rho_o
    xi_t = e_t / rho_t
    if not clip:
        _check(t, {"d": xi_d, "o": xi_o, "t": xi_t})
    u_d = k_d * T(xi_d)                                           # (15)
    q_d = -k_t * T(xi_t)
    r_d = k_o * T(xi_o)
    xi_u = (state[..., 12] - u_d) / rho_u                          # (18)
    xi_q = (state[..., 16] - q_d) / rho_q
    xi_r = (state[..., 17] - r_d) / rho_r
    if not clip:
        _check(t, {"u": xi_u, "q": xi_q, "r": xi_r})
    return {
        "e_d": e_d, "e_o": e_o, "e_t": e_t, "e_n": e_n,
        "xi_d": xi_d, "xi_o": xi_o, "xi_t": xi_t, "xi_u": xi_u, "xi_q": xi_q, "xi_r": xi_r,
        "rho_d": rho_d, "rho_o": rho_o, "rho_t": rho_t, "rho_u": rho_u, "rho_q": rho_q, "rho_r": rho_r,
        "u_d": u_d, "q_d": q_d, "r_d": r_d,
        "X": -k_u * T(xi_u), "M": -k_q * T(xi_q), "N": -k_r * T(xi_r),   # (16)
    }


def _check(t: np.ndarray, xis: Mapping[str, np.ndarray]) -> None:
    """Raise FunnelViolation on the first |xi| >= 1 (or non-finite xi)."""
    for ch, xi in xis.items():
        bad = ~(np.abs(xi) < 1.0)
        if np.any(bad):
            idx = np.flatnonzero(bad)[0]
            tt = np.broadcast_to(t, np.shape(xi)).ravel()[idx] if np.ndim(xi) else float(t)
            raise FunnelViolation(ch, float(tt), float(np.ravel(xi)[idx]))


def controller(t: float | np.ndarray, state18: np.ndarray, p_d3: np.ndarray,
               controller_dict: Mapping[str, float]) -> dict[str, np.ndarray]:
    """PPC law, eqs. (11)-(18), evaluated at one or many instants.

    Parameters
    ----------
    t : float or ndarray, shape (...)
        Time, s (the performance functions depend on it).
    state18 : array_like, shape (..., 18)
        Plant state; only p, R and u, q, r are used (no v, w, p, no model).
    p_d3 : array_like, shape (..., 3)
        Desired position, m.
    controller_dict : mapping
        Gains and performance functions (see :data:`CONTROLLER_DEFAULTS`;
        other keys are ignored).

    Returns
    -------
    dict of ndarray, each shape (...)
        ``e_d`` (m), ``e_o``, ``e_t``, ``e_n`` (cos theta_n), ``xi_<i>`` and
        ``rho_<i>`` for i in d, o, t, u, q, r, ``u_d`` (m/s), ``q_d``,
        ``r_d`` (rad/s), ``X`` (N), ``M``, ``N`` (N m).

    Raises
    ------
    FunnelViolation
        If any |xi| >= 1: the law is undefined there (never NaN).
    """
    return _law(t, np.asarray(state18, dtype=float), np.asarray(p_d3, dtype=float),
                _Gains(controller_dict), clip=False)


# ---------------------------------------------------------------------------
# Closed loop
# ---------------------------------------------------------------------------

def _initial_state(plant: Mapping[str, float]) -> np.ndarray:
    return np.array([plant["x0"], plant["y0"], plant["z0"]] + [plant[k] for k in _R0]
                    + [plant[k] for k in _NU0], dtype=float)


class _ClosedLoop:
    """Everything the right-hand side needs, precomputed from a config."""

    def __init__(self, config: ReferenceConfig):
        self.veh = _Vehicle(config.plant)
        self.gains = _Gains(config.controller)
        d = config.disturbance
        self.current = np.array([d["current_x"], d["current_y"], d["current_z"]], dtype=float)
        self.waves = draw_waves(d)
        self.traj = _Trajectory(*_trajectory_basis(config.reference), config.reference)
        self.y0 = _initial_state(config.plant)
        # float copies for _fast_law
        tr = self.traj
        self._basis = tuple(tuple(float(c) for c in vec) for vec in (tr.c, tr.a, tr.e1, tr.e2))
        self._radius, self._omega, self._phase, self._v_ax = tr.radius, tr.omega, tr.phase, tr.v_ax
        g = self.gains
        self._funnels = tuple(tuple(float(c) for c in arr) for arr in (g.rho_span, g.rho_inf, g.lam))
        self._k = tuple(float(c) for c in g.k)
        self._low = g.rho_low

    def law(self, t: float, y: np.ndarray, clip: bool) -> dict[str, np.ndarray]:
        """Vectorized law (post-processing, initial check, event diagnosis)."""
        return _law(t, y, self.traj(t), self.gains, clip)

    def _fast_law(self, t: float, y: np.ndarray) -> tuple[float, float, float, float]:
        """``(X, M, N, 1 - max_i xi_i^2)`` at one instant, with T's argument
        clipped to +-XI_SAT.

        The same eqs. (11)-(18) as :func:`_law`, written on Python floats
        because the vectorized form costs about 50 us per call in small-array
        overhead and the law runs 12 times per DOP853 step; the tests check
        that the two agree.
        """
        (x, yy, z, _, R12, R13, _, R22, R23, _, R32, R33, u, _, _, _, q, r) = y.tolist()
        ph = self._omega * t + self._phase
        cr = self._radius * math.cos(ph)
        sr = self._radius * math.sin(ph)
        s = self._v_ax * t
        (c1, c2, c3), (a1, a2, a3), (f1, f2, f3), (g1, g2, g3) = self._basis
        ex = c1 + cr * f1 + sr * g1 + s * a1 - x
        ey = c2 + cr * f2 + sr * g2 + s * a2 - yy
        ez = c3 + cr * f3 + sr * g3 + s * a3 - z
        e_d = math.sqrt(ex * ex + ey * ey + ez * ez)
        inv = 1.0 / max(e_d, 1e-300)
        e_o = (ex * R12 + ey * R22 + ez * R32) * inv
        e_t = (ex * R13 + ey * R23 + ez * R33) * inv
        exp = math.exp
        (sd, so, st, su, sq, sr_), (bd, bo, bt, bu, bq, br), (ld, lo, lt, lu, lq, lr) = self._funnels
        rho_d = sd * exp(-ld * t) + bd
        rho_o = so * exp(-lo * t) + bo
        rho_t = st * exp(-lt * t) + bt
        rho_u = su * exp(-lu * t) + bu
        rho_q = sq * exp(-lq * t) + bq
        rho_r = sr_ * exp(-lr * t) + br
        k_d, k_o, k_t, k_u, k_q, k_r = self._k
        low = self._low
        xi_d = (e_d - 0.5 * (rho_d + low)) / (0.5 * (rho_d - low))
        xi_o = e_o / rho_o
        xi_t = e_t / rho_t
        hi = XI_SAT
        atanh = math.atanh
        u_d = 2.0 * k_d * atanh(min(hi, max(-hi, xi_d)))
        q_d = -2.0 * k_t * atanh(min(hi, max(-hi, xi_t)))
        r_d = 2.0 * k_o * atanh(min(hi, max(-hi, xi_o)))
        xi_u = (u - u_d) / rho_u
        xi_q = (q - q_d) / rho_q
        xi_r = (r - r_d) / rho_r
        X = -2.0 * k_u * atanh(min(hi, max(-hi, xi_u)))
        M = -2.0 * k_q * atanh(min(hi, max(-hi, xi_q)))
        N = -2.0 * k_r * atanh(min(hi, max(-hi, xi_r)))
        worst = max(xi_d * xi_d, xi_o * xi_o, xi_t * xi_t, xi_u * xi_u, xi_q * xi_q, xi_r * xi_r)
        return X, M, N, 1.0 - worst

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Closed-loop right-hand side, shape (18,)."""
        X, M, N, _ = self._fast_law(t, y)
        return _plant_rhs(y, (X, M, N), wave_wrench(t, self.waves), self.current, self.veh)

    def margin(self, t: float, y: np.ndarray) -> float:
        """1 - max_i xi_i^2: positive inside every funnel."""
        return self._fast_law(t, y)[3]

    def worst_channel(self, t: float, y: np.ndarray) -> tuple[str, float]:
        c = self.law(t, y, clip=True)
        ch = max(CHANNELS, key=lambda k: abs(float(c[f"xi_{k}"])))
        return ch, float(c[f"xi_{ch}"])


@dataclass(frozen=True, eq=False)
class ReferenceSolution:
    """Result of :func:`simulate`: a dense solution of the closed loop.

    Attributes
    ----------
    config : ReferenceConfig
    sol : scipy.integrate.OdeSolution
        Dense output over ``[0, t_end]``.
    t : ndarray, shape (n,)
        Solver (accepted step) times, s.
    y : ndarray, shape (n, 18)
        States at :attr:`t`.
    nfev : int
        Right-hand-side evaluations.
    method, rtol, atol : str, float, float
        Integrator settings used.
    max_orthonormality_error : float
        ``max |R^T R - I|`` over :attr:`t` (R is integrated unprojected).
    max_det_error : float
        ``max |det R - 1|`` over :attr:`t`.
    peak_xi : dict of float
        ``max |xi_i|`` over :attr:`t`, per channel d, o, t, u, q, r.
    """

    config: ReferenceConfig
    sol: OdeSolution
    t: np.ndarray
    y: np.ndarray
    nfev: int
    method: str
    rtol: float
    atol: float
    max_orthonormality_error: float
    max_det_error: float
    peak_xi: Mapping[str, float]
    _loop: _ClosedLoop = field(repr=False)

    @property
    def t_end(self) -> float:
        """Final time, s."""
        return float(self.t[-1])

    def state(self, t: float | np.ndarray) -> np.ndarray:
        """Dense state at time(s) ``t`` in ``[0, t_end]``, shape (..., 18)."""
        t = np.asarray(t, dtype=float)
        lo, hi = float(self.t[0]), float(self.t[-1])
        slack = 1e-12 * max(1.0, abs(hi))
        if np.any(t < lo - slack) or np.any(t > hi + slack):
            raise ValueError(f"reference: t must lie in [{lo:g}, {hi:g}] s "
                             f"(got {float(np.min(t)):g} .. {float(np.max(t)):g})")
        flat = self.sol(np.clip(t.ravel(), lo, hi))
        return np.asarray(flat).T.reshape(t.shape + (18,))

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Inertial position p(t), m, shape (..., 3)."""
        return self.state(t)[..., 0:3]

    def rotation(self, t: float | np.ndarray) -> np.ndarray:
        """Rotation matrix R(t) (body to inertial), shape (..., 3, 3)."""
        s = self.state(t)
        return s[..., 3:12].reshape(s.shape[:-1] + (3, 3))

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Body velocities nu(t) = (u, v, w, p, q, r), shape (..., 6)."""
        return self.state(t)[..., 12:18]

    def desired_position(self, t: float | np.ndarray) -> np.ndarray:
        """p_d(t), m, shape (..., 3)."""
        return self._loop.traj(t)

    def errors(self, t: float | np.ndarray) -> dict[str, np.ndarray]:
        """Controller signals at time(s) ``t`` (see :func:`controller`).

        Returns
        -------
        dict of ndarray, each shape like ``t``
            ``e_d, e_o, e_t, e_n, xi_*, rho_*, u_d, q_d, r_d, X, M, N``.
        """
        t = np.asarray(t, dtype=float)
        return _law(t, self.state(t), self._loop.traj(t), self._loop.gains, clip=False)


def simulate(config: ReferenceConfig | None = None, t_end: float = 200.0,
             rtol: float = 1e-10, atol: float = 1e-10,
             method: str = "DOP853", xi_stop: float = XI_STOP) -> ReferenceSolution:
    """Integrate the continuous closed loop over ``[0, t_end]``.

    Parameters
    ----------
    config : ReferenceConfig, optional
        Defaults to ``ReferenceConfig.from_overrides()`` (paper scenario).
    t_end : float
        Final time, s (> 0).
    rtol, atol : float
        Tolerances of :func:`scipy.integrate.solve_ivp`.
    method : str
        ``"DOP853"`` (default) or another explicit solve_ivp method.  DOP853
        (8th-order Dormand-Prince, 7th-order dense output) was measured
        against RK45 on the paper scenario, 0-50 s at rtol = atol = 1e-10:
        about the same cost (117 k vs 120 k right-hand-side evaluations;
        the loop's steep funnels keep steps at a few ms for both), but
        lower error at the solver nodes after the transient and an R
        orthonormality drift of 2e-12 instead of 3e-11.  Both agreed with a
        1e-12 DOP853 run to better than 1e-8 (max abs over the 18 states,
        dense output on a 1 ms grid).
    xi_stop : float
        Level of max |xi| in (0, 1] declared a funnel exit (default
        :data:`XI_STOP` = 1 - 1e-6; 1.0 for the literal condition, which
        can take tens of seconds or more on a failing loop; see the module
        docstring).

    Returns
    -------
    ReferenceSolution

    Raises
    ------
    FunnelViolation
        If some |xi| >= 1 at t = 0, or |xi| >= xi_stop during the run
        (terminal event), naming the channel and the time.
    RuntimeError
        If the integrator fails (its message is included).
    """
    if config is None:
        config = ReferenceConfig.from_overrides()
    if not (t_end > 0.0 and math.isfinite(t_end)):
        raise ValueError(f"reference: t_end = {t_end!r} must be a finite time > 0 s")
    if not 0.0 < xi_stop <= 1.0:
        raise ValueError(f"reference: xi_stop = {xi_stop!r} must lie in (0, 1]")
    loop = _ClosedLoop(config)
    y0 = loop.y0

    start = loop.law(0.0, y0, clip=True)
    for ch in CHANNELS:
        xi = float(start[f"xi_{ch}"])
        if not abs(xi) < xi_stop:
            raise FunnelViolation(ch, 0.0, xi, _initial_hint(ch, start, config.controller),
                                  limit=min(1.0, xi_stop) if abs(xi) < 1.0 else 1.0)

    stop2 = float(xi_stop) ** 2

    def event(t: float, y: np.ndarray) -> float:
        return stop2 - 1.0 + loop.margin(t, y)     # xi_stop^2 - max_i xi_i^2

    event.terminal = True
    event.direction = -1.0

    res = solve_ivp(loop.rhs, (0.0, float(t_end)), y0, method=method, rtol=rtol, atol=atol,
                    dense_output=True, events=event)
    if res.status == 1:
        te = float(res.t_events[0][0])
        ye = res.y_events[0][0]
        ch, xi = loop.worst_channel(te, ye)
        hint = ("the closed loop left its funnel (terminal event)" if xi_stop == 1.0 else
                f"the closed loop reached its funnel boundary (terminal event at xi_stop = {xi_stop:.9g})")
        raise FunnelViolation(ch, te, xi, hint, limit=xi_stop)
    if res.status != 0:
        raise RuntimeError(f"reference: solve_ivp ({method}, rtol={rtol:g}, atol={atol:g}) failed "
                           f"at t = {float(res.t[-1]):.6g} s: {res.message}")

    Y = res.y.T
    Rs = Y[:, 3:12].reshape(-1, 3, 3)
    ortho = float(np.max(np.abs(np.einsum("nki,nkj->nij", Rs, Rs) - np.eye(3))))
    det = float(np.max(np.abs(np.linalg.det(Rs) - 1.0)))
    sig = _law(res.t, Y, loop.traj(res.t), loop.gains, clip=True)
    peak = MappingProxyType({ch: float(np.max(np.abs(sig[f"xi_{ch}"]))) for ch in CHANNELS})
    return ReferenceSolution(config=config, sol=res.sol, t=res.t, y=Y, nfev=int(res.nfev),
                             method=method, rtol=float(rtol), atol=float(atol),
                             max_orthonormality_error=ortho, max_det_error=det,
                             peak_xi=peak, _loop=loop)


def _initial_hint(ch: str, sig: Mapping[str, np.ndarray], ctrl: Mapping[str, float]) -> str:
    """How to make the initial state admissible (conditions of Sec. IV-A)."""
    if ch == "d":
        return (f"condition a of Sec. IV-A: need rho_low < e_d(0) = {float(sig['e_d']):.4g} m "
                f"< rho_d_0 = {ctrl['rho_d_0']:g} m")
    if ch in ("o", "t"):
        cond = "b" if ch == "o" else "c"
        return (f"condition {cond} of Sec. IV-A: use rho_{ch}_0 > |e_{ch}(0)| = "
                f"{abs(float(sig[f'e_{ch}'])):.4g} (it is {ctrl[f'rho_{ch}_0']:g})")
    gap = abs(float(sig[f"xi_{ch}"])) * float(sig[f"rho_{ch}"])
    return (f"dynamic controller condition of Sec. IV-A: use rho_{ch}_0 > |{ch}(0) - {ch}_d(0)| = "
            f"{gap:.4g} (it is {ctrl[f'rho_{ch}_0']:g}; {ch}_d(0) = {float(sig[f'{ch}_d']):.4g})")
