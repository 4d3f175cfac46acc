"""The summary of any run, for systems of anyone's FMUs: what ran, how far, how fast, what each FMU
said, and the range of every recorded variable (JSON-ready, no knowledge of what the FMUs model)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import status_name

__all__ = ["fmu_information", "variable_statistics", "generic_summary"]


def _number(x: Any) -> Any:
    """A recorded value as a JSON number (None for NaN or an infinity, which strict JSON lacks)."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None


def fmu_information(md: Any, path: Path | str) -> dict[str, Any]:
    """What identifies an FMU: its file, model name, FMI version, generating tool and GUID.

    Parameters
    ----------
    md
        Its model description (:func:`fmpy.read_model_description`).
    path
        The ``.fmu`` file.
    """
    return {"fmu": str(path), "model_name": md.modelName, "fmi_version": md.fmiVersion,
            "generation_tool": md.generationTool, "guid": getattr(md, "guid", None)
            or getattr(md, "instantiationToken", None), "description": md.description}


def variable_statistics(data: np.ndarray) -> dict[str, dict[str, Any]]:
    """``{"component.variable": {"min", "max", "final", "non_finite"}}`` of every recorded column.

    ``non_finite`` counts NaN and infinite samples, which ``min`` and ``max`` leave out
    (both are None when no sample is finite); Booleans count as 0 and 1.
    """
    out: dict[str, dict[str, Any]] = {}
    for name in data.dtype.names or ():
        if name == "time":
            continue
        col = data[name]
        if len(col) == 0:
            out[name] = {"min": None, "max": None, "final": None, "non_finite": 0}
            continue
        x = col.astype(np.float64)
        finite = np.isfinite(x)
        out[name] = {"min": _number(col[finite].min()) if finite.any() else None,
                     "max": _number(col[finite].max()) if finite.any() else None,
                     "final": _number(col[-1]), "non_finite": int((~finite).sum())}
    return out


def generic_summary(result: Any, resolution: Any = None, failure: Mapping[str, Any] | None = None
                    ) -> dict[str, Any]:
    """The summary of a (possibly partial) run of any system.

    Parameters
    ----------
    result
        A :class:`cosim.engine.master.Result`.
    resolution
        The system resolved against its FMUs (:func:`cosim.engine.system.resolve`), for each
        component's FMU information; None resolves it.
    failure
        What stopped the run early, if an FMU failed (component, call, time, status, message).

    Returns
    -------
    dict
        ``system``, ``algorithm``, ``step``, ``start_time``, ``stop_time``, ``time_reached``,
        ``macro_steps``, ``completed``, ``wall_time_s``, ``us_per_macro_step``, ``samples``,
        ``components`` (per component: FMU information, the number of log messages by status, and
        ``status``: ``"ok"``, ``"failed"`` with the failing call, or ``"interrupted"``),
        ``variables`` (:func:`variable_statistics`), and ``failure``, ``interrupted`` or
        ``ended`` (a component ended the simulation itself) when they apply.
    """
    system = result.system
    if resolution is None:
        from .system import resolve

        resolution = resolve(system)
    data = result.data
    completed = failure is None and result.interrupted is None
    comps: dict[str, Any] = {}
    for c in system.components:
        md = resolution.descriptions.get(c.name)
        info = fmu_information(md, resolution.fmus[c.name]) if md is not None else {"fmu": str(c.fmu)}
        counts: dict[str, int] = {}
        for m in result.messages.get(c.name, []):
            key = status_name(m.status)
            counts[key] = counts.get(key, 0) + 1
        info["messages_by_status"] = counts
        if failure is not None and failure.get("component") == c.name:
            info["status"] = "failed"
            info["failed_call"] = failure.get("call")
            info["failed_status"] = failure.get("status")
        elif result.interrupted is not None:
            info["status"] = "interrupted"
        elif getattr(result, "ended", None) and result.ended["component"] == c.name:
            info["status"] = "ended the simulation"
        else:
            info["status"] = "ok" if completed or failure is None else "stopped by another component's failure"
        comps[c.name] = info
    out: dict[str, Any] = {
        "system": system.name, "algorithm": system.algorithm, "step": float(system.step),
        "start_time": float(system.start_time), "stop_time": float(system.stop_time),
        "time_reached": float(result.time_reached), "macro_steps": int(result.steps), "completed": completed,
        "wall_time_s": float(result.wall_time),
        "us_per_macro_step": result.wall_time / result.steps * 1e6 if result.steps else None,
        "samples": int(len(data)), "components": comps, "variables": variable_statistics(data),
    }
    if getattr(result, "iterations", None):
        out["algebraic_loops"] = list(result.iterations.values())
    if failure is not None:
        out["failure"] = dict(failure)
    if getattr(result, "ended", None):
        out["ended"] = {**result.ended, "time_reached": float(result.time_reached),
                        "note": "the component ended the simulation itself (an orderly end); the results are "
                                "complete up to time_reached"}
    if result.interrupted is not None:
        out["interrupted"] = {"reason": result.interrupted, "time_reached": float(result.time_reached),
                              "macro_steps": int(result.steps)}
    return out
