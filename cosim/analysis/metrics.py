"""Figures of merit of a closed-loop run: funnel margins, steady-state
errors against the paper's specifications, control effort.

Works on the recorded structured array (``time`` plus ``component.variable``
columns) of :func:`cosim.master.run`; the controller's own ``xi_peak.*`` and
``funnel.violations`` outputs cover every communication point, so peaks are
exact even when the recording is coarser than the step.
"""

from __future__ import annotations

import math
import platform
from typing import Any, Mapping

import numpy as np

from auvppc.control import CHANNELS, PpcParams

#: Steady-state specifications of the paper's Sec. V.
SPEC_E_D_MAX = 0.1    # m
SPEC_E_OT_MAX = 0.01  # 1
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


def _col(data: np.ndarray, name: str) -> np.ndarray | None:
    return data[name] if name in (data.dtype.names or ()) else None


def json_ready(obj: Any) -> Any:
    """``obj`` with every non-finite float as None and numpy scalars as Python
    numbers, so that :func:`json.dumps` writes strict JSON."""
    if isinstance(obj, Mapping):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path, obj: Any) -> None:
    """Write ``obj`` as strict, indented JSON, atomically."""
    import json

    from ..engine.io import write_text

    write_text(path, json.dumps(json_ready(obj), indent=2, allow_nan=False) + "\n")


def versions() -> dict[str, str]:
    import fmpy
    import pythonfmu

    import auvppc
    return {"auvppc": auvppc.__version__, "fmpy": fmpy.__version__, "pythonfmu": pythonfmu.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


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
    viol = _col(data, f"{c}funnel.violations")
    out["violations"] = int(viol[-1]) if viol is not None else None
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
