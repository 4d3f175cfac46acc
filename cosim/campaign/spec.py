"""Campaign specs: the TOML format, its checks and the built-in campaigns.

See :mod:`cosim.campaign` for the format.  Syntax only: the names are checked
against the scenario and its FMUs by :func:`cosim.campaign.targets.check_spec`.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence


import numpy as np

from .. import scenarios
from ..analysis.exits import CHANNELS  # noqa: F401  (re-exported)
from ..engine.names import NAME_RULE, name_problem
from ..engine.tomlio import TomlError, flatten, parse_toml, read_toml
from ..studies.outcome import CAMPAIGN_WORDS



def _default_out() -> Path:
    from ..build.paths import home

    return home() / "campaigns"


SAMPLINGS = ("lhs", "random", "grid")
KINDS = ("scale", "uniform", "integers", "choice", "scale_choice", "offset")
#: The outcome column's words, in report order (:data:`cosim.studies.outcome.CAMPAIGN_WORDS`).
OUTCOMES = tuple(CAMPAIGN_WORDS.values())
#: Virtual targets and their units (expanded by :func:`run_overrides`).
VIRTUAL = {"initial.yaw": "deg", "initial.pitch": "deg", "initial.roll": "deg",
           "current.speed": "m/s", "current.direction": "deg"}
SYSTEM_TARGETS = ("system.step", "system.algorithm", "system.stop_time")
_CAMPAIGN_KEYS = ("name", "description", "scenario", "sampling", "runs", "seed", "stop_time", "workers",
                  "record_interval", "steady_from", "require", "max_redraws", "report")
#: Conditions a draw may be required to meet (redrawn until it does, counted).
REQUIREMENTS = ("slender", "admissible")
#: Optional report sections a spec may ask for.
REPORT_SECTIONS = ("munk",)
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

    @property
    def is_offset(self) -> bool:
        return self.kind == "offset"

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
    require: tuple[str, ...] = ()
    max_redraws: int = 1000
    report: tuple[str, ...] = ()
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
                "require": list(self.require), "max_redraws": self.max_redraws, "report": list(self.report),
                "parameters": [{k: (list(v) if isinstance(v, tuple) else v)
                                for k, v in dataclasses.asdict(p).items() if v is not None}
                               for p in self.parameters]}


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
    if kind in ("scale", "uniform", "integers", "offset"):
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
            doc = parse_toml(doc, where)
        except TomlError as exc:
            raise CampaignSpecError([str(exc)]) from None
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
    if not re.match(r"^[A-Za-z0-9_.\-]+$", name) or name_problem(name):
        problems.append(f"{where}: [campaign] name = {name!r} must be a plain name (letters, digits, . _ -): "
                        f"{name_problem(name) or NAME_RULE}")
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
    require = get("require", (list,), [], f"a list of {', '.join(REQUIREMENTS)}")
    for r in require:
        if r not in REQUIREMENTS:
            problems.append(f"{where}: [campaign] require: unknown condition {r!r}; use {', '.join(REQUIREMENTS)}"
                            f"{_suggest(str(r), REQUIREMENTS)}")
    if require and sampling != "random":
        problems.append(f"{where}: [campaign] require needs sampling = \"random\" (a redraw replaces one run's "
                        f"draw; a Latin hypercube or a grid cannot redraw one point)")
    max_redraws = get("max_redraws", (int,), 1000, "an integer >= 0")
    if max_redraws < 0:
        problems.append(f"{where}: [campaign] max_redraws = {max_redraws} must be >= 0")
    report = get("report", (list,), [], f"a list of {', '.join(REPORT_SECTIONS)}")
    for r in report:
        if r not in REPORT_SECTIONS:
            problems.append(f"{where}: [campaign] report: unknown section {r!r}; use {', '.join(REPORT_SECTIONS)}")

    fixed = doc.get("set", {})
    if not isinstance(fixed, dict):
        problems.append(f"{where}: set must be a table [set]")
        fixed = {}
    fixed = flatten(fixed)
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
            if tg in fixed and not p.is_offset:  # an offset applies to the [set] value
                problems.append(f"{where}: [parameters.{json.dumps(pname)}] target {tg!r} is also fixed in [set]")
        params.append(p)
    if problems:
        raise CampaignSpecError(problems)
    return CampaignSpec(name=name, scenario=scenario, parameters=tuple(params), sampling=sampling, runs=runs,
                        seed=seed, stop_time=None if stop is None else float(stop), workers=workers,
                        record_interval=float(rec), steady_from=None if ss is None else float(ss), set=fixed,
                        description=desc, source=source, base_dir=base_dir,
                        require=tuple(str(r) for r in require), max_redraws=int(max_redraws),
                        report=tuple(str(r) for r in report))


# --------------------------------------------------------------------------- built-in specs

#: Where the built-in campaign specs live: ``<name>.toml`` package data.
SPEC_DIR = Path(__file__).resolve().parent / "specs"


def _builtin_specs() -> dict[str, str]:
    return {p.stem: p.read_text(encoding="utf-8") for p in sorted(SPEC_DIR.glob("*.toml"))}


#: Built-in campaign specs, by name (TOML text in the documented format).
BUILTIN_SPECS: dict[str, str] = _builtin_specs()


def load_spec(spec: str | Path) -> CampaignSpec:
    """A built-in campaign by name (:data:`BUILTIN_SPECS`) or a campaign TOML file."""
    text_name = str(spec)
    if text_name in BUILTIN_SPECS:
        return parse_spec(BUILTIN_SPECS[text_name], source=f"built-in campaign {text_name!r}")
    path = Path(spec)
    if not path.exists():
        raise CampaignSpecError([f"{path}: cannot read the campaign spec (no such file); built-in "
                                 f"campaigns: {', '.join(BUILTIN_SPECS)}{_suggest(text_name, BUILTIN_SPECS)}"])
    try:
        doc = read_toml(path, "campaign spec")
    except TomlError as exc:
        raise CampaignSpecError([str(exc)]) from None
    return parse_spec(doc, source=str(path), base_dir=path.resolve().parent)
