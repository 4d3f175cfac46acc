"""Campaign targets: names, base values, overrides, rotations, sampling, plausibility.

A target is ``component.parameter`` (checked against the FMU's model
description), ``system.step`` / ``system.algorithm`` / ``system.stop_time``,
or a virtual name expanded here (``initial.yaw|pitch|roll`` [deg] to the
plant's R0 = Rz(yaw) Ry(pitch) Rx(roll), :func:`auvppc.so3.euler_zyx_to_rot`;
``current.speed`` [m/s] and ``current.direction`` [deg] to the current).

Sampling.  ``random``: run i's quantiles come from
``numpy.random.default_rng([seed, i, attempt])`` alone, so they do not
depend on how many runs came before or on which worker ran them (exact
resume); ``attempt`` counts the redraws of a draw that a spec's ``require``
rejects.  ``lhs``: a Latin hypercube over all runs, from ``seed`` and the
number of runs (fixed by the manifest).  ``grid``: the Cartesian product.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from auvppc import so3

from .. import scenarios
from ..analysis.roles import by_model
from .spec import VIRTUAL, SYSTEM_TARGETS, CampaignSpec, CampaignSpecError, Parameter, _is_number, _suggest

__all__ = ["rotation_zyx", "zyx_angles", "base_system", "check_spec", "run_overrides", "sample",
           "plausibility", "admissibility_problems", "SLENDER", "NOT_SLENDER"]

#: Plausibility classes of a row: m_v >= m_u and m_w >= m_u (the hulls of real
#: torpedo AUVs), or not.
SLENDER, NOT_SLENDER = "slender", "not-slender"


def rotation_zyx(yaw: float, pitch: float, roll: float = 0.0) -> tuple[float, ...]:
    """R = Rz(yaw) Ry(pitch) Rx(roll), angles in degrees; row-major 9-tuple
    (:func:`auvppc.so3.euler_zyx_to_rot`, entries below 1e-15 set to 0).

    Always a proper rotation (det +1).  With yaw = 90, pitch = roll = 0 it is
    the paper scenario's corrected R(0) = [[0,-1,0],[1,0,0],[0,0,1]].
    """
    R = so3.euler_zyx_to_rot(math.radians(roll), math.radians(pitch), math.radians(yaw))
    return tuple(0.0 if abs(v) < 1e-15 else v for v in R)


def zyx_angles(R: Sequence[float]) -> tuple[float, float, float]:
    """(yaw, pitch, roll) in degrees of a row-major rotation matrix (inverse of :func:`rotation_zyx`)."""
    roll, pitch, yaw = so3.rot_to_euler_zyx(tuple(float(x) for x in R))
    return math.degrees(yaw), math.degrees(pitch), math.degrees(roll)


# --------------------------------------------------------------------------- names and overrides


def _roles(system) -> dict[str, str]:
    """Component names by model (:func:`cosim.analysis.roles.by_model`)."""
    return by_model(system)


def _variables(system, comp: str) -> dict[str, Any]:
    from ..engine.system import model_description

    md = model_description(system.resolve_fmu(comp))
    return {v.name: v for v in md.modelVariables}


def _base_value(system, target: str) -> Any:
    """The base value of a target (a component parameter, a system field or a virtual name)."""
    roles = _roles(system)
    if target == "system.step":
        return system.step
    if target == "system.stop_time":
        return system.stop_time
    if target == "system.algorithm":
        return system.algorithm
    if target.startswith("initial."):
        plant = system.component(roles["AuvPlant"])
        R = [float(_param(system, plant.name, f"R0_{i}{j}")) for i in (1, 2, 3) for j in (1, 2, 3)]
        yaw, pitch, roll = zyx_angles(R)
        return {"initial.yaw": yaw, "initial.pitch": pitch, "initial.roll": roll}[target]
    if target.startswith("current."):
        d = roles["OceanDisturbance"]
        cx, cy = float(_param(system, d, "current_x")), float(_param(system, d, "current_y"))
        return math.hypot(cx, cy) if target == "current.speed" else math.degrees(math.atan2(cy, cx))
    comp, _, var = target.partition(".")
    return _param(system, comp, var)


def _param(system, comp: str, var: str) -> Any:
    c = system.component(comp)
    if var in c.parameters:
        return c.parameters[var]
    v = _variables(system, comp)[var]
    start = v.start
    if v.type == "Real":
        return float(start)
    if v.type in ("Integer", "Enumeration"):
        return int(start)
    if v.type == "Boolean":
        return str(start).lower() in ("true", "1")
    return start


def _target_problem(system, target: str, kind: str | None, values: Sequence[Any] = ()) -> str:
    """What is wrong with a target name (or a value for it), or ``""``."""
    roles = _roles(system)
    if target in VIRTUAL:
        need = "AuvPlant" if target.startswith("initial.") else "OceanDisturbance"
        if need not in roles:
            return f"{target!r} needs a {need} component in the scenario"
        if kind == "choice" and not all(_is_number(v) for v in values):
            return f"{target!r} takes numbers ({VIRTUAL[target]})"
        return ""
    head, _, rest = target.partition(".")
    if head in ("initial", "current") and head not in system.component_names:
        return f"unknown virtual name {target!r}{_suggest(target, VIRTUAL)}"
    if head == "system":
        if target not in SYSTEM_TARGETS:
            return f"unknown system field {target!r}{_suggest(target, SYSTEM_TARGETS)}"
        if target == "system.algorithm" and kind not in (None, "choice"):
            return "system.algorithm takes choice = [\"gauss-seidel\", \"jacobi\"]"
        return ""
    if head == "components" and "components" not in system.component_names:
        # a component's own communication step (per-component rates): a campaign
        # shortcut in [set], checked by apply_overrides, never drawn
        cname, _, ckey = rest.partition(".")
        if cname not in system.component_names:
            return f"no component {cname!r} in the scenario{_suggest(cname, system.component_names)}"
        if ckey != "step":
            return f"{target!r}: only components.{cname}.step can be set (a parameter is {cname}.<parameter>)"
        if kind is not None and kind != "choice":
            return f"{target!r} is a rate of the campaign: set it in [set], do not draw it"
        if not all(_is_number(v) and v > 0 for v in values):
            return f"{target!r} takes a step > 0 [s], e.g. 0.01"
        return ""
    if not rest:
        return f"{target!r} must look like 'component.parameter' (e.g. 'plant.m_u')"
    if head not in system.component_names:
        return (f"no component {head!r} in the scenario{_suggest(head, system.component_names + ['system'])}"
                f" (components: {', '.join(system.component_names)}; virtual: {', '.join(VIRTUAL)})")
    variables = _variables(system, head)
    params = [n for n, v in variables.items() if v.causality == "parameter"]
    if rest not in params:
        what = f"is {variables[rest].causality}, not a parameter" if rest in variables else "is unknown"
        return f"{head} has no parameter {rest!r} ({target!r} {what}){_suggest(rest, params)}"
    vtype = variables[rest].type
    if kind in ("scale", "uniform", "scale_choice", "offset") and vtype != "Real":
        return f"{target!r} is {vtype}; use integers or choice, not {kind}"
    if kind == "integers" and vtype not in ("Real", "Integer", "Enumeration"):
        return f"{target!r} is {vtype}; integers do not apply"
    return ""


def base_system(spec: CampaignSpec, fmu_dir: str | Path | None = None):
    """The base system: the scenario, the campaign's stop time and ``[set]`` applied.

    Raises
    ------
    CampaignSpecError
        If the scenario cannot be loaded or a ``[set]`` key is wrong.
    """
    from ..engine.errors import SystemDescriptionError
    from ..engine.system import apply_overrides, load_system
    from ..build.paths import fmu_dir as default_fmu_dir

    path = spec.scenario_path()
    if not path.exists():
        known = ", ".join(scenarios.names())
        raise CampaignSpecError([f"{spec.source}: [campaign] scenario = {spec.scenario!r}: no such built-in "
                                 f"scenario or file (built-in: {known})"])
    try:
        system = load_system(path, fmu_dir=fmu_dir if fmu_dir is not None else default_fmu_dir())
        if spec.stop_time is not None:
            system = apply_overrides(system, {"system.stop_time": spec.stop_time})
    except SystemDescriptionError as exc:
        raise CampaignSpecError([f"{spec.source}: base scenario: {p}" for p in exc.problems]) from None
    problems = [f"{spec.source}: [set] {k}: {msg}" for k, v in spec.set.items()
                if (msg := _target_problem(system, k, "choice" if k in VIRTUAL else None, [v]))]
    if problems:
        raise CampaignSpecError(problems)
    try:
        return apply_overrides(system, run_overrides(system, dict(spec.set)))
    except SystemDescriptionError as exc:
        raise CampaignSpecError([f"{spec.source}: [set]: {p}" for p in exc.problems]) from None


def check_spec(spec: CampaignSpec, system) -> list[str]:
    """Every problem of the spec's parameters against the base system and its FMUs.

    Unknown names come with the closest matches; nothing is run.
    """
    out = []
    for p in spec.parameters:
        for tg in p.targets:
            msg = _target_problem(system, tg, p.kind, p.values or ())
            if msg:
                out.append(f"{spec.source}: [parameters.{json.dumps(p.name)}] target {msg}")
                continue
            if (p.is_scale or p.is_offset) and tg != "system.algorithm":
                base = _base_value(system, tg)
                if not _is_number(base):
                    out.append(f"{spec.source}: [parameters.{json.dumps(p.name)}] {p.kind} needs a numeric base "
                               f"value; {tg} is {base!r}")
    return out


def run_overrides(system, values: Mapping[str, Any]) -> dict[str, Any]:
    """``{target: absolute value}`` to :func:`cosim.system.apply_overrides` keys.

    Virtual targets are expanded: ``initial.*`` to the plant's ``R0_ij``
    (missing angles from the base R0), ``current.*`` to the disturbance's
    ``current_x``, ``current_y``.
    """
    roles = _roles(system)
    out: dict[str, Any] = {}
    angles: dict[str, float] = {}
    current: dict[str, float] = {}
    for k, v in values.items():
        if k.startswith("initial.") and k in VIRTUAL:
            angles[k] = float(v)
        elif k.startswith("current.") and k in VIRTUAL:
            current[k] = float(v)
        else:
            out[k] = v
    if angles:
        plant = roles["AuvPlant"]
        yaw, pitch, roll = (angles.get(f"initial.{a}", _base_value(system, f"initial.{a}"))
                            for a in ("yaw", "pitch", "roll"))
        R = rotation_zyx(yaw, pitch, roll)
        for i in range(3):
            for j in range(3):
                out[f"{plant}.R0_{i + 1}{j + 1}"] = R[3 * i + j]
    if current:
        d = roles["OceanDisturbance"]
        speed = current.get("current.speed", _base_value(system, "current.speed"))
        ang = math.radians(current.get("current.direction", _base_value(system, "current.direction")))
        out[f"{d}.current_x"] = speed * math.cos(ang)
        out[f"{d}.current_y"] = speed * math.sin(ang)
    return out


# --------------------------------------------------------------------------- sampling


def _unit_samples(n: int, d: int, rng: np.random.Generator, method: str) -> np.ndarray:
    """(n, d) quantiles in [0, 1) of a Latin hypercube."""
    u = np.empty((n, d))
    for j in range(d):
        u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return u


def _values(params: Sequence[Parameter], combo: Sequence[Any], system) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for p, v in zip(params, combo):
        for tg in p.targets:
            if p.is_scale:
                values[tg] = float(v) * float(_base_value(system, tg))
            elif p.is_offset:
                values[tg] = float(_base_value(system, tg)) + float(v)
            else:
                values[tg] = v
    return values


def plausibility(system, values: Mapping[str, Any] | None = None) -> str | None:
    """:data:`SLENDER` if m_v >= m_u and m_w >= m_u (after ``values``), else
    :data:`NOT_SLENDER`; None without an AuvPlant."""
    plant = _roles(system).get("AuvPlant")
    if plant is None:
        return None
    values = values or {}
    m = {k: float(values.get(f"{plant}.{k}", _param(system, plant, k))) for k in ("m_u", "m_v", "m_w")}
    return SLENDER if m["m_v"] >= m["m_u"] and m["m_w"] >= m["m_u"] else NOT_SLENDER


def admissibility_problems(system, values: Mapping[str, Any]) -> list[str]:
    """Assumption 1 and the Sec. IV-A conditions at t = 0 for the perturbed
    system (:func:`auvppc.control.admissibility_problems`, the controller's own
    check, evaluated here before anything runs); [] if admissible or if the
    scenario lacks a plant, controller or reference."""
    from auvppc.control import PpcParams
    from auvppc.control import admissibility_problems as check
    from auvppc.trajectory import Trajectory, TrajectoryParams

    roles = _roles(system)
    if not all(m in roles for m in ("AuvPlant", "PpcController", "ReferenceTrajectory")):
        return []
    over = run_overrides(system, values)

    def get(comp: str, name: str) -> Any:
        return over.get(f"{comp}.{name}", _param(system, comp, name))

    pl, ct, rf = roles["AuvPlant"], roles["PpcController"], roles["ReferenceTrajectory"]
    P = PpcParams(**{f: get(ct, f) for f in PpcParams.__dataclass_fields__})
    tp = {f: get(rf, f) for f in TrajectoryParams.__dataclass_fields__}
    tp["shape"] = int(tp["shape"])
    ref = Trajectory(TrajectoryParams(**tp))(float(system.start_time))
    pos = [float(get(pl, n)) for n in ("x0", "y0", "z0")]
    R = [float(get(pl, f"R0_{i}{j}")) for i in (1, 2, 3) for j in (1, 2, 3)]
    uqr = [float(get(pl, f"{c}0")) for c in "uqr"]
    return check(P, pos, R, uqr, ref)


def _rejections(spec: CampaignSpec, system, values: Mapping[str, Any]) -> list[str]:
    out = []
    if "slender" in spec.require and plausibility(system, values) == NOT_SLENDER:
        out.append("slender")
    if "admissible" in spec.require and admissibility_problems(system, values):
        out.append("admissible")
    return out


def sample(spec: CampaignSpec, system, indices: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """The runs of a campaign (all, or those of ``indices``), in that order.

    Each run is ``{"run": i, "draws": {parameter name: drawn value (a factor
    for the scale kinds, an offset for offset)}, "values": {target: absolute
    value}, "redraws": {condition: count}}``.  Same spec (seed included) and
    base system, same list; with ``random`` sampling run i depends on
    (seed, i) alone.

    Raises
    ------
    CampaignSpecError
        If a draw still fails a ``require`` condition after ``max_redraws``.
    """
    params = spec.parameters
    n = spec.n_runs
    idx = list(range(n)) if indices is None else [int(i) for i in indices]
    out = []
    if spec.sampling == "grid":
        combos = list(itertools.product(*[p.grid_values() for p in params])) if params else [()]
        for i in idx:
            out.append({"run": i, "draws": {p.name: v for p, v in zip(params, combos[i])},
                        "values": _values(params, combos[i], system), "redraws": {}})
        return out
    if spec.sampling == "lhs":
        rng = np.random.default_rng(spec.seed)
        u = _unit_samples(n, len(params), rng, "lhs")
        for i in idx:
            combo = tuple(p.from_unit(float(u[i, j])) for j, p in enumerate(params))
            out.append({"run": i, "draws": {p.name: v for p, v in zip(params, combo)},
                        "values": _values(params, combo, system), "redraws": {}})
        return out
    for i in idx:
        redraws = {r: 0 for r in spec.require}
        for attempt in range(spec.max_redraws + 1):
            u = np.random.default_rng([spec.seed, i, attempt]).random(len(params))
            combo = tuple(p.from_unit(float(u[j])) for j, p in enumerate(params))
            values = _values(params, combo, system)
            bad = _rejections(spec, system, values) if spec.require else []
            if not bad:
                break
            for r in bad:
                redraws[r] += 1
        else:
            raise CampaignSpecError([f"{spec.source}: run {i}: no draw met {', '.join(spec.require)} in "
                                     f"{spec.max_redraws + 1} attempts; widen the ranges or raise max_redraws"])
        out.append({"run": i, "draws": {p.name: v for p, v in zip(params, combo)}, "values": values,
                    "redraws": redraws})
    return out
