"""A co-simulation system as data: components, connections, experiment, recording.

The master (:mod:`cosim.master`) runs a :class:`System`; this module describes,
loads, writes, overrides and validates it.  It knows FMI model descriptions
(read with :func:`fmpy.read_model_description`) but no physics.

TOML format (read with :mod:`tomllib`, written by :func:`dump_system`)::

    connections = [                          # top level, before any table
        "controller.tau.X -> plant.tau.X",   # component = text before the first dot
        "plant.pose.* -> controller.pose.*", # wildcard: matched by suffix
    ]

    [system]
    name = "paper"                # default: the file's stem
    step = 0.001                  # communication step h [s], > 0
    stop_time = 200.0             # [s]; start_time + an integer multiple of step
    start_time = 0.0              # [s], optional
    algorithm = "gauss-seidel"    # or "jacobi"
    order = ["controller", "plant", "disturbance", "reference"]  # optional (Gauss-Seidel)
    fmu_dir = "../artifacts/fmus" # optional; where bare FMU names resolve (relative to this file)

    [recording]
    interval = 0.01               # [s]; an integer multiple of step; default: every step
    variables = ["plant.pose.*", "controller.err.*"]   # fnmatch patterns on "component.variable"

    [components.plant]
    fmu = "AuvPlant"              # a bare name: <fmu_dir>/AuvPlant.fmu; else a path relative to this file

    [components.plant.parameters]
    R0_11 = 0.0                   # dotted names may be quoted ("pose.x" = 1) or dotted (pose.x = 1)

Port connections ``"plant.pose -> controller.pose"`` name typed ports
(OSP-IS variable groups, :mod:`cosim.engine.ospis`) instead of variables.
An FMU's ports come from ``<modelName>_OspModelDescription.xml`` beside the
FMU (or beside the system file), the file libcosim reads.  Before anything
runs, both ends must agree member by member: the same group type at every
level, the same number of members, the same unit and the same axis; every
mismatch is reported with its location.  The connection then expands to
scalar connections by position, as libcosim connects groups.  A name that is
a variable of the component is a variable, never a port.

Wildcard connections ``"a.p.* -> b.q.*"`` take every *output* of ``a`` whose
name matches ``p.*`` and connect it to the variable of ``b`` named ``q.`` plus
the same suffix, if ``b`` has it; they are expanded at validation time, from
the model descriptions.  A wildcard that connects nothing is an error.

Recording patterns containing ``*``, ``?`` or ``[`` match outputs, locals and
inputs; a pattern without them names one variable of any causality (a
parameter, say).  Columns come in the order of the patterns, then of the
components, then of the model description.

Bare FMU names resolve in, by priority: ``System.fmu_dir`` (from
``load_system(..., fmu_dir=...)``, ``[system] fmu_dir`` or
``--set system.fmu_dir=...``), the environment variable ``COSIM_FMU_DIR``,
then the current directory.  (The engine knows no project: the AUV layer
passes its own FMU directory, :func:`cosim.paths.fmu_dir`.)

Every problem found is reported with its location (file or system name, then
the TOML key) and collected: :class:`cosim.errors.SystemDescriptionError`
lists them all at once.
"""

from __future__ import annotations

import dataclasses
import difflib
import fnmatch
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence, Union

from . import ospis
from .errors import SystemDescriptionError

__all__ = [
    "Component", "Connection", "System", "Scalar", "ALGORITHMS",
    "load_system", "dump_system", "apply_overrides", "parse_scalar",
    "validate", "unconnected_inputs", "resolve", "Resolution", "ResolvedConnection",
    "model_description", "split_name", "check_port_connection", "INT32_MIN", "INT32_MAX",
]

Scalar = Union[float, int, bool, str]

#: Master algorithms; see :mod:`cosim.master`.
ALGORITHMS = ("gauss-seidel", "jacobi")

#: Range of the FMI 2.0 Integer type (``fmi2Integer`` is a C ``int``, 32 bits).
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1

#: Relative tolerance for "an integer multiple of the step".
MULTIPLE_RTOL = 1e-9

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_BARE_KEY_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
_GLOB_CHARS = set("*?[")


def split_name(full: str) -> tuple[str, str]:
    """``"controller.tau.X"`` -> ``("controller", "tau.X")``: split at the first dot."""
    comp, _, var = full.partition(".")
    return comp, var


def _suggest(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.6)
    if not close:
        return ""
    return "; did you mean " + " or ".join(repr(c) for c in close) + "?"


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class Component:
    """One FMU instance.

    Parameters
    ----------
    name
        Instance name, unique in the system, without dots.
    fmu
        A bare model name (``"AuvPlant"``, resolved as ``<fmu_dir>/AuvPlant.fmu``)
        or a path to an ``.fmu`` file.
    parameters
        Start values of variables with causality ``parameter``, by variable name.
    """

    name: str
    fmu: Union[str, Path]
    parameters: dict[str, Scalar] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "parameters", dict(self.parameters))

    @property
    def is_bare(self) -> bool:
        """True if :attr:`fmu` is a model name to resolve in the FMU directory."""
        return is_bare_fmu_name(self.fmu)


def is_bare_fmu_name(fmu: Union[str, Path]) -> bool:
    """A bare name has no directory part and no ``.fmu`` suffix."""
    if isinstance(fmu, Path):
        return False
    return "/" not in fmu and "\\" not in fmu and not fmu.lower().endswith(".fmu")


@dataclass(frozen=True)
class Connection:
    """A connection ``src -> dst`` between two variables, as ``"component.variable"``.

    ``Connection("controller.tau.X", "plant.tau.X")``; the component is the text
    before the first dot, the variable the rest.  Both sides may end in ``*``
    (a wildcard connection, see the module docstring).
    """

    src: str
    dst: str

    @classmethod
    def parse(cls, text: str) -> "Connection":
        """Parse ``"a.b.c -> d.e.f"``; raise ValueError naming the problem."""
        if not isinstance(text, str):
            raise ValueError(f"must be a string like 'a.x -> b.u', not {type(text).__name__}")
        if text.count("->") != 1:
            raise ValueError(f"{text!r} must contain exactly one '->' (like 'plant.pose.x -> controller.pose.x')")
        src, dst = (s.strip() for s in text.split("->"))
        conn = cls(src, dst)
        problem = conn.syntax_problem()
        if problem:
            raise ValueError(f"{text!r}: {problem}")
        return conn

    def syntax_problem(self) -> str:
        """A description of what is wrong with the names, or ``""``."""
        for side, full in (("source", self.src), ("destination", self.dst)):
            comp, var = split_name(full)
            if not comp or not var:
                return f"{side} {full!r} must look like 'component.variable'"
            if not _NAME_RE.match(comp):
                return f"{side} component name {comp!r} is not a valid name"
            if any(ch.isspace() for ch in full):
                return f"{side} {full!r} contains white space"
        ws, wd = "*" in self.src, "*" in self.dst
        if ws or wd:
            if not (ws and wd):
                return "a wildcard must appear on both sides"
            if self.src.count("*") != 1 or self.dst.count("*") != 1 \
                    or not self.src.endswith("*") or not self.dst.endswith("*"):
                return "a wildcard connection must end in a single '*' on both sides (like 'a.p.* -> b.q.*')"
            if "*" in split_name(self.src)[0] or "*" in split_name(self.dst)[0]:
                return "component names cannot be wildcards"
        return ""

    @property
    def src_component(self) -> str:
        return split_name(self.src)[0]

    @property
    def src_variable(self) -> str:
        return split_name(self.src)[1]

    @property
    def dst_component(self) -> str:
        return split_name(self.dst)[0]

    @property
    def dst_variable(self) -> str:
        return split_name(self.dst)[1]

    @property
    def is_wildcard(self) -> bool:
        return self.src.endswith("*")

    def __str__(self) -> str:
        return f"{self.src} -> {self.dst}"


@dataclass(frozen=True)
class System:
    """A co-simulation system: what to run, how, and what to record.

    Parameters
    ----------
    name
        Name of the system (used in messages and output files).
    components
        The FMU instances.
    connections
        Variable connections; strings ``"a.y -> b.u"`` are parsed.
    step
        Communication step size h [s], > 0.
    stop_time
        End time [s]; ``stop_time - start_time`` must be an integer multiple of
        ``step`` (relative tolerance 1e-9).
    start_time
        Start time t0 [s].
    algorithm
        ``"gauss-seidel"`` or ``"jacobi"`` (see :mod:`cosim.master`).
    order
        Gauss-Seidel stepping order (all component names, once each); None
        derives it from the connections (:func:`cosim.master.execution_order`).
    record
        fnmatch patterns on ``"component.variable"`` to record.
    output_interval
        Recording interval [s], a positive integer multiple of ``step``; None
        records every step.
    fmu_dir
        Directory where bare FMU names resolve; None: ``$COSIM_FMU_DIR`` or the
        current directory.
    source
        The file the system was loaded from (for messages; not compared).
    """

    name: str
    components: Sequence[Component]
    connections: Sequence[Connection]
    step: float
    stop_time: float
    start_time: float = 0.0
    algorithm: str = "gauss-seidel"
    order: Sequence[str] | None = None
    record: Sequence[str] = ("*",)
    output_interval: float | None = None
    fmu_dir: Path | None = None
    source: str | None = field(default=None, compare=False)

    def __post_init__(self):
        conns, problems = [], []
        for i, c in enumerate(self.connections):
            if isinstance(c, Connection):
                conns.append(c)
                continue
            try:
                conns.append(Connection.parse(c))
            except ValueError as exc:
                problems.append(f"{self.source or f'system {self.name!r}'}: connections[{i}] {exc}")
        if problems:
            raise SystemDescriptionError(problems)
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "connections", tuple(conns))
        object.__setattr__(self, "record", (self.record,) if isinstance(self.record, str) else tuple(self.record))
        if self.order is not None:
            object.__setattr__(self, "order", tuple(self.order))
        if self.fmu_dir is not None:
            object.__setattr__(self, "fmu_dir", Path(self.fmu_dir))

    # -- helpers used by the master and by messages

    @property
    def location(self) -> str:
        """Prefix of messages: the source file, or ``system 'name'``."""
        return self.source if self.source else f"system {self.name!r}"

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"{self.location}: no component {name!r}{_suggest(name, self.component_names)}")

    @property
    def component_names(self) -> list[str]:
        return [c.name for c in self.components]

    @property
    def n_steps(self) -> int:
        """Number of macro-steps from start to stop."""
        return int(round((self.stop_time - self.start_time) / self.step))

    @property
    def output_steps(self) -> int:
        """Steps per recorded row (1 if ``output_interval`` is None)."""
        if self.output_interval is None:
            return 1
        return max(1, int(round(self.output_interval / self.step)))

    def resolve_fmu(self, component: Component | str) -> Path:
        """Path of a component's FMU file (it may not exist)."""
        comp = self.component(component) if isinstance(component, str) else component
        if comp.is_bare:
            base = self.fmu_dir or (Path(os.environ["COSIM_FMU_DIR"]) if os.environ.get("COSIM_FMU_DIR")
                                    else Path.cwd())
            return Path(base) / f"{comp.fmu}.fmu"
        return Path(comp.fmu)

    def replace(self, **changes) -> "System":
        """A copy with some fields changed (:func:`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- TOML

_SYSTEM_KEYS = {"name", "step", "stop_time", "start_time", "algorithm", "order", "fmu_dir"}
_RECORDING_KEYS = {"interval", "variables"}
_COMPONENT_KEYS = {"fmu", "parameters"}
_TOP_KEYS = {"connections", "system", "recording", "components"}


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"pose": {"x": 1}}`` -> ``{"pose.x": 1}`` (TOML dotted keys back to names)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def load_system(path: Union[str, Path], overrides: Mapping[str, Any] | None = None, *,
                fmu_dir: Union[str, Path, None] = None) -> System:
    """Read a system from a TOML file.

    Parameters
    ----------
    path
        The TOML file (format in the module docstring).
    overrides
        ``{"controller.rho_o_0": 0.8, "system.step": "0.002"}``, applied with
        :func:`apply_overrides` before checking.
    fmu_dir
        Where bare FMU names resolve; overrides ``[system] fmu_dir``.

    Returns
    -------
    System
        Checked for everything that does not need the FMUs (types, keys,
        step, stop time, order, connection syntax).  :func:`validate` checks
        the rest.

    Raises
    ------
    SystemDescriptionError
        Listing every problem, each naming the file, the key and the problem.
    """
    path = Path(path)
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SystemDescriptionError([f"{where}: cannot read the file: {exc.strerror or exc}"]) from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SystemDescriptionError([f"{where}: TOML syntax error: {exc}"]) from None

    problems: list[str] = []
    base = path.parent

    for key in doc:
        if key not in _TOP_KEYS:
            hint = _suggest(key, _TOP_KEYS)
            if isinstance(doc[key], (list, str)) and not hint:
                hint = " (top-level keys must come before the first [table])"
            problems.append(f"{where}: unknown top-level key {key!r}{hint}")

    def table(key: str, required: bool) -> dict:
        t = doc.get(key)
        if t is None:
            if required:
                problems.append(f"{where}: missing table [{key}]")
            return {}
        if not isinstance(t, dict):
            problems.append(f"{where}: {key} must be a table [{key}], not {type(t).__name__}")
            return {}
        return t

    sys_t = table("system", True)
    rec_t = table("recording", False)
    comps_t = table("components", True)

    def unknown_keys(t: Mapping, allowed: set, label: str):
        for k in t:
            if k not in allowed:
                problems.append(f"{where}: {label} unknown key {k!r}{_suggest(k, allowed)}")

    unknown_keys(sys_t, _SYSTEM_KEYS, "[system]")
    unknown_keys(rec_t, _RECORDING_KEYS, "[recording]")

    def number(t: Mapping, key: str, label: str, required: bool, default=None):
        if key not in t:
            if required:
                problems.append(f"{where}: [{label}] missing key {key!r}")
            return default
        v = t[key]
        if not _is_number(v):
            shown = _toml_value(v) if _tomlable(v) else repr(v)
            problems.append(f"{where}: {label}.{key} = {shown} must be a number")
            return default
        return float(v)

    def string(t: Mapping, key: str, label: str, default=None):
        if key not in t:
            return default
        v = t[key]
        if not isinstance(v, str):
            problems.append(f"{where}: {label}.{key} must be a string, not {type(v).__name__}")
            return default
        return v

    def str_list(t: Mapping, key: str, label: str, default=None):
        if key not in t:
            return default
        v = t[key]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            problems.append(f"{where}: {label}.{key} must be a list of strings")
            return default
        return v

    name = string(sys_t, "name", "system", path.stem)
    step = number(sys_t, "step", "system", True, 1.0)
    stop = number(sys_t, "stop_time", "system", True, 1.0)
    start = number(sys_t, "start_time", "system", False, 0.0)
    algorithm = string(sys_t, "algorithm", "system", "gauss-seidel")
    order = str_list(sys_t, "order", "system", None)
    fmu_dir_t = string(sys_t, "fmu_dir", "system", None)
    interval = number(rec_t, "interval", "recording", False, None)
    variables = str_list(rec_t, "variables", "recording", ["*"])

    conns: list[Connection] = []
    raw_conns = doc.get("connections", [])
    if not isinstance(raw_conns, list):
        problems.append(f"{where}: connections must be a list of strings like \"a.y -> b.u\"")
        raw_conns = []
    for i, item in enumerate(raw_conns):
        try:
            conns.append(Connection.parse(item))
        except ValueError as exc:
            problems.append(f"{where}: connections[{i}] {exc}")

    components: list[Component] = []
    for cname, ct in comps_t.items():
        label = f"[components.{cname}]"
        if not _NAME_RE.match(cname):
            problems.append(f"{where}: {label} component names must be plain names without dots")
        if not isinstance(ct, dict):
            problems.append(f"{where}: {label} must be a table with key 'fmu'")
            continue
        unknown_keys(ct, _COMPONENT_KEYS, label)
        fmu = ct.get("fmu")
        if fmu is None:
            problems.append(f"{where}: {label} missing key 'fmu'")
            continue
        if not isinstance(fmu, str) or not fmu:
            problems.append(f"{where}: {label} fmu must be a non-empty string (a model name or a path)")
            continue
        params = ct.get("parameters", {})
        if not isinstance(params, dict):
            problems.append(f"{where}: {label} parameters must be a table [components.{cname}.parameters]")
            params = {}
        params = _flatten(params)
        for pname, pv in params.items():
            if not isinstance(pv, (bool, int, float, str)):
                problems.append(f"{where}: [components.{cname}.parameters] {pname} must be a number, "
                                f"boolean or string, not {type(pv).__name__}")
        fmu_value: Union[str, Path] = fmu if is_bare_fmu_name(fmu) else (base / fmu).resolve()
        components.append(Component(cname, fmu_value, params))

    if problems:
        raise SystemDescriptionError(problems)

    if fmu_dir is not None:
        fdir: Path | None = Path(fmu_dir)
    elif fmu_dir_t is not None:
        fdir = (base / fmu_dir_t).resolve()
    else:
        fdir = None
    system = System(name=name, components=components, connections=conns, step=step, stop_time=stop,
                    start_time=start, algorithm=algorithm, order=order, record=variables,
                    output_interval=interval, fmu_dir=fdir, source=where)
    if overrides:
        system = apply_overrides(system, overrides)
    problems = check_structure(system)
    if problems:
        raise SystemDescriptionError(problems)
    return system


def _tomlable(v: Any) -> bool:
    return isinstance(v, (bool, int, float, str)) or (isinstance(v, (list, tuple)) and all(map(_tomlable, v)))


def _toml_value(v: Any) -> str:
    """A TOML literal for a scalar or a list of scalars."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(ch in r for ch in ".en") else r + ".0"
    if isinstance(v, (str, Path)):
        return json.dumps(str(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY_RE.match(k) else json.dumps(k)


def dump_system(system: System) -> str:
    """The system as TOML text that :func:`load_system` reads back to an equal System.

    Non-bare FMU paths are written as given (absolute after :func:`load_system`).
    """
    lines = ["# written by cosim.system.dump_system", "connections = ["]
    lines += [f"    {_toml_value(str(c))}," for c in system.connections]
    lines += ["]", "", "[system]", f"name = {_toml_value(system.name)}",
              f"step = {_toml_value(float(system.step))}",
              f"stop_time = {_toml_value(float(system.stop_time))}",
              f"start_time = {_toml_value(float(system.start_time))}",
              f"algorithm = {_toml_value(system.algorithm)}"]
    if system.order is not None:
        lines.append(f"order = {_toml_value(list(system.order))}")
    if system.fmu_dir is not None:
        lines.append(f"fmu_dir = {_toml_value(str(system.fmu_dir))}")
    lines += ["", "[recording]"]
    if system.output_interval is not None:
        lines.append(f"interval = {_toml_value(float(system.output_interval))}")
    lines.append(f"variables = {_toml_value(list(system.record))}")
    for c in system.components:
        lines += ["", f"[components.{c.name}]", f"fmu = {_toml_value(str(c.fmu))}"]
        if c.parameters:
            lines += ["", f"[components.{c.name}.parameters]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in c.parameters.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- overrides


def parse_scalar(text: str) -> Any:
    """A value from the command line, parsed as a TOML value (``"0.8"`` -> 0.8,
    ``"true"`` -> True, ``"[1, 2]"`` -> [1, 2]); text that is no TOML value stays
    a string (``"jacobi"``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


_SYSTEM_FIELDS = {"name": "name", "step": "step", "stop_time": "stop_time", "start_time": "start_time",
                  "algorithm": "algorithm", "order": "order", "fmu_dir": "fmu_dir",
                  "record": "record", "output_interval": "output_interval"}
_RECORDING_FIELDS = {"interval": "output_interval", "variables": "record"}


def apply_overrides(system: System, overrides: Mapping[str, Any]) -> System:
    """A new System with values overridden, e.g. from ``--set key=value``.

    Parameters
    ----------
    system
        The system to start from (unchanged).
    overrides
        Keys ``"system.<field>"`` (``step``, ``stop_time``, ``start_time``,
        ``algorithm``, ``order``, ``name``, ``fmu_dir``), ``"recording.interval"``,
        ``"recording.variables"`` or ``"<component>.<parameter>"``.  String values
        are parsed with :func:`parse_scalar`.

    Raises
    ------
    SystemDescriptionError
        For keys that name no system field and no component.
    """
    problems: list[str] = []
    fields: dict[str, Any] = {}
    params: dict[str, dict[str, Any]] = {}
    names = system.component_names
    for key, value in overrides.items():
        if isinstance(value, str):
            value = parse_scalar(value)
        head, _, rest = key.partition(".")
        if not rest:
            problems.append(f"override {key!r}: must look like 'component.parameter' or 'system.step'")
        elif head == "system" and "system" not in names:
            if rest not in _SYSTEM_FIELDS:
                problems.append(f"override {key!r}: [system] has no key {rest!r}{_suggest(rest, _SYSTEM_FIELDS)}")
            else:
                fields[_SYSTEM_FIELDS[rest]] = value
        elif head == "recording" and "recording" not in names:
            if rest not in _RECORDING_FIELDS:
                problems.append(f"override {key!r}: [recording] has no key {rest!r}"
                                f"{_suggest(rest, _RECORDING_FIELDS)}")
            else:
                fields[_RECORDING_FIELDS[rest]] = value
        elif head in names:
            params.setdefault(head, {})[rest] = value
        else:
            problems.append(f"override {key!r}: no component {head!r}"
                            f"{_suggest(head, names + ['system', 'recording'])}")
    for k, example in (("order", "system.order=controller,plant"), ("record", "recording.variables=plant.pose.*")):
        if k in fields:
            v = fields[k]
            if isinstance(v, str):
                v = [x.strip() for x in v.split(",") if x.strip()]
            if not (isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v)):
                key = "system.order" if k == "order" else "recording.variables"
                problems.append(f"override {key!r}: {fields[k]!r} must be a list of names, comma-separated on "
                                f"the command line, e.g. --set {example}")
            else:
                fields[k] = list(v)
    for k in ("name", "algorithm"):
        if k in fields and not isinstance(fields[k], str):
            problems.append(f"override 'system.{k}': {fields[k]!r} must be a string")
    if problems:
        raise SystemDescriptionError(problems)
    for k in ("step", "stop_time", "start_time", "output_interval"):
        if k in fields and _is_number(fields[k]):
            fields[k] = float(fields[k])
    if "fmu_dir" in fields and fields["fmu_dir"] is not None:
        fields["fmu_dir"] = Path(str(fields["fmu_dir"]))
    if params:
        fields["components"] = [dataclasses.replace(c, parameters={**c.parameters, **params[c.name]})
                                if c.name in params else c for c in system.components]
    return dataclasses.replace(system, **fields)


# --------------------------------------------------------------------------- checks


def _fmt(x: float) -> str:
    return f"{x:.12g}"


def check_structure(system: System) -> list[str]:
    """Problems that need no FMU: names, step, stop time, interval, algorithm, order.

    Returns
    -------
    list of str
        One message per problem, each starting with ``system.location``.
    """
    loc = system.location
    out: list[str] = []
    names = [c.name for c in system.components]
    if not names:
        out.append(f"{loc}: the system has no components")
    seen: set[str] = set()
    for c in system.components:
        if not isinstance(c.name, str) or not _NAME_RE.match(c.name):
            out.append(f"{loc}: [components.{c.name}] component names must be plain names without dots")
        if c.name in seen:
            out.append(f"{loc}: [components.{c.name}] defined twice")
        seen.add(c.name)
    step, start, stop = system.step, system.start_time, system.stop_time
    ok_times = True
    for key, v in (("step", step), ("start_time", start), ("stop_time", stop)):
        if not _is_number(v) or not math.isfinite(v):
            out.append(f"{loc}: system.{key} = {v!r} must be a finite number")
            ok_times = False
    if ok_times:
        if step <= 0:
            out.append(f"{loc}: system.step = {_fmt(step)} must be > 0")
        elif stop <= start:
            out.append(f"{loc}: system.stop_time = {_fmt(stop)} must be > start_time = {_fmt(start)}")
        else:
            n = (stop - start) / step
            k = round(n)
            if abs(k * step - (stop - start)) > MULTIPLE_RTOL * (stop - start) or k < 1:
                lo, hi = math.floor(n), math.ceil(n)
                cands = [start + j * step for j in (lo, hi) if j >= 1]
                out.append(f"{loc}: system.stop_time = {_fmt(stop)} is not start_time + an integer multiple of "
                           f"step = {_fmt(step)} ({n:.6f} steps); nearest valid stop times: "
                           + " and ".join(_fmt(c) for c in cands))
            iv = system.output_interval
            if iv is not None:
                if not _is_number(iv) or not math.isfinite(iv) or iv <= 0:
                    out.append(f"{loc}: recording.interval = {iv!r} must be a number > 0")
                else:
                    m = iv / step
                    mk = round(m)
                    if mk < 1 or abs(mk * step - iv) > MULTIPLE_RTOL * iv:
                        lo, hi = max(1, math.floor(m)), max(1, math.ceil(m))
                        cands = sorted({lo * step, hi * step})
                        out.append(f"{loc}: recording.interval = {_fmt(iv)} is not a positive integer multiple of "
                                   f"step = {_fmt(step)}; nearest valid intervals: "
                                   + " and ".join(_fmt(c) for c in cands))
    if system.algorithm not in ALGORITHMS:
        out.append(f"{loc}: system.algorithm = {system.algorithm!r} is unknown; use one of "
                   + ", ".join(repr(a) for a in ALGORITHMS) + _suggest(str(system.algorithm), ALGORITHMS))
    if system.order is not None:
        order = list(system.order)
        for o in order:
            if o not in names:
                out.append(f"{loc}: system.order names unknown component {o!r}{_suggest(str(o), names)}")
        dup = sorted({o for o in order if order.count(o) > 1})
        if dup:
            out.append(f"{loc}: system.order lists " + ", ".join(repr(d) for d in dup) + " more than once")
        missing = [n for n in names if n not in order]
        if missing:
            out.append(f"{loc}: system.order misses component" + ("s " if len(missing) > 1 else " ")
                       + ", ".join(repr(m) for m in missing) + " (list every component once)")
    for i, c in enumerate(system.connections):
        p = c.syntax_problem()
        if p:
            out.append(f"{loc}: connections[{i}] {str(c)!r}: {p}")
    if not isinstance(system.record, tuple) or not all(isinstance(r, str) for r in system.record):
        out.append(f"{loc}: recording.variables must be a list of strings")
    return out


# --------------------------------------------------------------------------- model descriptions

_MD_CACHE: dict[tuple[str, int, int], Any] = {}


def model_description(path: Union[str, Path]):
    """:func:`fmpy.read_model_description` of an FMU, cached by path, mtime and size."""
    from fmpy import read_model_description

    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_mtime_ns, st.st_size)
    md = _MD_CACHE.get(key)
    if md is None:
        md = read_model_description(str(p))
        _MD_CACHE[key] = md
    return md


@dataclass(frozen=True)
class ResolvedConnection:
    """One scalar connection after wildcard expansion, with its model variables."""

    index: int            # index in System.connections
    text: str             # the connection as written
    src: str              # source component
    src_var: Any          # fmpy ScalarVariable (causality output)
    dst: str              # destination component
    dst_var: Any          # fmpy ScalarVariable (causality input)

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var.name} -> {self.dst}.{self.dst_var.name}"


@dataclass
class Resolution:
    """A system checked against its FMUs' model descriptions.

    Attributes
    ----------
    errors
        Problems that prevent running.
    warnings
        Unconnected inputs that keep their start value, wildcard parts that
        connect nothing, etc.
    """

    system: System
    fmus: dict[str, Path] = field(default_factory=dict)
    descriptions: dict[str, Any] = field(default_factory=dict)
    variables: dict[str, dict[str, Any]] = field(default_factory=dict)
    connections: list[ResolvedConnection] = field(default_factory=list)
    record: list[tuple[str, Any]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    unconnected: list[str] = field(default_factory=list)
    #: Each component's OSP model description (its typed ports), or None.
    ports: dict[str, Any] = field(default_factory=dict)
    #: Why a component's OSP model description could not be read.
    port_problems: dict[str, str] = field(default_factory=dict)

    def feedthrough(self, comp: str) -> dict[str, frozenset[str]]:
        """For each output of ``comp``, the names of the inputs it depends on.

        From ``ModelStructure/Outputs``: an absent ``dependencies`` attribute
        (fmpy: None) means "depends on all inputs"; an empty one means none.
        """
        md = self.descriptions[comp]
        inputs = frozenset(v.name for v in md.modelVariables if v.causality == "input")
        out: dict[str, frozenset[str]] = {}
        for o in md.outputs:
            if o.dependencies is None:
                out[o.variable.name] = inputs
            else:
                out[o.variable.name] = frozenset(d.name for d in o.dependencies if d.name in inputs)
        return out


_TYPES_SUPPORTED = ("Real", "Integer", "Boolean", "Enumeration")


def _bound(var, key: str):
    """A declared ``min``/``max`` of a variable (or of its declared type) as a number, or None."""
    raw = getattr(var, key, None)
    if raw is None and getattr(var, "declaredType", None) is not None:
        raw = getattr(var.declaredType, key, None)
    if raw is None:
        return None
    try:
        return int(raw) if var.type in ("Integer", "Enumeration") else float(raw)
    except (TypeError, ValueError):
        return None


def _check_parameter(value: Any, var) -> str:
    """What is wrong with setting ``var`` to ``value`` (text after the variable's name), or ``""``.

    Checks the FMI type (Integer and Enumeration: an integer within the 32-bit
    ``fmi2Integer``; Boolean: true or false; Real: a finite number) and the
    variable's declared ``min`` and ``max`` (or its declared type's).
    """
    t = var.type
    shown = _toml_value(value) if _tomlable(value) else repr(value)
    if t == "Real" and not _is_number(value):
        return f"is Real; expected a number, not {shown}"
    if t in ("Integer", "Enumeration") and not (isinstance(value, int) and not isinstance(value, bool)):
        return f"is {t}; expected an integer, not {shown}"
    if t == "Boolean" and not isinstance(value, bool):
        return f"is Boolean; expected true or false, not {shown}"
    if t == "String" and not isinstance(value, str):
        return f"is String; expected a string, not {value!r}"
    if t == "Real" and not math.isfinite(float(value)):
        return f"is Real; expected a finite number, not {value!r}"
    if t in ("Integer", "Enumeration") and not INT32_MIN <= value <= INT32_MAX:
        return (f"= {value} is outside the FMI {t} range [{INT32_MIN}, {INT32_MAX}] (32 bits; it would be "
                f"wrapped to {(value - INT32_MIN) % 2 ** 32 + INT32_MIN}); use a value in that range")
    if t in ("Real", "Integer", "Enumeration"):
        lo, hi = _bound(var, "min"), _bound(var, "max")
        if lo is not None and value < lo:
            return f"= {shown} is below its declared min = {_toml_value(lo)}; use a value >= {_toml_value(lo)}"
        if hi is not None and value > hi:
            return f"= {shown} is above its declared max = {_toml_value(hi)}; use a value <= {_toml_value(hi)}"
    return ""


def resolve(system: System) -> Resolution:
    """Check a system against its FMUs and resolve every name.

    Reads each model description once (cached), expands wildcard connections,
    and collects every problem with its location: unknown components or
    variables (with close matches), causality and type mismatches, inputs
    driven twice, unconnected inputs without a start value, parameters that do
    not exist or are not parameters, recording patterns that match nothing,
    plus the checks of :func:`check_structure`.
    """
    res = Resolution(system)
    loc = system.location
    err, warn = res.errors, res.warnings
    err.extend(check_structure(system))
    names = system.component_names

    # model descriptions
    for c in system.components:
        p = system.resolve_fmu(c)
        label = f"[components.{c.name}]"
        if c.is_bare and not p.exists():
            err.append(f"{loc}: {label} fmu = {str(c.fmu)!r}: no file {p} (bare names resolve in the FMU "
                       f"directory; set system.fmu_dir or COSIM_FMU_DIR, or give a path)")
            continue
        if not p.is_file():
            err.append(f"{loc}: {label} fmu = {str(c.fmu)!r}: no such file {p}")
            continue
        try:
            md = model_description(p)
        except Exception as exc:  # fmpy raises plain Exceptions for invalid descriptions
            err.append(f"{loc}: {label} fmu = {str(c.fmu)!r}: cannot read the model description: {exc}")
            continue
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            err.append(f"{loc}: {label} {p.name} is not an FMI 2.0 co-simulation FMU "
                       f"(fmiVersion {md.fmiVersion}, co-simulation: {md.coSimulation is not None})")
            continue
        res.fmus[c.name] = p
        res.descriptions[c.name] = md
        res.variables[c.name] = {v.name: v for v in md.modelVariables}
        also = [Path(system.source).parent] if system.source else []
        side = ospis.find(p, [md.modelName, md.coSimulation.modelIdentifier], also)
        res.ports[c.name] = None
        if side is not None:
            try:
                res.ports[c.name] = ospis.read(side)
            except ospis.OspError as exc:
                res.port_problems[c.name] = str(exc)
                warn.append(f"{loc}: {label} its ports cannot be used: {exc}")

    # parameters
    for c in system.components:
        vars_ = res.variables.get(c.name)
        if vars_ is None:
            continue
        label = f"[components.{c.name}.parameters]"
        for pname, value in c.parameters.items():
            v = vars_.get(pname)
            if v is None:
                params = [n for n, x in vars_.items() if x.causality == "parameter"]
                err.append(f"{loc}: {label} {pname}: {c.name} ({res.fmus[c.name].name}) has no variable "
                           f"{pname!r}{_suggest(pname, params or vars_)}")
                continue
            if v.causality != "parameter":
                err.append(f"{loc}: {label} {pname}: '{c.name}.{pname}' has causality {v.causality}, "
                           f"not parameter; only parameters can be set")
                continue
            if v.variability == "constant":
                err.append(f"{loc}: {label} {pname}: '{c.name}.{pname}' is a constant and cannot be set")
                continue
            p = _check_parameter(value, v)
            if p:
                err.append(f"{loc}: {label} {pname}: '{c.name}.{pname}' {p}")

    # connections
    def lookup(i: int, text: str, side: str, full: str):
        comp, var = split_name(full)
        if comp not in names:
            err.append(f"{loc}: connections[{i}] {text!r}: unknown component {comp!r}{_suggest(comp, names)}")
            return None
        vars_ = res.variables.get(comp)
        if vars_ is None:
            return None  # its FMU already failed
        v = vars_.get(var)
        if v is None:
            want = "output" if side == "source" else "input"
            cands = [n for n, x in vars_.items() if x.causality == want]
            omd = res.ports.get(comp)
            if omd is not None:
                hint = _suggest(var, cands + omd.names) or f" (its ports: {', '.join(omd.names)})"
                err.append(f"{loc}: connections[{i}] {text!r}: {side} component {comp!r} has no variable or port "
                           f"{var!r}{hint}")
            else:
                why = res.port_problems.get(comp) or (
                    f"no {ospis.sidecar_name(res.descriptions[comp].modelName)} beside {res.fmus[comp]}")
                err.append(f"{loc}: connections[{i}] {text!r}: {side} component {comp!r} has no variable {var!r}"
                           f"{_suggest(var, cands or vars_)} (and no ports: {why})")
            return None
        return comp, v

    def port(comp: str, name: str):
        """The group ``name`` of ``comp`` if it is a port and not a variable, else None."""
        omd = res.ports.get(comp)
        if omd is None or name in res.variables.get(comp, {}):
            return None
        return omd.group(name)

    expanded: list[ResolvedConnection] = []
    for i, conn in enumerate(system.connections):
        text = str(conn)
        if conn.syntax_problem():
            continue  # reported by check_structure
        if not conn.is_wildcard:
            sc, sn = split_name(conn.src)
            dc, dn = split_name(conn.dst)
            sg, dg = port(sc, sn), port(dc, dn)
            if sg is not None or dg is not None:
                expanded += _expand_port(res, i, text, (sc, sn, sg), (dc, dn, dg), err)
                continue
        if conn.is_wildcard:
            sc, sp = split_name(conn.src)
            dc, dp = split_name(conn.dst)
            bad = False
            for comp in (sc, dc):
                if comp not in names:
                    err.append(f"{loc}: connections[{i}] {text!r}: unknown component {comp!r}"
                               f"{_suggest(comp, names)}")
                    bad = True
            if bad or sc not in res.variables or dc not in res.variables:
                continue
            sprefix, dprefix = sp[:-1], dp[:-1]
            n_pairs = 0
            skipped = []
            for v in res.descriptions[sc].modelVariables:
                if v.causality != "output" or not v.name.startswith(sprefix):
                    continue
                target = dprefix + v.name[len(sprefix):]
                dv = res.variables[dc].get(target)
                if dv is None:
                    skipped.append(f"{sc}.{v.name}")
                    continue
                expanded.append(ResolvedConnection(i, text, sc, v, dc, dv))
                n_pairs += 1
            if n_pairs == 0:
                outs = [v.name for v in res.descriptions[sc].modelVariables if v.causality == "output"]
                err.append(f"{loc}: connections[{i}] {text!r}: connects nothing (no output of {sc!r} named "
                           f"{sp!r} has a namesake {dp!r} in {dc!r}){_suggest(sprefix, outs)}")
            elif skipped:
                warn.append(f"{loc}: connections[{i}] {text!r}: no destination for " + ", ".join(skipped))
            continue
        a = lookup(i, text, "source", conn.src)
        b = lookup(i, text, "destination", conn.dst)
        if a and b:
            expanded.append(ResolvedConnection(i, text, a[0], a[1], b[0], b[1]))

    driven: dict[tuple[str, str], ResolvedConnection] = {}
    for rc in expanded:
        where = f"{loc}: connections[{rc.index}] {rc.text!r}"
        pair = "" if rc.text == str(rc) else f" ({rc})"
        ok = True
        if rc.src_var.causality != "output":
            err.append(f"{where}{pair}: source '{rc.src}.{rc.src_var.name}' is {_a(rc.src_var.causality)}; "
                       f"a connection must start at an output")
            ok = False
        if rc.dst_var.causality != "input":
            err.append(f"{where}{pair}: destination '{rc.dst}.{rc.dst_var.name}' is {_a(rc.dst_var.causality)}; "
                       f"a connection must end at an input")
            ok = False
        if rc.src_var.type != rc.dst_var.type:
            err.append(f"{where}{pair}: type mismatch: '{rc.src}.{rc.src_var.name}' is {rc.src_var.type}, "
                       f"'{rc.dst}.{rc.dst_var.name}' is {rc.dst_var.type}")
            ok = False
        elif rc.src_var.type not in _TYPES_SUPPORTED:
            err.append(f"{where}{pair}: {rc.src_var.type} connections are not supported")
            ok = False
        key = (rc.dst, rc.dst_var.name)
        if key in driven and rc.dst_var.causality == "input":
            first = driven[key]
            err.append(f"{where}: input '{rc.dst}.{rc.dst_var.name}' is driven twice: by connections"
                       f"[{first.index}] {first.text!r} and connections[{rc.index}] {rc.text!r}")
            ok = False
        if ok:
            driven[key] = rc
            res.connections.append(rc)
        elif key not in driven:
            driven[key] = rc

    # unconnected inputs
    for c in system.components:
        md = res.descriptions.get(c.name)
        if md is None:
            continue
        for v in md.modelVariables:
            if v.causality != "input" or (c.name, v.name) in driven:
                continue
            if v.start is None:
                err.append(f"{loc}: [components.{c.name}] input '{c.name}.{v.name}' is not connected and has "
                           f"no start value")
            else:
                res.unconnected.append(f"{loc}: [components.{c.name}] input '{c.name}.{v.name}' is not connected; "
                                       f"it keeps its start value {v.start}")
    warn.extend(res.unconnected)

    # recording
    seen: set[tuple[str, str]] = set()
    all_full = [f"{c}.{n}" for c in names if c in res.variables for n in res.variables[c]]
    for j, pattern in enumerate(system.record):
        if not isinstance(pattern, str):
            continue
        is_glob = any(ch in _GLOB_CHARS for ch in pattern)
        matched = 0
        for c in names:
            vars_ = res.variables.get(c)
            if vars_ is None:
                continue
            for vname, v in vars_.items():
                full = f"{c}.{vname}"
                if not fnmatch.fnmatchcase(full, pattern):
                    continue
                if is_glob and v.causality not in ("output", "local", "input"):
                    continue
                if v.type not in _TYPES_SUPPORTED:
                    if not is_glob:
                        err.append(f"{loc}: recording.variables[{j}] {pattern!r}: {v.type} variables cannot "
                                   f"be recorded")
                    continue
                matched += 1
                if (c, vname) not in seen:
                    seen.add((c, vname))
                    res.record.append((c, v))
        if matched == 0 and len(res.variables) == len([c for c in names]):
            comp = split_name(pattern)[0]
            hint = ""
            if not any(ch in _GLOB_CHARS for ch in comp) and comp not in names:
                hint = f"; unknown component {comp!r}{_suggest(comp, names)}"
            else:
                hint = _suggest(pattern, all_full)
            err.append(f"{loc}: recording.variables[{j}] {pattern!r} matches no variable{hint}")
    return res


def check_port_connection(res: Resolution, src: str, src_group, dst: str, dst_group) -> list[str]:
    """Every reason why ports ``src.src_group -> dst.dst_group`` cannot be connected.

    Checks each group against its FMU (members exist, their units are the
    FMU's, one causality), the direction (outputs to inputs) and, member by
    member, group type, number of members, unit and axis
    (:func:`cosim.engine.ospis.compare`).  The export uses it too: it writes a
    group connection only where this returns nothing.

    Returns
    -------
    list of str
        Messages without location; empty if the connection is sound.
    """
    out: list[str] = []
    vs, vd = res.variables[src], res.variables[dst]
    for comp, g, vars_ in ((src, src_group, vs), (dst, dst_group, vd)):
        out += ospis.check_against(g, vars_, f"{comp}.{g.name}")
    if out:
        return out
    for comp, g, vars_, want in ((src, src_group, vs, "output"), (dst, dst_group, vd, "input")):
        bad = [m.ref for m in g.flat() if vars_[m.ref].causality != want]
        if bad:
            out.append(f"port '{comp}.{g.name}' has {vars_[bad[0]].causality}s ({', '.join(bad)}); "
                       f"a connection goes from an output port to an input port")
    ea, eb = ospis.effective(src_group, vs), ospis.effective(dst_group, vd)

    def units(comp: str, g) -> dict:
        md, omd = res.descriptions[comp], res.ports.get(comp)
        defined = omd.units if omd is not None else {}
        return {v.unit: defined.get(v.unit) or ospis.unit_signature(md.unitDefinitions, v.unit)
                for x in g.walk() for v in x.variables if v.unit}

    out += [f"port mismatch: {m}; {_PORT_FIX}" for m in ospis.compare(ea, eb, src, dst, units(src, ea), units(dst, eb))]
    return out


_PORT_FIX = ("connect ports whose members agree in type, unit and axis, or connect the variables one by one")


def _expand_port(res: Resolution, i: int, text: str, src: tuple, dst: tuple, err: list[str]) -> list:
    """Check a port connection member by member and expand it by position.

    ``src`` and ``dst`` are ``(component, name, group or None)``; a None group
    means that side names no port.  Problems go to ``err``; the scalar
    connections are returned only if there are none.
    """
    loc = res.system.location
    where = f"{loc}: connections[{i}] {text!r}"
    (sc, sn, sg), (dc, dn, dg) = src, dst
    n0 = len(err)
    for side, comp, name, g in (("source", sc, sn, sg), ("destination", dc, dn, dg)):
        if g is not None:
            continue
        if comp not in res.system.component_names:
            err.append(f"{where}: unknown component {comp!r}{_suggest(comp, res.system.component_names)}")
        elif comp not in res.variables:
            pass  # its FMU already failed
        elif name in res.variables[comp]:
            err.append(f"{where}: connects a port to the variable '{comp}.{name}'; connect a port to a port "
                       f"(names: {', '.join(res.ports[comp].names) if res.ports.get(comp) else 'none'}) "
                       f"or a variable to a variable")
        else:
            omd = res.ports.get(comp)
            names = omd.names if omd is not None else []
            why = "" if omd is not None else " (it has no OSP model description)"
            err.append(f"{where}: {side} component {comp!r} has no port or variable {name!r}"
                       f"{_suggest(name, names + list(res.variables[comp]))}{why}")
    if len(err) > n0:
        return []
    err.extend(f"{where}: {p}" for p in check_port_connection(res, sc, sg, dc, dg))
    if len(err) > n0:
        return []
    vs, vd = res.variables[sc], res.variables[dc]
    return [ResolvedConnection(i, text, sc, vs[a], dc, vd[b]) for a, b in ospis.member_pairs(sg, dg)]


def _a(causality: str) -> str:
    return ("an " if causality[:1] in "aeiou" else "a ") + causality


def validate(system: System) -> list[str]:
    """Every problem that prevents running ``system``, each with its location.

    An empty list means :func:`cosim.master.run` will not reject the system.
    """
    return resolve(system).errors


def unconnected_inputs(system: System) -> list[str]:
    """Warnings for inputs that no connection drives; they keep their start value.

    Inputs without a start value are errors of :func:`validate` instead.
    """
    return resolve(system).unconnected
