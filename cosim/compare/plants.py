"""The comparison on perturbed plants: the same gains, the plant's masses and dampings scaled.

Cases (as the robustness campaigns): every mass m_u..m_r and every damping
X_u..N_r of the scenario's ``AuvPlant`` scaled by 0.5 and by 2, one at a
time, and all masses and all dampings together (the four corners
{0.5, 2} x {0.5, 2}); only the slender class is kept (m_v >= m_u and
m_w >= m_u after scaling: beyond it the Munk coupling destabilizes the
plant itself, docs/facts.md §3).  Each case runs with every
controller, untouched: PPC with the scenario's parameters, LOS-PID with
its rule's tuning on the *nominal* plant (:func:`cosim.compare.tuning.lospid_parameters`,
optionally on a nominal model with an error).  Nothing is tuned per plant.

Each run is a case of the study runner (:mod:`cosim.studies.runner`, on the
shared pool), reduced in its worker process to one row (:func:`row`) of
:func:`cosim.analysis.metrics.controller_metrics` with its outcome; no recording is kept.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from auvppc.vehicle import DAMPING_NAMES, MASS_NAMES, TORPEDO_215

from ..analysis.records import cell as _f
from ..studies.runner import Case, Outcome, execute, one_line, refused
from ..studies.runner import run_cases as run_cases_on_pool
from .swap import CONTROLLERS

__all__ = ["FACTORS", "plant_cases", "row", "run_case", "run_cases", "study", "markdown"]

#: The scale factors of the study (as the campaigns' range [0.5, 2]).
FACTORS = (0.5, 2.0)


def _is_slender(p: Mapping[str, float]) -> bool:
    return p["m_v"] >= p["m_u"] and p["m_w"] >= p["m_u"]


def plant_cases(nominal: Mapping[str, float] | None = None,
                factors: Sequence[float] = FACTORS) -> tuple[list[tuple[str, dict[str, float]]], list[str]]:
    """The perturbed plants: ``[(label, {parameter: value})]`` of the slender class, and the labels dropped.

    Parameters
    ----------
    nominal : mapping, optional
        The nominal masses and dampings (the scenario's plant); default the
        215-kg torpedo (:data:`auvppc.vehicle.TORPEDO_215`).
    factors : sequence of float
        The scale factors.
    """
    nom = {n: float(getattr(TORPEDO_215, n)) for n in MASS_NAMES + DAMPING_NAMES}
    nom.update({k: float(v) for k, v in dict(nominal or {}).items() if k in nom})
    raw: list[tuple[str, dict[str, float]]] = [("nominal", {})]
    for n, f in itertools.product(MASS_NAMES + DAMPING_NAMES, factors):
        raw.append((f"{n} x{f:g}", {n: f}))
    for fm, fd in itertools.product(factors, factors):
        raw.append((f"masses x{fm:g}, dampings x{fd:g}",
                    {**{n: fm for n in MASS_NAMES}, **{n: fd for n in DAMPING_NAMES}}))
    kept, dropped = [], []
    for label, scale in raw:
        p = {n: nom[n] * scale.get(n, 1.0) for n in nom}
        if _is_slender(p):
            kept.append((label, {n: p[n] for n in scale}))
        else:
            dropped.append(label)
    return kept, dropped


def row(m: Mapping[str, Any]) -> dict[str, Any]:
    """The figures of one perturbed run, from its :func:`.metrics.controller_metrics`."""
    out: dict[str, Any] = {"t_end": m.get("t_end")}
    if not m.get("samples"):
        return out
    fu = m["funnel"]
    out["held"] = fu["held"]
    out["exits"] = sum(fu["exits"].values())
    out["exits_above_rho_d"] = fu["exits_above_rho_d"]
    out["first_exit"] = min((v for v in fu["first_exit_time"].values() if v is not None), default=None)
    out["e_d_rms_ss"] = m["errors"]["e_d"]["rms_ss"]
    out["e_d_peak_ss"] = m["errors"]["e_d"]["peak_ss"]
    out["iae_e_d"] = m["iae_e_d"]
    for w, e in m["effort"].items():
        out[f"int_abs_{w}"] = e["int_abs"]
        out[f"peak_abs_{w}"] = e["peak_abs"]
    out["saturated_s"] = dict(m.get("saturation_time") or {})
    return out


def run_case(scenario: str, overrides: Mapping[str, Any], controller: str,
             fmu_dir: str | None = None, parameters: Mapping[str, float] | None = None) -> dict[str, Any]:
    """Run ``scenario`` with ``overrides`` and ``controller`` (with ``parameters``) in its place; one :func:`row`."""
    return _row_of(Case((scenario, controller), scenario=scenario, overrides=dict(overrides), fmu_dir=fmu_dir,
                        extra={"controller": controller, "parameters": parameters}))


def _row_of(case: Case) -> dict[str, Any]:
    """:func:`row` of one case, with its outcome (:class:`cosim.studies.runner.Outcome`)."""
    from ..analysis.metrics import controller_metrics
    from ..engine.errors import CosimError
    from .runner import ppc_params, steady_window
    from .swap import swap_controller

    key = case.extra["controller"]
    loaded = []

    def swap(system):
        loaded.append(system)  # PPC's funnels judge every controller: take them before the swap
        return swap_controller(system, CONTROLLERS[key], case.extra.get("parameters"))

    r = execute(case, prepare=swap)
    if r.error is not None and not isinstance(r.error, CosimError):  # not a run of the FMUs: a failed row
        raise r.error
    params, _ = ppc_params(loaded[0])
    out = row(controller_metrics(r.data, params, steady_window(params, r.system.stop_time), r.roles))
    out["completed"] = r.error is None
    out["outcome"] = r.outcome.value
    if "held" in out:  # a run that stopped early did not hold its funnel to the end
        out["held"] = bool(out["held"] and out["completed"])
    if r.error is not None:
        out["failure"] = str(r.error).splitlines()[0][:500][:200]
    viol = f"{r.roles.controller}.funnel.violations"
    if len(r.data) and viol in (r.data.dtype.names or ()):
        out["own_violations"] = int(r.data[viol][-1])
    out["wall_s"] = r.wall_time
    return out


def _worker(case: Case) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        r = _row_of(case)
    except Exception as exc:  # a row, never a lost study
        r = {"completed": False, "outcome": refused(exc).value, "failure": f"{type(exc).__name__}: {exc}"[:300],
             "wall_s": time.perf_counter() - t0}
    return {"plant": case.extra["plant"], "controller": case.extra["controller"], **r}


def _failed(case: Case, outcome: Outcome, message: str) -> dict[str, Any]:
    return {"plant": case.extra["plant"], "controller": case.extra["controller"], "completed": False,
            "outcome": outcome.value, "failure": one_line(message, 300), "wall_s": None}


def run_cases(jobs: Sequence[tuple], workers: int = 2) -> list[dict[str, Any]]:
    """Run ``(label, scenario, overrides, controller, fmu_dir, parameters)`` jobs on the study runner's pool, in
    order."""
    cases = [Case(i, scenario=scenario, overrides=dict(ov), fmu_dir=fdir,
                  extra={"plant": label, "controller": controller, "parameters": params})
             for i, (label, scenario, ov, controller, fdir, params) in enumerate(jobs)]
    return run_cases_on_pool(cases, _worker, max(1, workers), _failed)


def study(scenario: str | Path, controllers: Sequence[str] = ("ppc", "los-pid"),
          stop_time: float | None = None, workers: int = 2,
          overrides: Mapping[str, Any] | None = None, model_error: float = 0.0) -> dict[str, Any]:
    """Every slender perturbed plant (:func:`plant_cases`) with every controller.

    Parameters
    ----------
    scenario : str or Path
        A scenario whose plant is an ``AuvPlant`` (its masses and dampings are scaled).
    controllers : sequence of str
        Keys of :data:`.swap.CONTROLLERS`.
    stop_time : float, optional
        A shortened horizon [s] (the steady-state window then follows
        :func:`.runner.steady_window`); default the scenario's.
    workers : int
        Worker processes of the pool.
    overrides : mapping, optional
        Further overrides of the scenario (``--set``).
    model_error : float
        Relative error of the nominal model LOS-PID is tuned on (:func:`cosim.compare.tuning.lospid_rule`).

    Returns
    -------
    dict
        ``scenario``, ``stop_time``, ``steady_from``, ``dropped`` (the
        non-slender cases), ``rows`` (one per plant and controller) and
        ``wall_time_s``.
    """
    from .. import scenarios
    from ..build.paths import fmu_dir
    from .runner import ppc_params, steady_window, tunings
    from .swap import roles_of

    unknown = [k for k in controllers if k not in CONTROLLERS]
    if unknown:
        raise ValueError(f"unknown controllers {unknown}; choose from {', '.join(CONTROLLERS)}")
    base = dict(overrides or {})
    if stop_time is not None:
        base["system.stop_time"] = stop_time
    system = scenarios.load(scenario, base)
    roles = roles_of(system)
    plant = system.component(roles.plant)
    if Path(str(plant.fmu)).stem != "AuvPlant":
        raise ValueError(f"the perturbed-plant study scales AuvPlant's masses and dampings; the plant of "
                         f"{system.name!r} is {Path(str(plant.fmu)).stem}; use the paper scenario")
    cases, dropped = plant_cases(plant.parameters)
    tuned = tunings(system, controllers, model_error)   # on the nominal plant, once
    params, _ = ppc_params(system)
    steady_from = steady_window(params, system.stop_time)
    jobs = []
    for label, values in cases:
        ov = {**base, **{f"{roles.plant}.{k}": v for k, v in values.items()}}
        for key in controllers:
            jobs.append((label, str(scenarios.scenario_path(scenario)), ov, key, str(fmu_dir()), tuned.get(key)))
    t0 = time.perf_counter()
    rows = run_cases(jobs, workers)
    return {"scenario": system.name, "stop_time": system.stop_time, "step": system.step,
            "steady_from": steady_from, "controllers": list(controllers),
            "model_error": model_error, "tunings": tuned, "dropped": dropped, "rows": rows, "wall_time_s": time.perf_counter() - t0, "workers": workers}


def markdown(rec: Mapping[str, Any]) -> str:
    """``plants.md``: one line per plant, the controllers side by side, and a count per controller."""
    ctrls = rec["controllers"]
    by = {(r["plant"], r["controller"]): r for r in rec["rows"]}
    plants = list(dict.fromkeys(r["plant"] for r in rec["rows"]))
    head = ["plant"]
    for k in ctrls:
        head += [f"{k}: funnel (exits; e_d >= rho_d)", f"{k}: e_d RMS / peak [m]", f"{k}: int \\|X\\|, \\|M\\|, \\|N\\| dt",
                 f"{k}: saturated [s]"]
    err = rec.get("model_error", 0.0) or 0.0
    lines = [f"# {rec['scenario']}: perturbed slender plants, same gains"
             + (f" (LOS-PID tuned on a nominal model {err:+.0%} wrong)" if err else ""),
             "",
             f"{rec['stop_time']:g} s at h = {rec['step']:g} s; steady state from t = {rec['steady_from']:.1f} s; "
             f"left out (not slender): {', '.join(rec['dropped']) or 'none'}. Funnel: PPC's d, o, t funnels "
             f"on the recorded samples (for PPC its own count at every step in brackets).",
             "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in plants:
        cells = [p]
        for k in ctrls:
            r = by.get((p, k), {})
            if not r.get("completed", False) and "held" not in r:
                cells += [f"failed: {r.get('failure', '?')[:60]}", "-", "-", "-"]
                continue
            own = f" [{r['own_violations']}]" if "own_violations" in r else ""
            lost = "" if r.get("completed") else f", stopped at {_f(r.get('t_end'), '.1f')} s"
            cells.append(f"{'held' if r.get('held') else 'exit'} ({r.get('exits', '-')}; "
                         f"{r.get('exits_above_rho_d', '-')}){own}{lost}")
            cells.append(f"{_f(r.get('e_d_rms_ss'), '.4f')} / {_f(r.get('e_d_peak_ss'), '.4f')}")
            cells.append(", ".join(_f(r.get(f'int_abs_{w}'), '.4g') for w in "XMN"))
            sat = {n.split(".", 1)[1]: v for n, v in (r.get("saturated_s") or {}).items() if v}
            cells.append(", ".join(f"{n} {v:.2f}" for n, v in sat.items()) or ("0" if "saturated_s" in r else "-"))
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| controller | plants | completed | d, o, t funnels held | e_d < rho_d(t) throughout "
              "| own count 0 (PPC, six channels, every step) | e_d RMS < 0.1 m at steady state |",
              "|---|---|---|---|---|---|---|"]
    for k in ctrls:
        rs = [r for r in rec["rows"] if r["controller"] == k]
        held = sum(1 for r in rs if r.get("held"))
        done = sum(1 for r in rs if r.get("completed"))
        tight = sum(1 for r in rs if (r.get("e_d_rms_ss") is not None and r["e_d_rms_ss"] < 0.1))
        bound = sum(1 for r in rs if r.get("completed") and r.get("exits_above_rho_d") == 0)
        own = (str(sum(1 for r in rs if r.get("own_violations") == 0))
               if any("own_violations" in r for r in rs) else "-")
        lines.append(f"| {k} | {len(rs)} | {done} | {held} | {bound} | {own} | {tight} |")
    lines += ["", f"Wall time {rec['wall_time_s']:.0f} s with {rec['workers']} worker processes.", ""]
    return "\n".join(lines)
