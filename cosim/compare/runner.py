"""Run one scenario with each controller in the controller's place, and report.

:func:`compare` runs the scenario once per controller (:mod:`.swap`), each
run writing its ``results.csv`` and ``system.toml`` to ``<out>/<key>/``,
reduces every recording to :func:`.metrics.controller_metrics` under the *same*
funnels (PPC's, from the scenario's ``PpcController`` parameters), and
writes ``comparison.json``, ``comparison.md``, ``compare_errors.png``
(e_d, e_o, e_t of every controller over PPC's funnels) and
``compare_effort.png`` (the wrench and its running integral of |tau|).

A controller that fails (an FMU error, a refused start) is a row with its
failure and the metrics of whatever it recorded, never a lost comparison.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from auvppc.control import PpcParams

from ..engine.system import System
from .metrics import ORIENTATION_CHANNELS, WRENCH, Roles, controller_metrics, tracking_errors
from .swap import CONTROLLERS, controller_component, roles_of, swap_controller

__all__ = ["ControllerRun", "ppc_params", "steady_window", "run_controller", "compare", "comparison_record",
           "markdown", "COMPARISON_FILES"]

#: Files :func:`compare` writes into its output directory (besides one directory per controller).
COMPARISON_FILES = ("comparison.json", "comparison.md", "compare_errors.png", "compare_effort.png")


@dataclass(frozen=True)
class ControllerRun:
    """One controller's run of the scenario.

    ``data`` is the recording (possibly partial, possibly empty);
    ``failure`` None for a run that reached the stop time.
    """

    key: str
    model: str
    system: System
    roles: Roles
    data: np.ndarray
    failure: dict[str, Any] | None
    wall_time: float
    steps: int
    out_dir: Path | None


def ppc_params(system: System) -> tuple[PpcParams, str]:
    """PPC's parameters in ``system`` (its ``PpcController``), and where they came from.

    The funnels rho(t) of the comparison are these, for every controller.
    A system without a PpcController gets :class:`PpcParams`' defaults (the
    paper's corrected funnels), and the source says so.
    """
    for c in system.components:
        if Path(str(c.fmu)).stem == "PpcController":
            cp = {k: v for k, v in c.parameters.items() if k != "strict"}
            return PpcParams(**cp), f"the parameters of component {c.name!r} (PpcController) of {system.name!r}"
    return PpcParams(), "PpcParams defaults (the system has no PpcController)"


def steady_window(params: PpcParams, stop_time: float) -> float:
    """Start of the steady-state window [s]: when rho_d, rho_o, rho_t are within 1 % of rho_inf
    (:func:`cosim.analysis.settling_time`, the README's window); if the run ends before that,
    its last fifth (say so where it is used)."""
    from ..analysis.metrics import settling_time

    ts = settling_time(params)
    return ts if ts < stop_time else 0.8 * stop_time


def _steady_note(params: PpcParams, stop_time: float) -> str:
    from ..analysis.metrics import settling_time

    ts = settling_time(params)
    if ts < stop_time:
        return f"from t = {ts:.1f} s, when rho_d, rho_o, rho_t are within 1 % of rho_inf"
    return (f"the run ends before the funnels settle (t = {ts:.1f} s): its last fifth, from "
            f"t = {0.8 * stop_time:g} s")


def run_controller(system: System, key: str, out_dir: Path | None = None) -> ControllerRun:
    """Run ``system`` with controller ``key`` (of :data:`.swap.CONTROLLERS`) in the controller's place.

    Writes ``results.csv`` and ``system.toml`` to ``out_dir`` if given.  An
    FMU failure is caught: the run keeps its partial recording and the failure.
    """
    from ..engine.errors import CosimError
    from ..engine.master import batch_call_timeout, run

    sys_k = swap_controller(system, CONTROLLERS[key])
    roles = roles_of(sys_k)
    t0 = time.perf_counter()
    failure = None
    try:
        res = run(sys_k, out_dir=out_dir, call_timeout=batch_call_timeout())
    except CosimError as exc:
        failure = {"component": exc.component, "call": exc.call, "time": exc.time,
                   "message": str(exc).splitlines()[0][:500]}
        res = exc.result
    wall = time.perf_counter() - t0
    if res is None:
        data = np.zeros(0, dtype=[("time", np.float64)])
        return ControllerRun(key, CONTROLLERS[key], sys_k, roles, data, failure, wall, 0, out_dir)
    return ControllerRun(key, CONTROLLERS[key], sys_k, roles, res.data, failure, wall, res.steps, out_dir)


def comparison_record(system: System, runs: Sequence[ControllerRun], params: PpcParams, source: str,
                      steady_from: float, out: Path | None = None) -> dict[str, Any]:
    """The content of ``comparison.json`` (JSON-ready)."""
    rec: dict[str, Any] = {
        "scenario": system.name, "step": system.step, "stop_time": system.stop_time,
        "algorithm": system.algorithm, "output_interval": system.output_interval,
        "steady_from": steady_from,
        "steady_note": _steady_note(params, system.stop_time),
        "funnels": {"source": source, "rho_low": params.rho_low,
                    **{f"{p}_{ch}{s}": getattr(params, f"{p}_{ch}{s}")
                       for ch in ORIENTATION_CHANNELS for p, s in (("rho", "_0"), ("rho", "_inf"), ("l", ""))}},
        "definitions": "cosim/compare/metrics.py (module docstring); errors recomputed from the recorded "
                       "plant pose and reference (eqs. (11)-(14)); integrals by the trapezoidal rule on the "
                       "recorded samples",
        "controllers": {},
    }
    for r in runs:
        entry: dict[str, Any] = {
            "model": r.model, "completed": r.failure is None, "failure": r.failure,
            "run_dir": (str(r.out_dir.relative_to(out)) if out is not None and r.out_dir is not None
                        else (str(r.out_dir) if r.out_dir else None)),
            "roles": {"controller": r.roles.controller, "plant": r.roles.plant,
                      "reference": r.roles.reference, "allocator": r.roles.allocator},
            "parameters": dict(controller_component(r.system).parameters),
            "wall_time_s": r.wall_time, "macro_steps": r.steps,
            "metrics": controller_metrics(r.data, params, steady_from, r.roles),
        }
        names = set(r.data.dtype.names or ())
        viol = f"{r.roles.controller}.funnel.violations"
        if viol in names and len(r.data):  # PPC's own count, at every communication point
            entry["own_funnel_violations"] = int(r.data[viol][-1])
        rec["controllers"][r.key] = entry
    return rec


def _f(v: Any, fmt: str = ".3g") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format(v, fmt)
    return str(v)


def markdown(rec: Mapping[str, Any]) -> str:
    """``comparison.md``: the tracking table and the effort table of a :func:`comparison_record`."""
    lines = [f"# {rec['scenario']}: controllers compared",
             "",
             f"h = {rec['step']:g} s ({rec['algorithm']}), {rec['stop_time']:g} s; steady state: "
             f"{rec['steady_note']}; funnels: {rec['funnels']['source']}. Errors recomputed from "
             f"the recorded pose and reference; definitions: {rec['definitions'].split(';')[0]}.",
             "",
             "| controller | completed | funnel held (exits d, o, t; e_d <= rho_low) | peak \\|xi\\| d, o, t "
             "| e_d RMS / peak [m] | \\|e_o\\| RMS / peak | \\|e_t\\| RMS / peak | IAE e_d [m s] "
             "| settling d, o, t [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key, c in rec["controllers"].items():
        m = c["metrics"]
        if not m.get("samples"):
            lines.append(f"| {key} | no: {c['failure']['message'] if c['failure'] else '-'} |" + " - |" * 7)
            continue
        fu, er, st = m["funnel"], m["errors"], m["settling_time"]
        own = f"; own count {c['own_funnel_violations']}" if "own_funnel_violations" in c else ""
        done = "yes" if c["completed"] else f"no (t = {_f(c['failure']['time'])} s)"
        lines.append(
            f"| {key} | {done} | {_f(fu['held'])} ({', '.join(str(fu['exits'][ch]) for ch in ORIENTATION_CHANNELS)}; "
            f"{fu['exits_below_rho_low']}{own}) | {', '.join(_f(fu['peak_abs_xi'][ch]) for ch in ORIENTATION_CHANNELS)} "
            f"| {_f(er['e_d']['rms_ss'], '.4f')} / {_f(er['e_d']['peak_ss'], '.4f')} "
            f"| {_f(er['e_o']['rms_ss'])} / {_f(er['e_o']['peak_ss'])} "
            f"| {_f(er['e_t']['rms_ss'])} / {_f(er['e_t']['peak_ss'])} | {_f(m['iae_e_d'], '.4g')} "
            f"| {', '.join(_f(st[ch], '.1f') for ch in ORIENTATION_CHANNELS)} |")
    lines += ["",
              "| controller | int \\|tau\\| dt X, M, N | int tau^2 dt X, M, N | sum \\|d tau\\| X, M, N "
              "| steady-state sum \\|d tau\\| X, M, N | peak \\|tau\\| X, M, N | time in saturation [s] |",
              "|---|---|---|---|---|---|---|"]
    for key, c in rec["controllers"].items():
        m = c["metrics"]
        sat = m.get("saturation_time") or {}
        sat_s = ", ".join(f"{k.split('.', 1)[1]} {v:.2f}" for k, v in sat.items()) or "-"
        for label, eff in ((key, m.get("effort") or {}), (f"{key}, allocated", m.get("effort_allocated") or {})):
            if not eff:
                continue

            def row(name: str, fmt: str = ".4g") -> str:
                return ", ".join(_f(eff[w][name], fmt) for w in WRENCH if w in eff)

            lines.append(f"| {label} | {row('int_abs')} | {row('int_sq')} | {row('total_variation')} "
                         f"| {row('total_variation_ss')} | {row('peak_abs')} | {sat_s if label == key else ''} |")
    lines += ["", "Units: X in N, M and N in N m; int |tau| dt in N s or N m s; int tau^2 dt in N^2 s or "
              "N^2 m^2 s. \"allocated\": the wrench the allocator expects from its saturated commands "
              "(alloc.*), against the controller's demand (tau.*). Sum |d tau| is taken on the recorded samples (every "
              f"{_f(rec['output_interval'] or rec['step'])} s).", ""]
    return "\n".join(lines)


def _figures(runs: Sequence[ControllerRun], params: PpcParams, steady_from: float, out: Path, title: str) -> None:
    from ..engine.io import atomic_path
    from ..analysis.plots import comparison_effort_figure, comparison_errors_figure

    curves, efforts = [], []
    for r in runs:
        if len(r.data) < 2:
            continue
        t = r.data["time"]
        curves.append((r.key, t, tracking_errors(r.data, r.roles)))
        names = set(r.data.dtype.names)
        efforts.append((r.key, t, {w: r.data[f"{r.roles.controller}.tau.{w}"] for w in WRENCH
                                   if f"{r.roles.controller}.tau.{w}" in names}))
    if not curves:
        return
    with atomic_path(out / "compare_errors.png") as tmp:
        comparison_errors_figure(curves, tmp, params, steady_from=steady_from,
                                 title=f"{title}: tracking errors over PPC's funnels")
    with atomic_path(out / "compare_effort.png") as tmp:
        comparison_effort_figure(efforts, tmp, title=f"{title}: control effort")


def compare(system: System, controllers: Sequence[str] = ("ppc", "los-pid"),
            out: Path | None = None) -> dict[str, Any]:
    """Run ``system`` with each of ``controllers`` in its controller's place; return the comparison.

    Parameters
    ----------
    system : System
        A loaded scenario with one controller (:func:`.swap.controller_component`).
    controllers : sequence of str
        Keys of :data:`.swap.CONTROLLERS`.
    out : Path, optional
        If given: ``<out>/<key>/results.csv`` and ``system.toml`` per
        controller, and :data:`COMPARISON_FILES` in ``out``, each written atomically.

    Returns
    -------
    dict
        The content of ``comparison.json`` (:func:`comparison_record`).
    """
    unknown = [k for k in controllers if k not in CONTROLLERS]
    if unknown or not controllers:
        raise ValueError(f"unknown controllers {unknown}; choose from {', '.join(CONTROLLERS)}")
    params, source = ppc_params(system)
    steady_from = steady_window(params, system.stop_time)
    runs = [run_controller(system, k, None if out is None else Path(out) / k) for k in controllers]
    rec = comparison_record(system, runs, params, source, steady_from, out=None if out is None else Path(out))
    if out is not None:
        from ..analysis.metrics import write_json
        from ..engine.io import write_text

        out = Path(out)
        write_json(out / "comparison.json", rec)
        write_text(out / "comparison.md", markdown(rec))
        _figures(runs, params, steady_from, out, system.name)
    return rec
