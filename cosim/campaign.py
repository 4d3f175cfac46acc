"""Robustness campaigns: one base scenario, many perturbed runs, one table.

A campaign stresses the paper's claim (every normalized error stays inside
its funnel, eqs. (17)-(18)) well beyond the paper's single run: each run is
the base scenario with some parameters drawn from distributions (or taken
from a grid), co-simulated with :func:`cosim.master.run` in a
``concurrent.futures.ProcessPoolExecutor`` (spawn context), and reduced to one
row of figures of merit.  Analysis layer: it sits on :mod:`cosim` and knows
no physics beyond the names of the figures it reads.

Campaign spec (TOML; the built-in ones are :data:`BUILTIN_SPECS`)::

    [campaign]
    name = "my-campaign"          # output folder artifacts/campaigns/<name>/
    description = "free text"
    scenario = "paper"            # built-in scenario name or TOML path (relative to this file)
    sampling = "lhs"              # "lhs" (Latin hypercube), "random" or "grid"
    runs = 48                     # lhs / random only (a grid has one run per point)
    seed = 1                      # seed of the sampling: same seed, same rows
    stop_time = 60.0              # [s], optional: overrides the scenario's
    workers = 2                   # worker processes
    record_interval = 0.01        # [s], recording of xi, funnel.ok, e_d, nu (rounded to a multiple of the step)
    steady_from = 45.0            # [s], optional: start of the "steady-state" e_d window (default: below)

    [set]                         # fixed overrides of the base, applied before sampling
    "reference.shape" = 1         # any "component.parameter", a virtual name or "system.step"

    [parameters."plant.m_u"]      # one table per perturbed parameter, named by its target
    scale = [0.5, 2.0]            # a factor on the base value, uniform in [0.5, 2.0]
    log = true                    # optional: log-uniform factor (as likely halved as doubled)

    [parameters.damping]          # a name of your own, with targets: one draw for all of them
    targets = ["plant.X_u", "plant.Y_v", "plant.Z_w", "plant.K_p", "plant.M_q", "plant.N_r"]
    scale = [0.5, 2.0]
    points = 4                    # grid only: 4 values over the range (geometric if log)

Distributions (exactly one per parameter):

- ``scale = [lo, hi]``: factor on the base value, uniform (``log = true``:
  log-uniform, grid: geometric spacing);
- ``uniform = [lo, hi]``: absolute value, uniform;
- ``integers = [lo, hi]``: integer, uniform over lo..hi inclusive (seeds);
- ``choice = [a, b, ...]``: one of the listed absolute values, equally likely;
- ``scale_choice = [f1, f2, ...]``: one of the listed factors on the base value.

In grid mode every parameter gives either a list (``choice``,
``scale_choice``) or a range with ``points``; the runs are the Cartesian
product, first parameter slowest.  Latin hypercube: each parameter's unit
interval is cut into ``runs`` strata, one draw per stratum, strata paired by
independent random permutations (McKay et al. 1979); values are the inverse
CDF of that draw, so a discrete distribution is sampled in proportion.

Targets are ``component.parameter`` (checked against the FMU's model
description before anything runs, with close matches for a typo),
``system.step`` / ``system.algorithm`` / ``system.stop_time``, or a virtual
name expanded here:

- ``initial.yaw``, ``initial.pitch``, ``initial.roll`` [deg]: the plant's
  R0_11..R0_33 built as the proper rotation R = Rz(yaw) Ry(pitch) Rx(roll)
  (ZYX, :func:`rotation_zyx`); angles not given keep the base R0's.  The
  surge axis is n = (cos yaw cos pitch, sin yaw cos pitch, -sin pitch).
  Assumption 1b (the surge axis within 90 deg of p_d(0) - p(0)) and the
  Sec. IV-A conditions still apply: the controller rejects an inadmissible
  start, and the run is recorded as ``init-failed``, not as a funnel exit.
- ``current.speed`` [m/s], ``current.direction`` [deg, from +x toward +y]:
  the disturbance's horizontal current (current_x, current_y); current_z kept.

Outcomes (one per row):

``pass``
    the run completed and no normalized error reached |xi| = 1 at any
    communication point (controller ``funnel.violations`` = 0);
``funnel-exit``
    some |xi| >= 1 (the first exit's time and channels are recorded; a
    strict controller's fmi2Discard counts here too);
``init-failed``
    the FMUs refused to start (inadmissible initial state, impossible
    parameter: a CosimError before the first step);
``sim-failed``
    an FMU failed during stepping for another reason;
``invalid``
    the perturbed system description is rejected before running (e.g. a
    step that does not divide the stop time);
``crashed``
    the worker process died, twice, the second time running alone;
``error``
    an unexpected Python exception in the worker (a bug: the text is kept).

Outputs under ``artifacts/campaigns/<name>/`` (or ``out``): ``campaign.csv``
(a row appended and flushed as each run finishes, so a crash loses nothing
already done), ``summary.json`` and ``campaign.md`` (pass rates, worst
cases, for a 2-D grid the map as a table) and, for a 2-D grid, ``map.png``.

Figures per row: peak |xi| per channel (the controller's ``xi_peak.*``, over
every communication point, before saturation, so a diverged run shows
values far above 1), violations, the first funnel exit (from the
controller's log message "funnel exit #1 at t = ...", else from the
recorded ``funnel.ok`` and ``xi.*``), the e_d range over the steady window
(from the time the d, o, t funnels are within 1 % of rho_inf if the run
reaches it, else the last quarter of the run: ``ss_from`` says which), max
|p|, |u|, |v|, |w| (on the recorded samples), the per-run wall time and the
error text of a failure.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import dataclasses
import difflib
import itertools
import json
import logging
import math
import multiprocessing
import os
import re
import shutil
import tempfile
import time
import traceback
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import tomllib

import numpy as np

from . import scenarios

log = logging.getLogger(__name__)

__all__ = [
    "CampaignSpecError", "Parameter", "CampaignSpec", "CampaignResult", "BUILTIN_SPECS",
    "parse_spec", "load_spec", "base_system", "check_spec", "sample", "run_overrides",
    "run_campaign", "rotation_zyx", "zyx_angles", "OUTCOMES", "add_arguments", "main",
]


CHANNELS = ("d", "o", "t", "u", "q", "r")


def _default_out() -> Path:
    from .paths import home

    return home() / "campaigns"


SAMPLINGS = ("lhs", "random", "grid")
KINDS = ("scale", "uniform", "integers", "choice", "scale_choice")
OUTCOMES = ("pass", "funnel-exit", "init-failed", "sim-failed", "invalid", "crashed", "error")
#: Virtual targets and their units (expanded by :func:`run_overrides`).
VIRTUAL = {"initial.yaw": "deg", "initial.pitch": "deg", "initial.roll": "deg",
           "current.speed": "m/s", "current.direction": "deg"}
SYSTEM_TARGETS = ("system.step", "system.algorithm", "system.stop_time")
_CAMPAIGN_KEYS = ("name", "description", "scenario", "sampling", "runs", "seed", "stop_time", "workers",
                  "record_interval", "steady_from")
_PARAM_KEYS = KINDS + ("targets", "log", "points", "description")
_TOP_KEYS = ("campaign", "set", "parameters")
#: Characters of a failure text kept in a row.
MAX_ERROR_CHARS = 4000
#: A first funnel exit before this time [s] is counted as one of the initial transient.
EARLY_EXIT_S = 1.0


class CampaignSpecError(ValueError):
    """A malformed campaign spec; ``problems`` lists every problem, each located."""

    def __init__(self, problems: Sequence[str]):
        self.problems = list(problems)
        n = len(self.problems)
        head = "1 problem in the campaign spec" if n == 1 else f"{n} problems in the campaign spec"
        super().__init__(head + ":\n  " + "\n  ".join(self.problems))


def _suggest(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.6)
    return ("; did you mean " + " or ".join(repr(c) for c in close) + "?") if close else ""


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# --------------------------------------------------------------------------- rotations


def rotation_zyx(yaw: float, pitch: float, roll: float = 0.0) -> tuple[float, ...]:
    """R = Rz(yaw) Ry(pitch) Rx(roll), angles in degrees; row-major 9-tuple.

    Always a proper rotation (det +1).  With yaw = 90, pitch = roll = 0 it is
    the paper scenario's corrected R(0) = [[0,-1,0],[1,0,0],[0,0,1]].
    """
    y, p, r = (math.radians(a) for a in (yaw, pitch, roll))
    cy, sy, cp, sp, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    R = (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
         sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
         -sp, cp * sr, cp * cr)
    return tuple(0.0 if abs(v) < 1e-15 else v for v in R)


def zyx_angles(R: Sequence[float]) -> tuple[float, float, float]:
    """(yaw, pitch, roll) in degrees of a row-major rotation matrix (inverse of :func:`rotation_zyx`)."""
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, -R[6]))))
    yaw = math.degrees(math.atan2(R[3], R[0]))
    roll = math.degrees(math.atan2(R[7], R[8]))
    return yaw, pitch, roll


# --------------------------------------------------------------------------- spec


@dataclass(frozen=True)
class Parameter:
    """One perturbed quantity: a distribution and the targets it sets.

    Parameters
    ----------
    name
        The key in ``[parameters]`` (also the CSV column of the draw).
    targets
        ``component.parameter``, ``system.*`` or virtual names set to the
        drawn value (times each target's base value for the scale kinds).
    kind
        One of :data:`KINDS`.
    bounds
        ``(lo, hi)`` for ``scale``, ``uniform``, ``integers``.
    values
        The list for ``choice`` and ``scale_choice``.
    log
        Log-uniform factor (``scale`` only; grid: geometric spacing).
    points
        Grid only: number of values over ``bounds``.
    """

    name: str
    targets: tuple[str, ...]
    kind: str
    bounds: tuple[float, float] | None = None
    values: tuple[Any, ...] | None = None
    log: bool = False
    points: int | None = None

    @property
    def is_scale(self) -> bool:
        return self.kind in ("scale", "scale_choice")

    def from_unit(self, u: float) -> Any:
        """The value at quantile ``u`` in [0, 1) (inverse CDF)."""
        if self.kind in ("choice", "scale_choice"):
            return self.values[min(len(self.values) - 1, int(u * len(self.values)))]
        lo, hi = self.bounds
        if self.kind == "integers":
            return int(min(hi, lo + math.floor(u * (hi - lo + 1))))
        if self.log:
            return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        return float(lo + u * (hi - lo))

    def grid_values(self) -> list[Any]:
        """The values of this parameter in a grid."""
        if self.kind in ("choice", "scale_choice"):
            return list(self.values)
        lo, hi = self.bounds
        n = int(self.points)
        if self.kind == "integers":
            return sorted({int(round(v)) for v in np.linspace(lo, hi, n)})
        vals = np.geomspace(lo, hi, n) if self.log else np.linspace(lo, hi, n)
        return [float(v) for v in vals]


@dataclass(frozen=True)
class CampaignSpec:
    """A campaign: base scenario, fixed overrides, perturbed parameters, sampling.

    Built by :func:`parse_spec` / :func:`load_spec`; see the module docstring
    for the TOML format and the meaning of each field.
    """

    name: str
    scenario: str
    parameters: tuple[Parameter, ...]
    sampling: str = "lhs"
    runs: int | None = None
    seed: int = 1
    stop_time: float | None = None
    workers: int = 2
    record_interval: float = 0.01
    steady_from: float | None = None
    set: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    source: str = "<spec>"
    base_dir: Path | None = None

    def replace(self, **changes) -> "CampaignSpec":
        return dataclasses.replace(self, **changes)

    @property
    def n_runs(self) -> int:
        if self.sampling == "grid":
            return int(np.prod([len(p.grid_values()) for p in self.parameters])) if self.parameters else 1
        return int(self.runs or 0)

    def scenario_path(self) -> Path:
        """The base scenario file (a built-in name or a path relative to the spec)."""
        p = Path(self.scenario)
        found = scenarios.builtin(str(self.scenario)) if p.suffix != ".toml" else None
        if found is not None:
            return found
        if not p.is_absolute() and self.base_dir is not None and (self.base_dir / p).exists():
            return self.base_dir / p
        return p

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (for summary.json)."""
        return {"name": self.name, "description": self.description, "scenario": self.scenario,
                "sampling": self.sampling, "runs": self.n_runs, "seed": self.seed, "stop_time": self.stop_time,
                "workers": self.workers, "record_interval": self.record_interval,
                "steady_from": self.steady_from, "set": dict(self.set), "source": self.source,
                "parameters": [{k: (list(v) if isinstance(v, tuple) else v)
                                for k, v in dataclasses.asdict(p).items() if v is not None}
                               for p in self.parameters]}


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _param_tables(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``[parameters."plant.m_u"]`` and ``[parameters.plant.m_u]`` both give ``("plant.m_u", {...})``."""
    out = []
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and v and not any(key in v for key in _PARAM_KEYS) \
                and all(isinstance(x, dict) for x in v.values()):
            out += _param_tables(v, name + ".")
        else:
            out.append((name, v))
    return out


def _pair(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v)


def _parse_parameter(name: str, t: Any, sampling: str, where: str) -> tuple[Parameter | None, list[str]]:
    label = f"{where}: [parameters.{json.dumps(name)}]"
    if not isinstance(t, dict):
        return None, [f"{label} must be a table with one of {', '.join(KINDS)}"]
    problems = [f"{label} unknown key {k!r}{_suggest(k, _PARAM_KEYS)}" for k in t if k not in _PARAM_KEYS]
    kinds = [k for k in KINDS if k in t]
    if len(kinds) != 1:
        problems.append(f"{label} needs exactly one distribution ({', '.join(KINDS)}), "
                        f"has {', '.join(kinds) if kinds else 'none'}")
        return None, problems
    kind = kinds[0]
    raw = t[kind]
    targets = t.get("targets", [name])
    if not isinstance(targets, list) or not targets or not all(isinstance(x, str) for x in targets):
        problems.append(f"{label} targets must be a non-empty list of strings like \"plant.m_u\"")
        targets = [name]
    log_ = t.get("log", False)
    if not isinstance(log_, bool):
        problems.append(f"{label} log must be true or false")
        log_ = False
    if log_ and kind != "scale":
        problems.append(f"{label} log = true applies to scale only")
    bounds = values = None
    if kind in ("scale", "uniform", "integers"):
        if not _pair(raw):
            problems.append(f"{label} {kind} must be [low, high] (two numbers), not {raw!r}")
        elif not raw[0] <= raw[1]:
            problems.append(f"{label} {kind} = {raw!r}: low must be <= high")
        else:
            bounds = (raw[0], raw[1])
            if kind == "integers" and not all(isinstance(x, int) for x in raw):
                problems.append(f"{label} integers = {raw!r} must be two integers")
            if kind == "scale" and log_ and not raw[0] > 0:
                problems.append(f"{label} scale = {raw!r} with log = true needs low > 0")
            if kind != "integers":
                bounds = (float(raw[0]), float(raw[1]))
    else:
        if not isinstance(raw, list) or not raw:
            problems.append(f"{label} {kind} must be a non-empty list")
        elif kind == "scale_choice" and not all(_is_number(x) for x in raw):
            problems.append(f"{label} scale_choice = {raw!r} must be a list of numbers (factors)")
        elif kind == "choice" and not all(isinstance(x, (bool, int, float, str)) for x in raw):
            problems.append(f"{label} choice = {raw!r} must list numbers, booleans or strings")
        else:
            values = tuple(raw)
    points = t.get("points")
    if points is not None:
        if sampling != "grid":
            problems.append(f"{label} points applies to sampling = \"grid\" only (this campaign: {sampling!r})")
        elif kind in ("choice", "scale_choice"):
            problems.append(f"{label} points does not apply to {kind} (the list is the grid)")
        elif not (isinstance(points, int) and not isinstance(points, bool) and points >= 1):
            problems.append(f"{label} points = {points!r} must be an integer >= 1")
    elif sampling == "grid" and kind not in ("choice", "scale_choice"):
        problems.append(f"{label} needs points = N with sampling = \"grid\" (or a choice / scale_choice list)")
    if problems:
        return None, problems
    return Parameter(name, tuple(targets), kind, bounds, values, log_, points), []


def parse_spec(doc: str | Mapping[str, Any], source: str = "<spec>", base_dir: Path | None = None) -> CampaignSpec:
    """A :class:`CampaignSpec` from TOML text or an already parsed table.

    Checks the syntax only (keys, types, ranges); :func:`check_spec` checks
    the names against the scenario and its FMUs.

    Raises
    ------
    CampaignSpecError
        Listing every problem, each naming the source and the key.
    """
    where = source
    if isinstance(doc, str):
        try:
            doc = tomllib.loads(doc)
        except tomllib.TOMLDecodeError as exc:
            raise CampaignSpecError([f"{where}: TOML syntax error: {exc}"]) from None
    problems: list[str] = []
    for k in doc:
        if k not in _TOP_KEYS:
            problems.append(f"{where}: unknown top-level key {k!r}{_suggest(k, _TOP_KEYS)}")
    c = doc.get("campaign", {})
    if not isinstance(c, dict):
        problems.append(f"{where}: campaign must be a table [campaign]")
        c = {}
    for k in c:
        if k not in _CAMPAIGN_KEYS:
            problems.append(f"{where}: [campaign] unknown key {k!r}{_suggest(k, _CAMPAIGN_KEYS)}")

    def get(key, types, default, what):
        if key not in c:
            return default
        v = c[key]
        if not isinstance(v, types) or isinstance(v, bool) and bool not in types:
            problems.append(f"{where}: [campaign] {key} = {v!r} must be {what}")
            return default
        return v

    name = get("name", (str,), Path(source).stem if source != "<spec>" else "campaign", "a string")
    if not re.match(r"^[A-Za-z0-9_.\-]+$", name):
        problems.append(f"{where}: [campaign] name = {name!r} must be a plain name (letters, digits, . _ -)")
    scenario = get("scenario", (str,), None, "a scenario name or path")
    if scenario is None and "scenario" not in c:
        problems.append(f"{where}: [campaign] missing key 'scenario' (a built-in name like \"paper\" or a path)")
    sampling = get("sampling", (str,), "lhs", "a string")
    if sampling not in SAMPLINGS:
        problems.append(f"{where}: [campaign] sampling = {sampling!r} must be one of "
                        f"{', '.join(SAMPLINGS)}{_suggest(sampling, SAMPLINGS)}")
    runs = get("runs", (int,), None, "an integer >= 1")
    if runs is not None and runs < 1:
        problems.append(f"{where}: [campaign] runs = {runs} must be >= 1")
    if sampling in ("lhs", "random") and runs is None:
        problems.append(f"{where}: [campaign] runs = N is needed with sampling = {sampling!r}")
    if sampling == "grid" and runs is not None:
        problems.append(f"{where}: [campaign] runs does not apply to sampling = \"grid\" "
                        f"(one run per grid point); remove it")
    seed = get("seed", (int,), 1, "an integer")
    stop = get("stop_time", (int, float), None, "a number of seconds > 0")
    if stop is not None and not stop > 0:
        problems.append(f"{where}: [campaign] stop_time = {stop!r} must be > 0")
    workers = get("workers", (int,), 2, "an integer >= 1")
    if workers < 1:
        problems.append(f"{where}: [campaign] workers = {workers} must be >= 1")
    rec = get("record_interval", (int, float), 0.01, "a number of seconds > 0")
    if not rec > 0:
        problems.append(f"{where}: [campaign] record_interval = {rec!r} must be > 0")
    ss = get("steady_from", (int, float), None, "a number of seconds")
    desc = get("description", (str,), "", "a string")

    fixed = doc.get("set", {})
    if not isinstance(fixed, dict):
        problems.append(f"{where}: set must be a table [set]")
        fixed = {}
    fixed = _flatten(fixed)
    for k, v in fixed.items():
        if not isinstance(v, (bool, int, float, str)):
            problems.append(f"{where}: [set] {k} must be a number, boolean or string")

    params: list[Parameter] = []
    ptab = doc.get("parameters", {})
    if not isinstance(ptab, dict):
        problems.append(f"{where}: parameters must be a table of [parameters.\"component.name\"] tables")
        ptab = {}
    seen_targets: dict[str, str] = {}
    for pname, t in _param_tables(ptab):
        p, probs = _parse_parameter(pname, t, sampling if sampling in SAMPLINGS else "lhs", where)
        problems += probs
        if p is None:
            continue
        for tg in p.targets:
            if tg in seen_targets:
                problems.append(f"{where}: [parameters.{json.dumps(pname)}] target {tg!r} is already set by "
                                f"[parameters.{json.dumps(seen_targets[tg])}]")
            seen_targets[tg] = pname
            if tg in fixed:
                problems.append(f"{where}: [parameters.{json.dumps(pname)}] target {tg!r} is also fixed in [set]")
        params.append(p)
    if problems:
        raise CampaignSpecError(problems)
    return CampaignSpec(name=name, scenario=scenario, parameters=tuple(params), sampling=sampling, runs=runs,
                        seed=seed, stop_time=None if stop is None else float(stop), workers=workers,
                        record_interval=float(rec), steady_from=None if ss is None else float(ss), set=fixed,
                        description=desc, source=source, base_dir=base_dir)


# --------------------------------------------------------------------------- built-in specs

_MASSES = ("m_u", "m_v", "m_w", "m_p", "m_q", "m_r")
_DAMPINGS = ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r")


def _model_uncertainty_toml() -> str:
    head = '''# Model uncertainty: the paper scenario with each of the 12 masses and dampings
# scaled independently by a log-uniform factor in [0.5, 2] (as likely halved as
# doubled, median 1) and a random disturbance draw (wave amplitudes, frequencies,
# phases).  The controller is model-free: it knows none of these numbers.
[campaign]
name = "model-uncertainty"
description = "paper scenario, 12 masses/dampings x U_log[0.5, 2], random wave seed, 60 s"
scenario = "paper"
sampling = "lhs"
runs = 48
seed = 2024
stop_time = 60.0
workers = 2
'''
    body = "".join(f'\n[parameters."plant.{n}"]\nscale = [0.5, 2.0]\nlog = true\n' for n in _MASSES + _DAMPINGS)
    return head + body + '\n[parameters."disturbance.seed"]\nintegers = [1, 1000000]\n'


_MUNK_BOUNDARY_TOML = '''# Munk-coupling boundary: a grid over m_u/m_v (via a factor on m_u; m_v = m_w =
# 265 kg fixed, so m_u/m_w moves with it) x one factor on all six linear
# dampings, flown on a slanted dive that starts on the line with the surge axis
# along it.  The paper's helix starts on a knife edge (|xi_r| = 0.998 in the
# first second at nominal), so there any perturbation fails in the initial
# transient and the map would show that, not the Munk coupling.  The dive's
# nominal peaks are |xi_r| = 0.04, |xi_o| = 0.005, and the largest is
# |xi_u| = 0.63: what leaves the funnel here is the loop, not the start.
#
#   reference: straight line from the origin along a = (0, 0.8, 0.6) (+z:
#              down in SNAME's NED convention), 1.5 m/s
#   start:     p(0) = -20 a = (0, -16, -12), at rest, surge axis n = a
#              (yaw 90 deg, pitch -36.87 deg), so e_d(0) = 20 m, at the
#              centre of the e_d funnel (rho_d(0) + rho_low)/2, e_o = e_t = 0
#   current, waves, gains, funnels, step: the paper scenario's
[campaign]
name = "munk-boundary"
description = "slanted dive; grid m_u factor (m_u/m_v 0.49..1.70) x damping factor (0.5..2), 60 s"
scenario = "paper"
sampling = "grid"
seed = 1
stop_time = 60.0
workers = 2

[set]
"reference.shape" = 1
"reference.center_x" = 0.0
"reference.center_y" = 0.0
"reference.center_z" = 0.0
"reference.axis_x" = 0.0
"reference.axis_y" = 0.8
"reference.axis_z" = 0.6
"reference.axial_speed" = 1.5
"plant.x0" = 0.0
"plant.y0" = -16.0
"plant.z0" = -12.0
"initial.yaw" = 90.0
"initial.pitch" = -36.86989764584402
"initial.roll" = 0.0

[parameters."plant.m_u"]
scale = [0.6, 2.1]
points = 6

[parameters.damping]
targets = ["plant.X_u", "plant.Y_v", "plant.Z_w", "plant.K_p", "plant.M_q", "plant.N_r"]
scale = [0.5, 2.0]
log = true
points = 4
'''

#: Built-in campaign specs, by name (TOML text in the documented format).
BUILTIN_SPECS: dict[str, str] = {
    "model-uncertainty": _model_uncertainty_toml(),
    "munk-boundary": _MUNK_BOUNDARY_TOML,
}


def load_spec(spec: str | Path) -> CampaignSpec:
    """A built-in campaign by name (:data:`BUILTIN_SPECS`) or a campaign TOML file."""
    text_name = str(spec)
    if text_name in BUILTIN_SPECS:
        return parse_spec(BUILTIN_SPECS[text_name], source=f"built-in campaign {text_name!r}")
    path = Path(spec)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CampaignSpecError([f"{path}: cannot read the campaign spec ({exc.strerror or exc}); built-in "
                                 f"campaigns: {', '.join(BUILTIN_SPECS)}{_suggest(text_name, BUILTIN_SPECS)}"]) \
            from None
    return parse_spec(text, source=str(path), base_dir=path.resolve().parent)


# --------------------------------------------------------------------------- names and overrides


def _roles(system) -> dict[str, str]:
    """Component names by model: ``{"AuvPlant": "plant", "PpcController": "controller", ...}``."""
    out: dict[str, str] = {}
    for c in system.components:
        out.setdefault(Path(str(c.fmu)).stem, c.name)
    return out


def _variables(system, comp: str) -> dict[str, Any]:
    from .engine.system import model_description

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
    if kind in ("scale", "uniform", "scale_choice") and vtype != "Real":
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
    from .engine.errors import SystemDescriptionError
    from .engine.system import apply_overrides, load_system
    from .paths import fmu_dir as default_fmu_dir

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
            if p.is_scale and tg != "system.algorithm":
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
    """(n, d) quantiles in [0, 1): plain random, or a Latin hypercube."""
    if method == "random":
        return rng.random((n, d))
    u = np.empty((n, d))
    for j in range(d):
        u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return u


def sample(spec: CampaignSpec, system) -> list[dict[str, Any]]:
    """The runs of a campaign, in run order.

    Each run is ``{"draws": {parameter name: drawn value (a factor for the
    scale kinds)}, "values": {target: absolute value}}``.  Same spec (seed
    included) and base system, same list.
    """
    params = spec.parameters
    if spec.sampling == "grid":
        combos = list(itertools.product(*[p.grid_values() for p in params])) if params else [()]
    else:
        rng = np.random.default_rng(spec.seed)
        u = _unit_samples(spec.n_runs, len(params), rng, spec.sampling)
        combos = [tuple(p.from_unit(float(u[i, j])) for j, p in enumerate(params)) for i in range(spec.n_runs)]
    runs = []
    for combo in combos:
        draws = {p.name: v for p, v in zip(params, combo)}
        values: dict[str, Any] = {}
        for p, v in zip(params, combo):
            for tg in p.targets:
                values[tg] = float(v) * float(_base_value(system, tg)) if p.is_scale else v
        runs.append({"draws": draws, "values": values})
    return runs


# --------------------------------------------------------------------------- one run (worker side)

_EXIT1_RE = re.compile(r"funnel exit #(\d+) at t = ([^ ]+) s: (.*?) >= 1")
_STRICT_RE = re.compile(r"funnel exit at t = ([^ ]+) s: (.*?) >= 1 \(strict")
_XI_RE = re.compile(r"\|xi_(\w)\| = ")


def _first_exit_from_log(messages) -> tuple[float, str] | None:
    for m in messages:
        text = m.message
        hit = _EXIT1_RE.search(text)
        if hit and hit.group(1) == "1":
            return float(hit.group(2)), "+".join(_XI_RE.findall(hit.group(3)))
        hit = _STRICT_RE.search(text)
        if hit:
            return float(hit.group(1)), "+".join(_XI_RE.findall(hit.group(2)))
    return None


def _metrics(data: np.ndarray, messages, ctrl: str, plant: str, steady_from: float | None,
             controller_params: Mapping[str, Any]) -> dict[str, Any]:
    """Figures of merit of one (possibly partial) recorded run."""
    row: dict[str, Any] = {}
    names = data.dtype.names or ()
    n = len(data)
    row["t_end"] = float(data["time"][-1]) if n else None
    for ch in CHANNELS:
        col = f"{ctrl}.xi_peak.{ch}"
        row[f"peak_{ch}"] = float(data[col][-1]) if n and col in names else None
    peaks = {ch: row[f"peak_{ch}"] for ch in CHANNELS if row[f"peak_{ch}"] is not None}
    if peaks:
        worst = max(peaks, key=lambda c: (peaks[c] if math.isfinite(peaks[c]) else math.inf))
        row["peak_max"], row["worst_channel"] = peaks[worst], worst
    else:
        row["peak_max"] = row["worst_channel"] = None
    vcol = f"{ctrl}.funnel.violations"
    row["violations"] = int(data[vcol][-1]) if n and vcol in names else None
    first = _first_exit_from_log(messages)
    row["first_exit_t"] = row["first_exit_channels"] = row["first_exit_source"] = None
    if first is not None:
        row["first_exit_t"], row["first_exit_channels"], row["first_exit_source"] = first[0], first[1], "log"
    elif n and f"{ctrl}.funnel.ok" in names:
        bad = np.nonzero(~data[f"{ctrl}.funnel.ok"].astype(bool))[0]
        if len(bad):
            i = int(bad[0])
            chans = [ch for ch in CHANNELS if f"{ctrl}.xi.{ch}" in names and abs(data[f"{ctrl}.xi.{ch}"][i]) >= 1.0]
            row["first_exit_t"], row["first_exit_channels"] = float(data["time"][i]), "+".join(chans)
            row["first_exit_source"] = "recording"
    # steady-state window
    row["ss_from"] = row["e_d_min"] = row["e_d_max"] = row["e_d_final"] = None
    if n:
        t = data["time"]
        if steady_from is None:
            from auvppc.control import PpcParams

            from .analysis import settling_time

            cp = {k: v for k, v in controller_params.items() if k != "strict"}
            t_settle = settling_time(PpcParams(**cp))
            t0, t1 = float(t[0]), float(t[-1])
            ss = t_settle if t_settle <= t1 else t0 + 0.75 * (t1 - t0)
        else:
            ss = steady_from
        mask = t >= ss - 1e-9
        ecol = f"{ctrl}.err.e_d"
        if ecol in names and mask.any():
            e = data[ecol][mask]
            row.update(ss_from=float(ss), e_d_min=float(e.min()), e_d_max=float(e.max()), e_d_final=float(e[-1]))
    for s in ("u", "v", "w", "p"):
        col = f"{plant}.nu.{s}"
        row[f"max_abs_{s}"] = float(np.max(np.abs(data[col]))) if n and col in names else None
    return row


def _short(text: str) -> str:
    text = " | ".join(line.strip() for line in str(text).splitlines() if line.strip())
    return text if len(text) <= MAX_ERROR_CHARS else text[:MAX_ERROR_CHARS] + " ..."


def _worker(task: dict[str, Any]) -> dict[str, Any]:
    """Run one perturbed system; never raises (a failure is a row)."""
    from .engine.errors import CosimError, SystemDescriptionError
    from .engine.master import run
    from .engine.system import apply_overrides

    t0 = time.perf_counter()
    if task.get("_test_exit") is not None:  # test hook: a worker that dies (tests/test_campaign.py)
        os._exit(int(task["_test_exit"]))
    row: dict[str, Any] = {"run": task["run"], "pid": os.getpid()}
    system = task["system"]
    ctrl, plant = task["controller"], task["plant"]
    try:
        system = apply_overrides(system, task["overrides"])
        n = max(1, int(round(task["record_interval"] / system.step)))
        system = system.replace(output_interval=n * system.step,
                                record=(f"{ctrl}.xi_peak.*", f"{ctrl}.funnel.*", f"{ctrl}.xi.*",
                                        f"{ctrl}.err.e_d", f"{plant}.nu.*"))
        cp = dict(system.component(ctrl).parameters)
        try:
            result = run(system)
            error = None
        except CosimError as exc:
            result, error = exc.result, exc
        data = result.data if result is not None else np.zeros(0, dtype=[("time", float)])
        msgs = (result.messages if result is not None else {}).get(ctrl, [])
        if error is not None and error.component == ctrl:
            msgs = list(msgs) + list(error.messages)
        row.update(_metrics(data, msgs, ctrl, plant, task["steady_from"], cp))
        row["steps"] = int(result.steps) if result is not None else 0
        if error is None:
            failed = (row["violations"] or 0) > 0 or (row["peak_max"] is not None and row["peak_max"] >= 1.0)
            row["outcome"] = "funnel-exit" if failed else "pass"
        else:
            row["error"] = _short(str(error))
            if error.call != "fmi2DoStep" and row["steps"] == 0:
                row["outcome"] = "init-failed"
            elif error.component == ctrl and _first_exit_from_log(error.messages) is not None:
                row["outcome"] = "funnel-exit"
            else:
                row["outcome"] = "sim-failed"
    except SystemDescriptionError as exc:
        row.update(outcome="invalid", error=_short(str(exc)))
    except Exception as exc:  # a bug: keep the text, lose nothing else
        row.update(outcome="error", error=_short(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    row["wall_s"] = time.perf_counter() - t0
    return row


# --------------------------------------------------------------------------- campaign (parent side)


@dataclass
class CampaignResult:
    """Rows (in run order), the summary and the files written."""

    spec: CampaignSpec
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    out_dir: Path
    files: list[Path]


def _param_columns(spec: CampaignSpec) -> list[str]:
    cols: list[str] = []
    for p in spec.parameters:
        if p.is_scale:
            cols.append(f"scale:{p.name}")
        cols += [tg for tg in p.targets if tg not in cols]
    return cols


METRIC_COLUMNS = (["outcome"] + [f"peak_{c}" for c in CHANNELS]
                  + ["peak_max", "worst_channel", "violations", "first_exit_t", "first_exit_channels",
                     "first_exit_source", "ss_from", "e_d_min", "e_d_max", "e_d_final", "max_abs_p", "max_abs_u",
                     "max_abs_v", "max_abs_w", "t_end", "steps", "wall_s", "pid", "error"])


def _fmu_snapshot(system, dest: Path) -> dict[str, str]:
    """Copy the system's bare-named FMUs to ``dest`` (one consistent set for the
    whole campaign, whatever is rebuilt meanwhile); their build stamps by model."""
    from .build import stamp_of

    stamps = {}
    for c in system.components:
        if not c.is_bare:
            continue
        src = system.resolve_fmu(c)
        if not (dest / src.name).exists():
            shutil.copy2(src, dest / src.name)
        ports = src.with_name(f"{src.stem}_OspModelDescription.xml")   # its typed ports (cosim.engine.ospis)
        if ports.is_file() and not (dest / ports.name).exists():
            shutil.copy2(ports, dest / ports.name)
        st = stamp_of(dest / src.name) or {}
        stamps[c.fmu] = st.get("sha256", "unknown")
    return stamps


def _fmt_csv(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


class _Writer:
    """campaign.csv, one flushed row per finished run."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = path
        self.columns = columns
        self.f = open(path, "w", newline="", encoding="utf-8")
        self.w = csv.DictWriter(self.f, fieldnames=columns, extrasaction="ignore")
        self.w.writeheader()
        self.f.flush()

    def add(self, row: Mapping[str, Any]) -> None:
        self.w.writerow({k: _fmt_csv(row.get(k)) for k in self.columns})
        self.f.flush()
        os.fsync(self.f.fileno())

    def close(self) -> None:
        self.f.close()


def _pool(workers: int) -> cf.ProcessPoolExecutor:
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def _execute(tasks: list[dict[str, Any]], workers: int, on_row: Callable[[dict[str, Any]], None]) -> None:
    """Run the tasks with at most ``workers`` in flight; a worker that dies is
    retried alone, and a second death is recorded as ``crashed``."""
    pending = list(reversed(tasks))
    suspects: list[dict[str, Any]] = []

    def crashed(task, exc):
        return {"run": task["run"], "outcome": "crashed", "wall_s": None,
                "error": _short(f"the worker process died twice running this run ({type(exc).__name__}: {exc})")}

    while pending or suspects:
        if suspects:  # each alone, so a second crash is its own
            task = suspects.pop()
            with _pool(1) as pool:
                try:
                    on_row(pool.submit(_worker, task).result())
                except BrokenProcessPool as exc:
                    on_row(crashed(task, exc))
            continue
        pool = _pool(workers)
        inflight: dict[cf.Future, dict[str, Any]] = {}
        try:
            while pending or inflight:
                while pending and len(inflight) < workers:
                    task = pending.pop()
                    inflight[pool.submit(_worker, task)] = task
                done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                broken = False
                for fut in done:
                    task = inflight.pop(fut)
                    try:
                        on_row(fut.result())
                    except BrokenProcessPool:
                        suspects.append(task)
                        broken = True
                if broken:
                    suspects += list(inflight.values())
                    inflight.clear()
                    log.warning("a worker process died; rerunning %d run(s) alone", len(suspects))
                    break
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def run_campaign(spec: CampaignSpec, out_dir: str | Path | None = None, *, fmu_dir: str | Path | None = None,
                 progress: Callable[[dict[str, Any], int, int], None] | None = None) -> CampaignResult:
    """Run a campaign and write campaign.csv, summary.json, campaign.md (and map.png).

    Parameters
    ----------
    spec
        The campaign (:func:`load_spec`, :func:`parse_spec`).
    out_dir
        Output directory; default ``artifacts/campaigns/<name>``.  An
        existing campaign.csv there is replaced.
    fmu_dir
        Where the scenario's bare FMU names resolve (default: the project's
        ``artifacts/fmus``, built if missing or outdated).  The FMUs are
        copied once at the start, so a rebuild during the campaign does not
        mix versions.
    progress
        Called as ``progress(row, done, total)`` after each run.

    Raises
    ------
    CampaignSpecError
        Before any run, for every problem of the spec (unknown names with close matches).
    """
    from .build import ensure_built
    from .engine.system import apply_overrides, validate

    if fmu_dir is None:
        fmu_dir = ensure_built()
    system = base_system(spec, fmu_dir=fmu_dir)
    problems = validate(system)
    if problems:
        raise CampaignSpecError([f"{spec.source}: base system: {p}" for p in problems])
    problems = check_spec(spec, system)
    if spec.n_runs < 1:
        problems.append(f"{spec.source}: the campaign has no run")
    if problems:
        raise CampaignSpecError(problems)
    roles = _roles(system)
    if "PpcController" not in roles or "AuvPlant" not in roles:
        raise CampaignSpecError([f"{spec.source}: the scenario needs a PpcController and an AuvPlant component"])
    runs = sample(spec, system)

    out = Path(out_dir) if out_dir is not None else _default_out() / spec.name
    out.mkdir(parents=True, exist_ok=True)
    pcols = _param_columns(spec)
    ratio_cols = ["m_u/m_v", "m_u/m_w", "munk_ratio"]
    columns = ["run"] + pcols + ratio_cols + METRIC_COLUMNS
    snapshot = Path(tempfile.mkdtemp(prefix="campaign_fmus_"))
    rows: dict[int, dict[str, Any]] = {}
    load0 = os.getloadavg()
    wall0 = time.perf_counter()
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    writer = _Writer(out / "campaign.csv", columns)
    try:
        stamps = _fmu_snapshot(system, snapshot)
        base = system.replace(fmu_dir=snapshot)
        plant = roles["AuvPlant"]
        tasks, prefilled = [], []
        for i, r in enumerate(runs):
            info: dict[str, Any] = {"run": i}
            for p in spec.parameters:
                if p.is_scale:
                    info[f"scale:{p.name}"] = r["draws"][p.name]
            info.update(r["values"])
            over = run_overrides(system, r["values"])
            try:
                sysi = apply_overrides(base, over)
                pp = sysi.component(plant).parameters
                mu = float(pp.get("m_u", _param(sysi, plant, "m_u")))
                info["m_u/m_v"] = mu / float(pp.get("m_v", _param(sysi, plant, "m_v")))
                info["m_u/m_w"] = mu / float(pp.get("m_w", _param(sysi, plant, "m_w")))
                info["munk_ratio"] = max(info["m_u/m_v"], info["m_u/m_w"])
            except Exception as exc:  # should not happen after check_spec; record, do not lose the campaign
                prefilled.append({**info, "outcome": "invalid", "error": _short(str(exc))})
                continue
            rows[i] = info
            tasks.append({"run": i, "system": base, "overrides": over, "controller": roles["PpcController"],
                          "plant": plant, "record_interval": spec.record_interval,
                          "steady_from": spec.steady_from})
        done = 0
        total = len(runs)

        def on_row(res: dict[str, Any]) -> None:
            nonlocal done
            row = {**rows.get(res["run"], {}), **res}
            rows[res["run"]] = row
            writer.add(row)
            done += 1
            if progress is not None:
                progress(row, done, total)

        for row in prefilled:
            rows[row["run"]] = {}
            on_row(row)
        _execute(tasks, spec.workers, on_row)
    finally:
        writer.close()
        shutil.rmtree(snapshot, ignore_errors=True)
    wall = time.perf_counter() - wall0
    ordered = [rows[i] for i in sorted(rows)]
    extra = dict(started=started, load_average_start=list(load0), load_average_end=list(os.getloadavg()),
                 fmu_sha256=stamps, columns=columns)
    files = write_reports(spec, ordered, out, wall, system, extra)
    return CampaignResult(spec, ordered, _read_json(out / "summary.json"), out, files)


def _read_json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


def write_reports(spec: CampaignSpec, rows: list[dict[str, Any]], out: Path, wall: float | None, system,
                  extra: Mapping[str, Any] | None = None) -> list[Path]:
    """summary.json, campaign.md and (2-D grid) map.png from the rows; the files written."""
    pcols = _param_columns(spec)
    summary = _summarize(spec, rows, wall, pcols)
    summary.update(extra or {})
    summary.update(out_dir=str(out), base_system={"scenario": str(spec.scenario_path()), "step": system.step,
                                                  "stop_time": system.stop_time, "algorithm": system.algorithm})
    files = [out / "campaign.csv", out / "summary.json", out / "campaign.md"]
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default), encoding="utf-8")
    grid = _grid_axes(spec)
    if grid is not None and len(grid) == 2:
        try:
            files.append(plot_map(spec, rows, out / "map.png"))
        except Exception as exc:  # a figure must not cost the campaign's tables
            log.warning("map.png not written: %s", exc)
    (out / "campaign.md").write_text(_markdown(spec, rows, summary, pcols), encoding="utf-8")
    return files


_TEXT_COLUMNS = {"outcome", "worst_channel", "first_exit_channels", "first_exit_source", "error"}


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a campaign.csv (numbers as int or float, empty cells as None), in run order."""
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if v == "" or v is None:
                    row[k] = None
                elif k in _TEXT_COLUMNS:
                    row[k] = v
                else:
                    try:
                        row[k] = int(v)
                    except ValueError:
                        try:
                            row[k] = float(v)
                        except ValueError:
                            row[k] = v
            rows.append(row)
    return sorted(rows, key=lambda r: r["run"])


def rebuild_reports(spec: CampaignSpec, out_dir: str | Path, fmu_dir: str | Path | None = None) -> list[Path]:
    """Rewrite summary.json, campaign.md and map.png from an existing campaign.csv
    (after an interrupted campaign, or a change of the report); timings are
    kept from a previous summary.json if there is one."""
    out = Path(out_dir)
    rows = read_rows(out / "campaign.csv")
    old = _read_json(out / "summary.json") if (out / "summary.json").exists() else {}
    keep = {k: old[k] for k in ("started", "load_average_start", "load_average_end", "fmu_sha256", "columns")
            if k in old}
    keep["rebuilt_from_csv"] = True
    return write_reports(spec, rows, out, old.get("wall_time_s"), base_system(spec, fmu_dir=fmu_dir), keep)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


# --------------------------------------------------------------------------- summary, report, map


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _sensitivity(spec: CampaignSpec, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per drawn parameter, over the runs that started: pass rate below and above
    the median draw, and Spearman's rank correlation of the draw with log10 of
    the largest peak |xi| (positive: larger values, larger peaks)."""
    from scipy.stats import spearmanr

    started = [r for r in rows if r.get("outcome") in ("pass", "funnel-exit", "sim-failed")]
    out = []
    for p in spec.parameters:
        col = _draw_column(p)
        pts = [(float(r[col]), r) for r in started if _finite(r.get(col))]
        xs = np.array([x for x, _ in pts])
        if len(pts) < 4 or np.ptp(xs) == 0:
            continue
        med = float(np.median(xs))
        lo = [r for x, r in pts if x <= med]
        hi = [r for x, r in pts if x > med]
        rate = (lambda rs: sum(r["outcome"] == "pass" for r in rs) / len(rs) if rs else None)
        fin = [(x, math.log10(r["peak_max"])) for x, r in pts if _finite(r.get("peak_max")) and r["peak_max"] > 0]
        rho = float(spearmanr([a for a, _ in fin], [b for _, b in fin])[0]) if len(fin) >= 4 else None
        out.append({"parameter": col, "median_draw": med, "pass_rate_at_or_below_median": rate(lo),
                    "pass_rate_above_median": rate(hi), "spearman_draw_vs_log_peak": rho})
    out.sort(key=lambda d: -abs(d["spearman_draw_vs_log_peak"] or 0.0))
    return out


#: Classes of the first funnel exit time [s] in the Munk-ratio table.
EXIT_CLASSES = (("exit < 1 s", 0.0, 1.0), ("exit 1-10 s", 1.0, 10.0), ("exit >= 10 s", 10.0, math.inf))


def _by_munk_ratio(rows: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Outcome counts (passes, first exits by time class, others) for
    max(m_u/m_v, m_u/m_w) < 1 (a slender body) and >= 1 (the Munk coupling
    (m_u - m_v) u v, (m_w - m_u) u w of eqs. (9)-(10) of the other sign)."""
    out: dict[str, dict[str, int]] = {}
    for label, test in (("munk_ratio < 1", lambda x: x < 1.0), ("munk_ratio >= 1", lambda x: x >= 1.0)):
        rs = [r for r in rows if _finite(r.get("munk_ratio")) and test(r["munk_ratio"])]
        d = {"runs": len(rs), "pass": sum(r.get("outcome") == "pass" for r in rs)}
        for name, a, b in EXIT_CLASSES:
            d[name] = sum(1 for r in rs if r.get("outcome") == "funnel-exit" and _finite(r.get("first_exit_t"))
                          and a <= r["first_exit_t"] < b)
        d["other"] = d["runs"] - d["pass"] - sum(d[n] for n, _, _ in EXIT_CLASSES)
        out[label] = d
    return out


def _summarize(spec: CampaignSpec, rows: list[dict[str, Any]], wall: float, pcols: list[str]) -> dict[str, Any]:
    counts = {o: sum(1 for r in rows if r.get("outcome") == o) for o in OUTCOMES}
    ran = counts["pass"] + counts["funnel-exit"] + counts["sim-failed"]
    channels = {}
    for ch in CHANNELS:
        vals = [r[f"peak_{ch}"] for r in rows if _finite(r.get(f"peak_{ch}"))]
        channels[ch] = {"median_peak": float(np.median(vals)) if vals else None,
                        "max_peak": float(max(vals)) if vals else None,
                        "runs_with_peak_ge_1": sum(1 for v in vals if v >= 1.0),
                        "first_exit_here": sum(1 for r in rows if ch in (r.get("first_exit_channels") or "").split("+"))}
    walls = [r["wall_s"] for r in rows if _finite(r.get("wall_s"))]
    worst = sorted((r for r in rows if _finite(r.get("peak_max"))), key=lambda r: -r["peak_max"])[:10]
    exits = [r["first_exit_t"] for r in rows if _finite(r.get("first_exit_t"))]
    early = sum(1 for t in exits if t < EARLY_EXIT_S)
    return {
        "spec": spec.as_dict(),
        "runs": len(rows),
        "outcomes": counts,
        "pass_rate_all": counts["pass"] / len(rows) if rows else None,
        "pass_rate_of_started": counts["pass"] / ran if ran else None,
        "note": "pass_rate_of_started excludes init-failed, invalid, crashed and error runs",
        "channels": channels,
        "first_exit_time": {"min": min(exits), "median": float(np.median(exits)), "max": max(exits),
                            f"before_{EARLY_EXIT_S:g}_s": early, f"at_or_after_{EARLY_EXIT_S:g}_s": len(exits) - early}
        if exits else None,
        "sensitivity": _sensitivity(spec, rows),
        "by_munk_ratio": _by_munk_ratio(rows),
        "worst_runs": [{k: r.get(k) for k in ["run", "outcome", "peak_max", "worst_channel", "first_exit_t",
                                              "first_exit_channels"] + pcols + ["m_u/m_v", "m_u/m_w"]}
                       for r in worst],
        "wall_time_s": wall,
        "run_wall_s": {"sum": float(sum(walls)), "median": float(np.median(walls)), "max": float(max(walls))}
        if walls else None,
        "parallel_speedup": float(sum(walls) / wall) if walls and wall else None,
        "failures": [{"run": r["run"], "outcome": r["outcome"], "error": r.get("error")}
                     for r in rows if r.get("outcome") in ("init-failed", "sim-failed", "invalid", "crashed", "error")],
    }


def _g(x: Any, fmt: str = ".3g") -> str:
    if x is None or x == "":
        return "-"
    if isinstance(x, float):
        return format(x, fmt)
    return str(x)


def _pct(x: Any) -> str:
    return "-" if x is None else f"{x:.0%}"


def _grid_axes(spec: CampaignSpec) -> list[Parameter] | None:
    """The grid's parameters with more than one value (None if not a grid)."""
    if spec.sampling != "grid":
        return None
    return [p for p in spec.parameters if len(p.grid_values()) > 1]


def _draw_column(p: Parameter) -> str:
    return f"scale:{p.name}" if p.is_scale else p.targets[0]


def _markdown(spec: CampaignSpec, rows: list[dict[str, Any]], s: dict[str, Any], pcols: list[str]) -> str:
    o = s["outcomes"]
    L = [f"# Campaign `{spec.name}`", "", spec.description or "", "",
         f"- base scenario: `{spec.scenario}` ({s['base_system']['stop_time']:g} s at h = "
         f"{s['base_system']['step']:g} s, {s['base_system']['algorithm']}); spec: {spec.source}",
         (f"- fixed overrides ([set]): " + ", ".join(f"`{k} = {v}`" for k, v in spec.set.items())
          if spec.set else "- fixed overrides ([set]): none"),
         f"- sampling: {spec.sampling}, {s['runs']} runs, seed {spec.seed}, {spec.workers} worker(s)",
         f"- wall time: {_g(s['wall_time_s'], '.1f')} s" + (
             f" (per run: median {s['run_wall_s']['median']:.1f} s, max {s['run_wall_s']['max']:.1f} s; "
             f"sum of run wall times / campaign wall time = {_g(s['parallel_speedup'], '.2f')})"
             if s.get("run_wall_s") else ""),
         (f"- load average (1 min) at start / end: {s['load_average_start'][0]:.2f} / "
          f"{s['load_average_end'][0]:.2f} (other jobs share the machine)" if "load_average_start" in s else ""),
         "", "## Outcomes", "", "| outcome | runs |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in o.items() if v]
    pr = s["pass_rate_all"]
    ps = s["pass_rate_of_started"]
    L += ["", f"Pass rate: {pr:.1%} of all runs" + (f", {ps:.1%} of the runs that started (not init-failed, "
                                                     f"invalid, crashed or error)" if ps is not None else ""), ""]
    L += ["## Channels", "", "| channel | median peak abs(xi) | max peak abs(xi) | runs with peak >= 1 | "
          "first exit in it |", "|---|---|---|---|---|"]
    for ch, c in s["channels"].items():
        L.append(f"| {ch} | {_g(c['median_peak'])} | {_g(c['max_peak'])} | {c['runs_with_peak_ge_1']} | "
                 f"{c['first_exit_here']} |")
    if s.get("first_exit_time"):
        fe = s["first_exit_time"]
        L += ["", f"First funnel exit time over the failing runs: min {fe['min']:.3g} s, median "
                  f"{fe['median']:.3g} s, max {fe['max']:.3g} s; {fe[f'before_{EARLY_EXIT_S:g}_s']} in the "
                  f"first {EARLY_EXIT_S:g} s (initial transient), {fe[f'at_or_after_{EARLY_EXIT_S:g}_s']} later."]
    bm = s.get("by_munk_ratio") or {}
    if any(d["runs"] for d in bm.values()):
        keys = ["runs", "pass"] + [n for n, _, _ in EXIT_CLASSES] + ["other"]
        L += ["", "## By Munk ratio max(m_u/m_v, m_u/m_w) and first-exit time", "",
              "| | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
        L += [f"| {label} | " + " | ".join(str(d[k]) for k in keys) + " |" for label, d in bm.items()]
    if s.get("sensitivity"):
        L += ["", "## Sensitivity (runs that started)", "",
              "| parameter | median draw | pass rate at or below | pass rate above | Spearman draw vs log peak |",
              "|---|---|---|---|---|"]
        for d in s["sensitivity"]:
            L.append(f"| {d['parameter']} | {_g(d['median_draw'])} | {_pct(d['pass_rate_at_or_below_median'])} | "
                     f"{_pct(d['pass_rate_above_median'])} | {_g(d['spearman_draw_vs_log_peak'], '+.2f')} |")
    shown = [c for c in pcols if c.startswith("scale:")] or pcols[:6]
    L += ["", "## Worst runs (by largest peak abs(xi))", "",
          "| run | outcome | peak | channel | first exit [s] | " + " | ".join(shown) + " | m_u/m_v | m_u/m_w |",
          "|---" * (7 + len(shown)) + "|"]
    for r in s["worst_runs"]:
        L.append(f"| {r['run']} | {r['outcome']} | {_g(r['peak_max'])} | {r['worst_channel']} | "
                 f"{_g(r['first_exit_t'])} {('(' + r['first_exit_channels'] + ')') if r.get('first_exit_channels') else ''} | "
                 + " | ".join(_g(r.get(c)) for c in shown) + f" | {_g(r.get('m_u/m_v'))} | {_g(r.get('m_u/m_w'))} |")
    axes = _grid_axes(spec)
    if axes and len(axes) == 2:
        px, py = axes
        cx, cy = _draw_column(px), _draw_column(py)
        xs, ys = px.grid_values(), py.grid_values()
        L += ["", f"## Map: largest peak abs(xi) (outcome), rows {cy}, columns {cx}", "",
              f"| {cy} \\ {cx} | " + " | ".join(_g(x) for x in xs) + " |", "|---" * (len(xs) + 1) + "|"]
        idx = {(r.get(cx), r.get(cy)): r for r in rows}
        ratio = {x: next((r.get("m_u/m_v") for r in rows if r.get(cx) == x), None) for x in xs}
        if any(_finite(v) for v in ratio.values()) and len({round(v, 9) for v in ratio.values() if _finite(v)}) > 1:
            L.append("| (m_u/m_v) | " + " | ".join(_g(ratio[x]) for x in xs) + " |")
        for y in ys:
            cells = []
            for x in xs:
                r = idx.get((x, y), {})
                tag = {"pass": "ok", "funnel-exit": f"exit {_g(r.get('first_exit_t'))} s {r.get('first_exit_channels') or ''}"}.get(
                    r.get("outcome"), r.get("outcome", "?"))
                cells.append(f"{_g(r.get('peak_max'))} ({tag.strip()})")
            L.append(f"| {_g(y)} | " + " | ".join(cells) + " |")
    if s["failures"]:
        L += ["", "## Failures other than funnel exits", ""]
        for f_ in s["failures"][:20]:
            L.append(f"- run {f_['run']} ({f_['outcome']}): {(f_['error'] or '')[:300]}")
    return "\n".join(L) + "\n"


def plot_map(spec: CampaignSpec, rows: list[dict[str, Any]], path: Path) -> Path:
    """Heat map of the largest peak |xi| over a 2-D grid, with the |xi| = 1 contour.

    Colour: log10 of the largest peak |xi| over the six channels (a diverged
    run reaches 1e4; white is |xi| = 1); the black line separates passing
    from failing grid points (level 0.5 of the pass/fail indicator, so it
    runs midway between neighbours); cells marked x left a funnel, "?" did
    not run to a verdict (init-failed, invalid, crashed, error).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    px, py = _grid_axes(spec)
    cx, cy = _draw_column(px), _draw_column(py)
    xs, ys = px.grid_values(), py.grid_values()
    Z = np.full((len(ys), len(xs)), np.nan)
    outcome = np.full((len(ys), len(xs)), "", dtype=object)
    for r in rows:
        try:
            i, j = ys.index(r.get(cy)), xs.index(r.get(cx))
        except ValueError:
            continue
        if _finite(r.get("peak_max")) and r["peak_max"] > 0:
            Z[i, j] = math.log10(r["peak_max"])
        outcome[i, j] = r.get("outcome", "")
    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    finite = np.isfinite(Z)
    lo = min(math.log10(0.3), float(np.nanmin(Z)) if finite.any() else -1.0)
    hi = max(1.0, float(np.nanmax(Z)) if finite.any() else 1.0)
    im = ax.imshow(Z, origin="lower", cmap="RdYlGn_r", norm=TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi),
                   aspect="auto", extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
    fail = np.where(outcome == "pass", 0.0, np.where(outcome == "funnel-exit", 1.0, np.nan))
    if len(xs) > 1 and len(ys) > 1 and np.nanmin(fail) == 0.0 and np.nanmax(fail) == 1.0:
        # the pass/fail boundary: level 0.5 of the indicator, midway between a passing and a failing point
        ax.contour(np.arange(len(xs)), np.arange(len(ys)), fail, levels=[0.5], colors="k", linewidths=2)
    for i in range(len(ys)):
        for j in range(len(xs)):
            txt = "n/a" if not np.isfinite(Z[i, j]) else f"{10 ** Z[i, j]:.3g}"
            mark = {"funnel-exit": "\u00d7 ", "pass": ""}.get(outcome[i, j], "? ")
            ax.text(j, i, mark + txt, ha="center", va="center", fontsize=8)
    ratios = {x: next((r.get("m_u/m_v") for r in rows if r.get(cx) == x), None) for x in xs}
    if all(_finite(v) for v in ratios.values()) and len({round(v, 9) for v in ratios.values()}) > 1:
        ax.set_xticks(range(len(xs)), [f"{x:.3g}\n({ratios[x]:.2f})" for x in xs])
        ax.set_xlabel(f"{cx}  (m_u/m_v)")
    else:
        ax.set_xticks(range(len(xs)), [_g(x) for x in xs])
        ax.set_xlabel(cx)
    ax.set_yticks(range(len(ys)), [_g(y) for y in ys])
    ax.set_ylabel(cy)
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("log10 of the largest peak |xi| over the 6 channels")
    ax.set_title(f"{spec.name}: prescribed performance held (green) or lost (red, \u00d7); "
                 f"black: pass/fail boundary", fontsize=9)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m cosim campaign``."""
    parser.add_argument("scenario", nargs="?", default=None,
                        help="base scenario (built-in name or TOML file), overriding the spec's; or, without "
                             "--spec, a built-in campaign name (" + ", ".join(BUILTIN_SPECS) + ")")
    parser.add_argument("--spec", default=None,
                        help="campaign TOML file or built-in campaign name (default: model-uncertainty)")
    parser.add_argument("--runs", type=int, default=None, help="number of runs (lhs/random sampling)")
    parser.add_argument("--stop-time", type=float, default=None, help="stop time of every run [s]")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: the spec's, 2)")
    parser.add_argument("--seed", type=int, default=None, help="sampling seed (same seed, same rows)")
    parser.add_argument("--out", default=None, help="output directory (default: artifacts/campaigns/<name>)")
    parser.add_argument("--show-spec", action="store_true",
                        help="print the campaign spec as written (TOML, before --runs etc.) and exit")
    parser.add_argument("--report-only", action="store_true",
                        help="rebuild summary.json, campaign.md and map.png from the campaign.csv in the output "
                             "directory, without running (same spec options as the run)")


def _spec_from_args(args) -> CampaignSpec:
    name = args.spec
    scenario = args.scenario
    if name is None and scenario in BUILTIN_SPECS:
        name, scenario = scenario, None
    spec = load_spec(name or "model-uncertainty")
    changes: dict[str, Any] = {}
    if scenario is not None:
        changes["scenario"] = scenario
        changes["base_dir"] = None
    if args.runs is not None:
        if spec.sampling == "grid":
            raise CampaignSpecError([f"--runs {args.runs}: the campaign {spec.name!r} is a grid of "
                                     f"{spec.n_runs} points; --runs applies to lhs/random sampling"])
        changes["runs"] = args.runs
    if args.stop_time is not None:
        changes["stop_time"] = args.stop_time
    if args.workers is not None:
        changes["workers"] = args.workers
    if args.seed is not None:
        changes["seed"] = args.seed
    spec = spec.replace(**changes) if changes else spec
    if spec.workers < 1 or (spec.runs is not None and spec.runs < 1):
        raise CampaignSpecError(["--workers and --runs must be >= 1"])
    return spec


def main(args: argparse.Namespace) -> int:
    """``python -m cosim campaign``: run a campaign, print a line per run and the summary."""
    import sys

    try:
        spec = _spec_from_args(args)
        if getattr(args, "show_spec", False):
            name = args.spec or (args.scenario if args.scenario in BUILTIN_SPECS else "model-uncertainty")
            text = BUILTIN_SPECS.get(name)
            print(text if text is not None else Path(name).read_text(encoding="utf-8"), end="")
            return 0
        out = Path(args.out) if args.out else _default_out() / spec.name
        if getattr(args, "report_only", False):
            if not (out / "campaign.csv").exists():
                print(f"cosim campaign: --report-only: no {out / 'campaign.csv'}", file=sys.stderr)
                return 2
            print("written: " + ", ".join(str(p) for p in rebuild_reports(spec, out)))
            return 0

        def progress(row, done, total):
            peak = row.get("peak_max")
            ex = f", first exit t = {row['first_exit_t']:.3f} s ({row['first_exit_channels']})" \
                if _finite(row.get("first_exit_t")) else ""
            print(f"[{done:3d}/{total}] run {row['run']:3d}: {row['outcome']:<11s} peak |xi| = "
                  f"{_g(peak, '.4g')} ({row.get('worst_channel') or '-'}){ex}, {_g(row.get('wall_s'), '.1f')} s",
                  flush=True)

        print(f"campaign {spec.name}: {spec.n_runs} runs of {spec.scenario} ({spec.sampling}, seed {spec.seed}), "
              f"{spec.workers} worker(s) -> {out}", flush=True)
        res = run_campaign(spec, out, progress=progress)
    except CampaignSpecError as exc:
        print(f"cosim campaign: {exc}", file=sys.stderr)
        return 2
    s = res.summary
    print(f"done in {s['wall_time_s']:.1f} s: " + ", ".join(f"{k} {v}" for k, v in s["outcomes"].items() if v)
          + f"; pass rate {s['pass_rate_all']:.1%}")
    print("written: " + ", ".join(str(p) for p in res.files))
    return 0
