"""Figures of merit of a recorded closed-loop run, once for every study.

Pure functions of the recorded structured array (``time`` plus
``component.variable`` columns, as :func:`cosim.engine.master.run` returns
and ``results.csv`` holds) and of PPC's performance functions; nothing here
runs an FMU.  The small functions (the controller's own funnel record
:func:`own_funnel`, :func:`settling_time`, :func:`steady_from`,
:func:`trapezoid`, the errors and funnels of eqs. (11)-(17)) are shared by
the three views: :func:`summarize` (``cosim run``'s ``summary.json``),
:func:`funnel_row` (a campaign row's columns) and
:func:`controller_metrics` (a comparison's figures, the same funnels for
every controller).  ``docs/metrics.md`` defines every figure.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from auvppc.control import CHANNELS, PpcParams

from .exits import first_exit, is_strict_exit
from .records import json_ready, versions, write_json  # noqa: F401  (their one home; kept importable here)
from .roles import Roles

__all__ = ["SPEC_E_D_MAX", "SPEC_E_OT_MAX", "ORIENTATION_CHANNELS", "WRENCH", "settling_time", "steady_from",
           "trapezoid", "own_funnel", "summarize", "funnel_row", "tracking_errors", "funnel_rho", "normalized",
           "exits", "settling_time_into_band", "controller_metrics"]

#: Steady-state specifications of the paper's Sec. V.
SPEC_E_D_MAX = 0.1    # m
SPEC_E_OT_MAX = 0.01  # 1
#: The funnels every controller is judged by (PPC's velocity funnels need PPC's own u_d, q_d, r_d).
ORIENTATION_CHANNELS = ("d", "o", "t")
#: The wrench channels, as ``tau.*`` of both controllers.
WRENCH = ("X", "M", "N")
_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz


def settling_time(params: PpcParams, fraction: float = 0.01) -> float:
    """First time at which every position/orientation funnel is within
    ``fraction`` of its steady value: rho(t) - rho_inf <= fraction rho_inf."""
    worst = 0.0
    for ch in ("d", "o", "t"):
        f = params.funnel(ch)
        gap = abs(f.rho_0 - f.rho_inf)
        if gap > 0 and f.l > 0:
            worst = max(worst, math.log(gap / (fraction * f.rho_inf)) / f.l)
        elif gap > 0:
            worst = math.inf
    return worst


def steady_from(params: PpcParams, t0: float, t1: float) -> float:
    """Start [s] of the steady-state window of a run recorded over [t0, t1]: the
    :func:`settling_time` of its funnels, or its last quarter if it ends before that."""
    ts = settling_time(params)
    return ts if ts <= t1 else t0 + 0.75 * (t1 - t0)


def trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    """int y dt by the trapezoidal rule (0 for fewer than two samples)."""
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def own_funnel(data: np.ndarray, controller: str) -> tuple[dict[str, float], int | None]:
    """PPC's own record of its funnels at the last recorded row.

    Returns
    -------
    peaks : dict
        ``xi_peak.<c>`` per recorded channel c (peak |xi| over every
        communication point so far, so exact whatever the recording interval).
    violations : int or None
        ``funnel.violations`` (exit episodes so far); None if not recorded.
    """
    names = data.dtype.names or ()
    if not len(data):
        return {}, None
    peaks = {ch: float(data[f"{controller}.xi_peak.{ch}"][-1]) for ch in CHANNELS
             if f"{controller}.xi_peak.{ch}" in names}
    vcol = f"{controller}.funnel.violations"
    return peaks, (int(data[vcol][-1]) if vcol in names else None)


def _col(data: np.ndarray, name: str) -> np.ndarray | None:
    return data[name] if name in (data.dtype.names or ()) else None


def summarize(data: np.ndarray, controller_params: Mapping[str, Any] | None = None,
              controller: str = "controller", wall_time: float | None = None,
              steps: int | None = None, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Summary dictionary (JSON-ready) of a recorded run.

    Parameters
    ----------
    data : structured array
        ``time`` and ``<controller>.xi.*``, ``.err.*``, ``.tau.*``,
        ``.xi_peak.*``, ``.funnel.*`` columns (missing ones are skipped).
    controller_params : mapping
        The controller's parameters (FMU names); defaults fill the rest.
    """
    cp = {k: v for k, v in dict(controller_params or {}).items() if k != "strict"}
    try:
        P = PpcParams(**cp)
    except (TypeError, ValueError):  # parameters the controller itself refused: its defaults for the funnels
        P = PpcParams()
    t = data["time"]
    c = controller + "."
    if len(t) == 0:  # a run that failed before its first recorded row: a valid, empty outcome
        out = {"t_start": None, "t_end": None, "samples": 0, "funnel": {}, "violations": None,
               "funnel_held": None, "steady_state": {}, "control_effort": {}}
        if wall_time is not None:
            out["wall_time_s"] = float(wall_time)
        out["macro_steps"] = int(steps or 0)
        out["versions"] = versions()
        if extra:
            out.update(extra)
        return out
    out: dict[str, Any] = {"t_start": float(t[0]), "t_end": float(t[-1]), "samples": int(len(t))}
    channels = {}
    for i, ch in enumerate(CHANNELS):
        xi = _col(data, f"{c}xi.{ch}")
        peak_col = _col(data, f"{c}xi_peak.{ch}")
        if xi is None and peak_col is None:
            continue
        peak = float(np.max(np.abs(xi))) if xi is not None else 0.0
        if peak_col is not None:
            peak = max(peak, float(peak_col[-1]))
        exit_t = None
        if xi is not None:
            idx = np.nonzero(np.abs(xi) >= 1.0)[0]
            exit_t = float(t[idx[0]]) if len(idx) else None
        t_peak = float(t[int(np.argmax(np.abs(xi)))]) if xi is not None else None
        channels[ch] = {"peak_abs_xi": peak, "margin": 1.0 - peak, "time_of_recorded_peak": t_peak,
                        "first_exit_time": exit_t}
    out["funnel"] = channels
    _, out["violations"] = own_funnel(data, controller)
    viol = _col(data, f"{c}funnel.violations")
    ok = _col(data, f"{c}funnel.ok")
    if ok is not None:
        bad = np.nonzero(~ok.astype(bool))[0]
        out["first_recorded_funnel_exit"] = float(t[bad[0]]) if len(bad) else None
    out["funnel_held"] = (out["violations"] == 0 if viol is not None else None)
    if channels:
        out["funnel_held"] = bool(out["funnel_held"] is not False and all(v["peak_abs_xi"] < 1.0 for v in channels.values()))
    # steady state
    t_ss = settling_time(P)
    ss = {"from_time": t_ss, "spec": {"e_d": [P.rho_low, SPEC_E_D_MAX], "abs_e_o_max": SPEC_E_OT_MAX,
                                       "abs_e_t_max": SPEC_E_OT_MAX}}
    mask = t >= t_ss
    e_d, e_o, e_t = (_col(data, f"{c}err.{n}") for n in ("e_d", "e_o", "e_t"))
    if e_d is not None and mask.any():
        ss.update(e_d_min=float(e_d[mask].min()), e_d_max=float(e_d[mask].max()),
                  e_d_mean=float(e_d[mask].mean()), e_d_final=float(e_d[-1]),
                  abs_e_o_max=float(np.abs(e_o[mask]).max()), abs_e_t_max=float(np.abs(e_t[mask]).max()))
        ss["e_d_within_spec"] = bool(ss["e_d_min"] > P.rho_low and ss["e_d_max"] < SPEC_E_D_MAX)
        ss["e_o_within_spec"] = bool(ss["abs_e_o_max"] < SPEC_E_OT_MAX)
        ss["e_t_within_spec"] = bool(ss["abs_e_t_max"] < SPEC_E_OT_MAX)
        ss["meets_paper_specs"] = bool(ss["e_d_within_spec"] and ss["e_o_within_spec"] and ss["e_t_within_spec"])
    elif e_d is not None:
        ss["note"] = f"the run ends before the funnels settle (t = {t_ss:.1f} s); no steady-state figures"
    out["steady_state"] = ss
    effort = {}
    for n, unit in (("X", "N.s"), ("M", "N.m.s"), ("N", "N.m.s")):
        col = _col(data, f"{c}tau.{n}")
        if col is not None:
            effort[f"int_abs_{n}"] = float(_trapezoid(np.abs(col), t))
            effort[f"max_abs_{n}"] = float(np.max(np.abs(col)))
    if effort:
        effort["note"] = "integrals by the trapezoidal rule on the recorded samples"
    out["control_effort"] = effort
    sim = float(t[-1] - t[0])
    if wall_time is not None:
        out["wall_time_s"] = float(wall_time)
        out["real_time_factor"] = sim / wall_time if wall_time > 0 else None
        if steps:
            out["us_per_macro_step"] = wall_time / steps * 1e6
    if steps is not None:
        out["macro_steps"] = int(steps)
    out["versions"] = versions()
    if extra:
        out.update(extra)
    return out


def funnel_row(data: np.ndarray, ctrl: str, plant: str, step: float, steady: float | None,
               controller_params: Mapping[str, Any], error: Any = None) -> dict[str, Any]:
    """A campaign row's figures of merit of one (possibly partial) recorded run.

    ``peak_<c>``, ``peak_max``, ``margin``, ``worst_channel``, ``violations``
    (:func:`own_funnel`); ``first_exit_t``, ``first_exit_channels``,
    ``first_exit_source`` (:func:`cosim.analysis.exits.first_exit`, or the
    strict stop of ``error``); ``ss_from``, ``e_d_min``, ``e_d_max``,
    ``e_d_final`` (the controller's ``err.e_d`` from ``steady``, default
    :func:`steady_from`); ``max_abs_<s>`` of the plant's ``nu.<s>``; ``t_end``.
    """
    row: dict[str, Any] = {}
    names = data.dtype.names or ()
    n = len(data)
    row["t_end"] = float(data["time"][-1]) if n else None
    own, viol = own_funnel(data, ctrl)
    for ch in CHANNELS:
        row[f"peak_{ch}"] = own.get(ch)
    if own:
        worst = max(own, key=lambda c: (own[c] if math.isfinite(own[c]) else math.inf))
        row["peak_max"], row["worst_channel"] = own[worst], worst
        row["margin"] = 1.0 - own[worst]
    else:
        row["peak_max"] = row["worst_channel"] = row["margin"] = None
    row["violations"] = viol
    row["first_exit_t"] = row["first_exit_channels"] = row["first_exit_source"] = None
    ex = first_exit(data, ctrl, step)
    if ex is not None:
        row["first_exit_t"], row["first_exit_channels"], row["first_exit_source"] = ex.time, ex.label, ex.source
    elif error is not None and is_strict_exit(error, ctrl):
        # the discarded step is not recorded: its time from the error (data), the
        # channel nearest its bound at the last recorded point
        last = {ch: abs(float(data[f"{ctrl}.xi.{ch}"][-1])) for ch in CHANNELS
                if n and f"{ctrl}.xi.{ch}" in names}
        row["first_exit_t"] = float(error.time)
        row["first_exit_channels"] = max(last, key=last.get) if last else None
        row["first_exit_source"] = "strict"
    row["ss_from"] = row["e_d_min"] = row["e_d_max"] = row["e_d_final"] = None
    if n:
        t = data["time"]
        if steady is None:
            cp = {k: v for k, v in controller_params.items() if k != "strict"}
            ss = steady_from(PpcParams(**cp), float(t[0]), float(t[-1]))
        else:
            ss = steady
        mask = t >= ss - 1e-9
        ecol = f"{ctrl}.err.e_d"
        if ecol in names and mask.any():
            e = data[ecol][mask]
            row.update(ss_from=float(ss), e_d_min=float(e.min()), e_d_max=float(e.max()), e_d_final=float(e[-1]))
    for s in ("u", "v", "w", "p"):
        col = f"{plant}.nu.{s}"
        row[f"max_abs_{s}"] = float(np.max(np.abs(data[col]))) if n and col in names else None
    return row


# ------------------------------------------------------------------ the comparison's figures (docs/metrics.md)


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
    """The comparison figures of one run (JSON-ready; docs/metrics.md defines each).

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
