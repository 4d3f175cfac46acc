"""The files of one run beside its ``results.csv``: ``summary.json`` and the figures,
written by ``run`` and by campaign replays (each atomically, all from the same run)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

__all__ = ["RUN_FILES", "FIGURES", "failure_record", "write_outputs", "is_project_system"]

#: Figures a run may write (only those its recording supports; outputs.png for anyone's system).
FIGURES = ("trajectory.png", "errors.png", "actuators.png", "outputs.png")
#: Files ``run`` writes into its output directory.
RUN_FILES = ("results.csv", "system.toml", "summary.json") + FIGURES + ("messages.json", "report.html")


def failure_record(exc: Any) -> dict:
    """The ``failure`` entry of ``summary.json`` for a :class:`~cosim.engine.errors.CosimError`."""
    from .engine.errors import status_name

    msgs = [str(m) for m in exc.messages[-10:]]
    return {"component": exc.component, "call": exc.call, "time": exc.time,
            "status": status_name(exc.status), "detail": exc.detail or None, "messages": msgs,
            "message": str(exc), **({"crash": exc.crash} if getattr(exc, "crash", None) else {})}


def is_project_system(system: Any) -> bool:
    """True if the system has this project's controller role (:func:`cosim.analysis.roles.roles`):
    its figures of merit and figures apply; otherwise a run is summarized generically."""
    from .analysis.roles import roles

    return "controller" in roles(system)


def _remove_stale_figures(out: Path) -> None:
    for name in FIGURES:  # before the new summary lands, so that no reader pairs them
        with contextlib.suppress(FileNotFoundError):
            (out / name).unlink()


def _generic_outputs(result: Any, system: Any, out: Path, failure: dict | None) -> dict:
    """summary.json (:func:`cosim.engine.summary.generic_summary`) and outputs.png of a run of
    anyone's system."""
    from .analysis.plots import outputs_figure
    from .analysis.records import versions, write_json
    from .engine.summary import generic_summary
    from .engine.system import resolve

    res = resolve(system)
    summary = generic_summary(result, res, failure)
    summary["versions"] = versions()
    _remove_stale_figures(out)
    names = set(result.data.dtype.names or ())
    outputs = {c: [f"{c}.{v.name}" for v in res.descriptions[c].modelVariables
                   if v.causality == "output" and f"{c}.{v.name}" in names]
               for c in system.component_names if c in res.descriptions}
    summary["figures"] = ["outputs.png"] if len(result.data) > 1 and any(outputs.values()) else []
    write_json(out / "summary.json", summary)
    if summary["figures"]:
        outputs_figure(result.data, out / "outputs.png", outputs, title=f"{system.name}: recorded outputs")
    summary["files"] = _report(out, result)
    return summary


def write_outputs(result: Any, system: Any, out: Path, failure: dict | None = None) -> dict:
    """summary.json and the figures for a (possibly partial, possibly empty) result; the summary,
    whose ``figures`` lists the figures written.

    A system with this project's roles (:func:`is_project_system`) gets the project's figures
    of merit and the figures whose columns were recorded; any other system the generic summary
    and outputs.png (each component's recorded outputs).

    The verdicts come from the controller's outputs read after the last step
    (``result.final``), not from the last recorded row.  A figure this run does
    not draw is removed, so that no figure of an earlier run in ``out`` stands
    beside this run's summary.
    """
    from auvppc.control import PpcParams

    from .analysis.metrics import settling_time, summarize, write_json
    from .engine.io import atomic_path
    from .analysis.plots import errors_figure, trajectory_figure
    from .analysis.roles import controller_params, roles

    out = Path(out)
    if not is_project_system(system):
        return _generic_outputs(result, system, out, failure)
    cname, cp = controller_params(system)
    extra = {"scenario": system.name, "algorithm": system.algorithm, "step": system.step,
             "stop_time": system.stop_time, "time_reached": result.time_reached,
             "completed": failure is None and result.interrupted is None}
    if failure:
        extra["failure"] = failure
    if result.interrupted:
        extra["interrupted"] = {"reason": result.interrupted, "time_reached": result.time_reached,
                                "macro_steps": result.steps, "in_call": getattr(result, "in_call", None)}
    if getattr(result, "ended", None):
        extra["ended"] = {**result.ended, "time_reached": result.time_reached}
    final = result.with_final() if hasattr(result, "with_final") else result.data
    summary = summarize(final, cp, controller=cname, wall_time=result.wall_time, steps=result.steps, extra=extra)
    if len(final) != len(result.data):  # the verdicts saw one more row than results.csv holds
        summary["samples"] = len(result.data)
        summary["outputs_read_after_last_step_at"] = float(final["time"][-1])
    drawn: set[str] = set()
    _remove_stale_figures(out)
    write_json(out / "summary.json", summary)
    if len(result.data) > 1:
        names = result.data.dtype.names
        found = roles(system)
        plant, ref, dist = (found.get(r, r) for r in ("plant", "reference", "disturbance"))
        if f"{plant}.pose.x" in names and f"{ref}.ref.x" in names:
            with atomic_path(out / "trajectory.png") as tmp:
                trajectory_figure(result.data, tmp, title=f"{system.name}: trajectory",
                                  plant=plant, reference=ref, disturbance=dist)
            drawn.add("trajectory.png")
        if f"{cname}.err.e_d" in names:
            P = PpcParams(**{k: v for k, v in cp.items() if k != "strict"})
            with atomic_path(out / "errors.png") as tmp:
                errors_figure(result.data, tmp, cp, steady_from=settling_time(P),
                              controller=cname, title=f"{system.name}: tracking errors and funnels")
            drawn.add("errors.png")
        alloc = system.component(found["allocator"]) if "allocator" in found else None
        if alloc is not None and f"{alloc.name}.cmd.n" in names:  # actuator loop: commands vs limits
            from .analysis.plots import actuator_figure
            with atomic_path(out / "actuators.png") as tmp:
                actuator_figure(result.data, tmp, limits=alloc.parameters, controller=cname,
                                allocator=alloc.name, plant=plant,
                                title=f"{system.name}: demanded vs achieved wrench, commands vs limits")
            drawn.add("actuators.png")
    summary["figures"] = sorted(drawn)
    summary["files"] = _report(out, result)
    return summary


def _report(out: Path, result: Any) -> list[str]:
    """report.html (and messages.json, the FMU log) beside the run; a warning, never a failed run.
    Returns the names of the files written."""
    from .report import report_beside

    messages = getattr(result, "messages", None)
    page = report_beside(out, messages, getattr(result, "data", None))
    return (["messages.json"] if messages is not None and (out / "messages.json").exists() else []) + \
        (["report.html"] if page is not None else [])
