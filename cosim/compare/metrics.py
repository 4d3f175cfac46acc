"""Figures of merit of one controller's run, from its recorded rows only.

Pure functions of the recorded structured array (``time`` plus
``component.variable`` columns, as :func:`cosim.engine.master.run` returns
and ``results.csv`` holds) and of PPC's performance functions; nothing here
runs an FMU.  The same funnels judge every controller: "exits from the
same funnels rho(t)".

Errors, eqs. (11)-(14), recomputed from the recorded plant pose and the
recorded reference at the same instant (the controllers' own ``err.*`` are
one step behind the pose)::

    e = p_d - p,   e_d = |e|,   e_o = (e . o) / e_d,   e_t = (e . t) / e_d

with o, t the second and third columns of R = [n o t] (``pose.R12, R22,
R32`` and ``pose.R13, R23, R33``); at e_d = 0, e_o = e_t = 0.

Funnels (Sec. II-A, eq. (17)), with t measured from t = 0 as in the
controller::

    rho_c(t) = (rho_c_0 - rho_c_inf) exp(-l_c t) + rho_c_inf,   c in d, o, t
    xi_d = (e_d - (rho_d + rho_low)/2) / ((rho_d - rho_low)/2),   xi_o = e_o / rho_o,   xi_t = e_t / rho_t

A sample is outside the funnel of channel c when |xi_c| >= 1 (for d: e_d >=
rho_d(t) or e_d <= rho_low); an exit is a maximal run of such samples.

Definitions (every integral by the trapezoidal rule on the recorded
samples; steady state: the samples with t >= ``steady_from``):

- ``rms_ss``, ``peak_ss``: RMS and peak of e_d, |e_o|, |e_t| at steady state;
- ``iae_e_d``: the integral of e_d dt over the whole run [m s];
- ``settling_time``: the first recorded time from which the error stays in
  the rho_inf band to the end (e_d <= rho_d_inf; |e_o| <= rho_o_inf;
  |e_t| <= rho_t_inf); None if the last sample is outside it.  Being closer
  than rho_low is inside the band here (it is never worse tracking), but it
  is a funnel exit (``exits_below_rho_low``; ``exits_above_rho_d`` counts
  the others, e_d >= rho_d(t): the position bound a controller must keep);
- per wrench channel X [N], M, N [N m]: ``int_abs`` = int |tau| dt,
  ``int_sq`` = int tau^2 dt, ``total_variation`` = sum_k |tau_k - tau_{k-1}|
  (chattering; on the recorded samples, so a lower bound of the variation
  at the communication step when the recording is coarser), the same at
  steady state, ``peak_abs`` = max |tau|; on the controller's demand
  ``tau.*`` (``effort``) and, with a wrench allocator in the loop, on the
  wrench it expects from its saturated commands ``alloc.*``
  (``effort_allocated``: what the fins and the propeller can give);
- time in saturation [s] of each recorded Boolean flag (the allocator's
  ``sat.*``, the controller's own ``sat.*`` limits): sum over k >= 1 of
  flag_k (t_k - t_{k-1}).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from auvppc.control import PpcParams

__all__ = ["Roles", "ORIENTATION_CHANNELS", "WRENCH", "tracking_errors", "funnel_rho", "normalized",
           "exits", "settling_time_into_band", "trapezoid", "controller_metrics"]

#: The funnels both controllers are judged by (PPC's velocity funnels need PPC's own u_d, q_d, r_d).
ORIENTATION_CHANNELS = ("d", "o", "t")
#: The wrench channels, as ``tau.*`` of both controllers.
WRENCH = ("X", "M", "N")


def trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    """int y dt by the trapezoidal rule (0 for fewer than two samples)."""
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


@dataclass(frozen=True)
class Roles:
    """Component names of a closed loop, by the part they play.

    Parameters
    ----------
    controller, plant, reference
        Instance names of the controller (``tau.*`` out), the plant
        (``pose.*`` out) and the reference (``ref.*`` out).
    allocator
        Instance name of a wrench allocator (``sat.*`` flags), or None.
    """

    controller: str = "controller"
    plant: str = "plant"
    reference: str = "reference"
    allocator: str | None = None


def tracking_errors(data: np.ndarray, roles: Roles = Roles()) -> dict[str, np.ndarray]:
    """e_d [m], e_o, e_t [1] of eqs. (11)-(14) at every recorded sample.

    Raises
    ------
    KeyError
        Naming the missing column, if the pose or the reference was not recorded.
    """
    names = set(data.dtype.names or ())
    p, r = roles.plant, roles.reference
    need = [f"{p}.pose.{c}" for c in ("x", "y", "z", "R12", "R22", "R32", "R13", "R23", "R33")]
    need += [f"{r}.ref.{c}" for c in "xyz"]
    missing = [n for n in need if n not in names]
    if missing:
        raise KeyError(f"tracking errors need the recorded columns {missing}; record "
                       f"'{p}.pose.*' and '{r}.ref.*'")
    e = np.stack([data[f"{r}.ref.{c}"] - data[f"{p}.pose.{c}"] for c in "xyz"])
    o = np.stack([data[f"{p}.pose.R{i}2"] for i in (1, 2, 3)])
    tt = np.stack([data[f"{p}.pose.R{i}3"] for i in (1, 2, 3)])
    e_d = np.sqrt(np.sum(e * e, axis=0))
    safe = np.where(e_d > 0.0, e_d, 1.0)
    e_o = np.where(e_d > 0.0, np.sum(e * o, axis=0) / safe, 0.0)
    e_t = np.where(e_d > 0.0, np.sum(e * tt, axis=0) / safe, 0.0)
    return {"e_d": e_d, "e_o": e_o, "e_t": e_t}


def funnel_rho(t: np.ndarray, params: PpcParams) -> dict[str, np.ndarray]:
    """rho_d [m], rho_o, rho_t [1] at times ``t`` [s]."""
    out = {}
    for ch in ORIENTATION_CHANNELS:
        f = params.funnel(ch)
        out[ch] = (f.rho_0 - f.rho_inf) * np.exp(-f.l * np.asarray(t, dtype=float)) + f.rho_inf
    return out


def normalized(err: Mapping[str, np.ndarray], rho: Mapping[str, np.ndarray], rho_low: float) -> dict[str, np.ndarray]:
    """xi_d, xi_o, xi_t of eq. (17) (before any saturation)."""
    half = 0.5 * (rho["d"] - rho_low)
    return {"d": (err["e_d"] - 0.5 * (rho["d"] + rho_low)) / half,
            "o": err["e_o"] / rho["o"], "t": err["e_t"] / rho["t"]}


def exits(outside: np.ndarray) -> int:
    """Number of maximal runs of True in ``outside`` (funnel exits, episodes)."""
    m = np.asarray(outside, dtype=bool)
    if not m.any():
        return 0
    return int(m[0]) + int(np.count_nonzero(m[1:] & ~m[:-1]))


def settling_time_into_band(t: np.ndarray, inside: np.ndarray) -> float | None:
    """First ``t[k]`` with ``inside[k:]`` all true; None if ``inside[-1]`` is false."""
    m = np.asarray(inside, dtype=bool)
    if len(m) == 0 or not m[-1]:
        return None
    bad = np.flatnonzero(~m)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


def _stats(x: np.ndarray) -> dict[str, float | None]:
    if len(x) == 0:
        return {"rms_ss": None, "peak_ss": None}
    return {"rms_ss": float(np.sqrt(np.mean(x * x))), "peak_ss": float(np.max(np.abs(x)))}


def _effort(data: np.ndarray, t: np.ndarray, ss: np.ndarray, prefix: str, names: set[str]) -> dict[str, dict]:
    effort = {}
    for w in WRENCH:
        if prefix + w not in names:
            continue
        tau = np.asarray(data[prefix + w], dtype=float)
        effort[w] = {"int_abs": trapezoid(np.abs(tau), t), "int_sq": trapezoid(tau * tau, t),
                     "total_variation": float(np.sum(np.abs(np.diff(tau)))),
                     "total_variation_ss": float(np.sum(np.abs(np.diff(tau[ss])))) if ss.any() else None,
                     "peak_abs": float(np.max(np.abs(tau)))}
    return effort


def _flag_time(t: np.ndarray, flag: np.ndarray) -> float:
    f = np.asarray(flag).astype(bool)
    return float(np.sum(np.diff(t)[f[1:]])) if len(t) > 1 else 0.0


def controller_metrics(data: np.ndarray, params: PpcParams, steady_from: float, roles: Roles = Roles(),
            flags: Sequence[str] | None = None) -> dict[str, Any]:
    """The comparison figures of one run (JSON-ready; the module docstring defines each).

    Parameters
    ----------
    data : structured array, shape (n,)
        The recording: ``time`` [s], the plant's ``pose.*``, the reference's
        ``ref.*``, the controller's ``tau.*`` and any Boolean flags.
    params : PpcParams
        PPC's funnels (the scenario's PPC parameters), applied to every controller.
    steady_from : float
        Start of the steady-state window [s].
    roles : Roles
        Component names.
    flags : sequence of str, optional
        Boolean columns to report as time in saturation; default every
        recorded ``<allocator>.sat.*`` and ``<controller>.sat.*``.

    Returns
    -------
    dict
        ``samples``, ``t_end``, ``errors`` (per e_d, e_o, e_t: ``rms_ss``,
        ``peak_ss``), ``iae_e_d``, ``settling_time`` (d, o, t),
        ``effort`` (per X, M, N), ``effort_allocated`` (the same, of the
        allocator's ``alloc.*``, if recorded), ``saturation_time`` (per flag column),
        ``funnel`` (``exits``, ``exits_below_rho_low``, ``exits_above_rho_d``, ``first_exit_time``,
        ``peak_abs_xi``, ``held``).
    """
    t = np.asarray(data["time"], dtype=float)
    out: dict[str, Any] = {"samples": int(len(t)), "t_end": float(t[-1]) if len(t) else None,
                           "steady_from": float(steady_from)}
    if len(t) == 0:
        return out
    err = tracking_errors(data, roles)
    rho = funnel_rho(t, params)
    xi = normalized(err, rho, params.rho_low)
    ss = t >= steady_from
    out["steady_samples"] = int(np.count_nonzero(ss))
    out["errors"] = {name: _stats(err[name][ss]) for name in ("e_d", "e_o", "e_t")}
    out["iae_e_d"] = trapezoid(err["e_d"], t)
    bands = {"d": err["e_d"] <= params.rho_d_inf, "o": np.abs(err["e_o"]) <= params.rho_o_inf,
             "t": np.abs(err["e_t"]) <= params.rho_t_inf}
    out["settling_time"] = {ch: settling_time_into_band(t, bands[ch]) for ch in ORIENTATION_CHANNELS}
    names = set(data.dtype.names or ())
    out["effort"] = _effort(data, t, ss, f"{roles.controller}.tau.", names)
    if roles.allocator and f"{roles.allocator}.alloc.X" in names:  # what the actuators give, after saturation
        out["effort_allocated"] = _effort(data, t, ss, f"{roles.allocator}.alloc.", names)
    if flags is None:
        prefixes = [f"{roles.controller}.sat."] + ([f"{roles.allocator}.sat."] if roles.allocator else [])
        flags = [n for n in data.dtype.names if any(n.startswith(pre) for pre in prefixes)]
    out["saturation_time"] = {f: _flag_time(t, data[f]) for f in flags}
    outside = {ch: np.abs(xi[ch]) >= 1.0 for ch in ORIENTATION_CHANNELS}
    first = {}
    for ch in ORIENTATION_CHANNELS:
        idx = np.flatnonzero(outside[ch])
        first[ch] = float(t[idx[0]]) if len(idx) else None
    peak = {ch: float(np.max(np.abs(xi[ch]))) for ch in ORIENTATION_CHANNELS}
    n_exits = {ch: exits(outside[ch]) for ch in ORIENTATION_CHANNELS}
    out["funnel"] = {"exits": n_exits, "exits_below_rho_low": exits(err["e_d"] <= params.rho_low),
                     "exits_above_rho_d": exits(err["e_d"] >= rho["d"]),
                     "first_exit_time": first, "peak_abs_xi": {k: (v if math.isfinite(v) else None)
                                                               for k, v in peak.items()},
                     "held": bool(all(n == 0 for n in n_exits.values()))}
    return out
