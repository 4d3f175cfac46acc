"""Verification of the co-simulation against the continuous-time reference.

``python -m cosim verify [SCENARIO] [--stop-time T] [--out DIR] [--quick]``
runs three studies and writes CSV and Markdown tables and figures to ``DIR``
(default ``artifacts/verification``).  The oracle is :mod:`cosim.reference`,
a separate numpy/scipy writing of the closed loop (DOP853, rtol = atol =
1e-10) that evaluates the controller continuously.

1. Convergence.  For each communication step h in :data:`STEPS` and each
   master algorithm, the co-simulation (plant substep ``h_int = min(h,
   1 ms)``) is compared with the reference on a 10 ms grid over [0, T]::

       E_max(h) = max_k |p_h(t_k) - p(t_k)|,   E_rms(h) = sqrt(mean_k |p_h(t_k) - p(t_k)|^2)
       E_ed(h)  = max_k |e_d,h(t_k) - e_d(t_k)|    (and likewise e_o, e_t)

   and the observed order from successive step sizes is
   ``p = ln(E(h_1) / E(h_2)) / ln(h_1 / h_2)``.  The co-simulation samples
   the controller and holds the waves, the current and the desired position
   over each step (zero-order hold), so ``E = O(h)`` is expected; the plant's
   RK4 substeps add ``O(h_int^4)``.  Which one dominates is measured twice:
   at fixed h = 1 ms with ``h_int`` in h, h/4, h/16 (the RK4 part is the
   distance to the h/16 run), and with ``h_int`` fixed at the smallest h
   while h varies.  A run that leaves a funnel (the controller saturates and
   counts ``funnel.violations``) is flagged and kept out of every order.

2. Step limit.  For each built-in scenario and algorithm, the largest h on
   a 0.25 ms grid at which prescribed performance holds over the whole run:
   every |xi| < 1 at every communication point (the controller's
   ``xi_peak.*`` and ``funnel.violations`` at the end, no violation).  The
   probes run with ``controller.strict = true``, so a failing run stops at
   the first exit (CosimError, handled).  Search: start at 1 ms, double
   while it holds, halve while it fails, then bisect on the grid; this
   assumes pass/fail is monotone in h (the table says if the probes
   contradict it).  The margin ``1 - max_i peak |xi_i|`` is reported over the
   whole run and over its second half ("steady state", from the ``xi.*``
   outputs recorded at every communication point).

3. Paper figures.  e_d, e_o and e_t of the 1 ms co-simulations with the
   reference overlaid (:func:`cosim.plots.errors_figure`) and their
   difference on a log scale.

Timing of the outputs.  The controller's ``err.*`` outputs recorded at t_k
were computed inside ``doStep(t_{k-1}, h)`` from the state at t_{k-1}: they
lag the recorded time by one step (an O(h) offset that is bookkeeping, not
simulation error).  The studies therefore compute e_d, e_o, e_t from the
recorded pose and desired position at t_k, eqs. (11)-(14).

The runs are independent, so they go to :data:`WORKERS` worker processes
(spawn context); each worker extracts the FMUs once.  The default study
(T = 200 s, the paper's full horizon) took 5 min 36 s on the project's
2-core machine when it was nearly idle, and 9 min 23 s while other processes
kept its load average at 3 to 4; ``--quick`` takes about 15 s
(docs/verification.md).
"""

from __future__ import annotations

import csv
import heapq
import itertools
import json
import logging
import math
import multiprocessing
import os
import platform
import re
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from . import scenarios

__all__ = [
    "STEPS", "QUICK_STEPS", "ALGORITHMS", "LIMIT_SCENARIOS", "GRID", "H_INT_MAX", "WORKERS",
    "StudyConfig", "RunSpec", "RunOutcome", "ReferenceData", "StepLimitSearch", "StudyResult",
    "scenario_file", "execute", "reference_data", "compare_to_reference", "observed_order",
    "pairwise_orders", "run_study", "main",
]

log = logging.getLogger(__name__)

#: Communication steps of the convergence study, s (the issue's set).
STEPS = (0.125e-3, 0.25e-3, 0.5e-3, 1e-3, 2e-3)
#: Steps of ``--quick``, s.
QUICK_STEPS = (0.5e-3, 1e-3, 2e-3)
#: Master algorithms, see :mod:`cosim.master`.
ALGORITHMS = ("gauss-seidel", "jacobi")
#: Scenarios of the step-limit study (built-in names).
LIMIT_SCENARIOS = ("paper", "remus100")
#: Resolution of the step-limit search, s.
GRID = 0.25e-3
#: Largest plant RK4 substep: h_int = min(h, H_INT_MAX), s (the scenarios' 1 ms).
H_INT_MAX = 1e-3
#: Recording interval of the convergence runs, s; every step in STEPS divides it.
RECORD_INTERVAL = 0.01
#: Worker processes (the machine has 2 cores).
WORKERS = 2
#: What findings.md section 2 reports for the prototype: (holds at, fails at), s.
FINDINGS_LIMITS = {"gauss-seidel": (4e-3, 5e-3), "jacobi": (1e-3, 2e-3)}
#: Horizon [s] of the prototype runs of findings.md section 2 (the paper's 200 s);
#: step limits over shorter runs are not compared with it.
FINDINGS_HORIZON = 200.0
#: Below this [m], a position difference is at the rounding level of
#: positions of about 100 m accumulated over 10^5 steps (our choice).
ROUNDING_LEVEL = 1e-10
#: Relative slack when checking that a time is an integer multiple of a step.
_RTOL = 1e-9
_CHANNELS = ("d", "o", "t", "u", "q", "r")
_ROLES = {"AuvPlant": "plant", "PpcController": "controller", "OceanDisturbance": "disturbance",
          "ReferenceTrajectory": "reference"}


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class StudyConfig:
    """What :func:`run_study` runs.

    Parameters
    ----------
    scenario
        Built-in name or TOML path of the convergence and figure studies.
    stop_time
        Horizon T [s] of every run; None: each scenario's own stop time
        (200 s for both built-ins).  Rounded up to a multiple of
        :data:`RECORD_INTERVAL` for the convergence runs.
    steps
        Communication steps of the convergence study [s].
    algorithms
        Master algorithms studied.
    substep_h
        Fixed h [s] of the h_int study.
    substep_divisors
        ``h_int = substep_h / d`` for each d (the first must be 1).
    fixed_h_int
        h_int [s] of the "h varies" series; None: ``min(steps)``.
    limit_scenarios
        Scenarios of the step-limit study.
    limit_start, limit_max
        First and largest probe of the step-limit search, in grid units.
    margin_probes
        Extra probes (grid units) for the margin-vs-h table, below the
        search's start (none by default: the margin is flat in h, and a
        0.5 ms probe costs about a minute per scenario and algorithm).
    figure_step
        h [s] of the paper figures (must be in ``steps``).
    reference_for_limits
        Also integrate the reference of each step-limit scenario (its peak
        |xi| is the h -> 0 margin of the figure).
    workers
        Worker processes.
    quick
        A reduced study (label only; see :meth:`quick_config`).
    """

    scenario: str = "paper"
    stop_time: float | None = None
    steps: tuple[float, ...] = STEPS
    algorithms: tuple[str, ...] = ALGORITHMS
    substep_h: float = 1e-3
    substep_divisors: tuple[int, ...] = (1, 4, 16)
    fixed_h_int: float | None = None
    limit_scenarios: tuple[str, ...] = LIMIT_SCENARIOS
    limit_start: int = 4
    limit_max: int = 64
    margin_probes: tuple[int, ...] = ()
    figure_step: float = 1e-3
    reference_for_limits: bool = True
    workers: int = WORKERS
    quick: bool = False

    @classmethod
    def quick_config(cls, scenario: str = "paper", stop_time: float | None = None) -> "StudyConfig":
        """A reduced study for smoke tests: T = 5 s, h in 0.5, 1, 2 ms, one
        step-limit scenario, probes up to 8 ms."""
        return cls(scenario=scenario, stop_time=5.0 if stop_time is None else stop_time,
                   steps=QUICK_STEPS, substep_divisors=(1, 4), limit_scenarios=(scenario,),
                   limit_max=32, margin_probes=(), reference_for_limits=False, quick=True)

    def problems(self) -> list[str]:
        """What is wrong with the configuration (empty if nothing)."""
        out = []
        if self.stop_time is not None and not (self.stop_time > 0 and math.isfinite(self.stop_time)):
            out.append(f"verify: stop_time = {self.stop_time!r} must be a finite time > 0 s")
        for h in self.steps:
            m = RECORD_INTERVAL / h
            if not h > 0 or abs(m - round(m)) > 1e-6:
                out.append(f"verify: step {h!r} s must divide the recording interval {RECORD_INTERVAL} s")
        if self.figure_step not in self.steps:
            out.append(f"verify: figure_step = {self.figure_step} s must be one of steps = {self.steps}")
        if self.substep_h not in self.steps:
            out.append(f"verify: substep_h = {self.substep_h} s must be one of steps = {self.steps}")
        if not self.substep_divisors or self.substep_divisors[0] != 1:
            out.append("verify: substep_divisors must start with 1 (h_int = h)")
        if self.fixed_h_int is not None and self.fixed_h_int > min(self.steps) * (1 + _RTOL):
            out.append(f"verify: fixed_h_int = {self.fixed_h_int} s must not exceed the smallest step "
                       f"{min(self.steps)} s")
        for a in self.algorithms:
            if a not in ALGORITHMS:
                out.append(f"verify: unknown algorithm {a!r}; use one of {ALGORITHMS}")
        if not 1 <= self.limit_start <= self.limit_max:
            out.append(f"verify: need 1 <= limit_start = {self.limit_start} <= limit_max = {self.limit_max}")
        if self.workers < 1:
            out.append(f"verify: workers = {self.workers} must be >= 1")
        return out

    @property
    def h_int_fixed(self) -> float:
        return self.fixed_h_int if self.fixed_h_int is not None else min(self.steps)


def scenario_file(name: str) -> Path:
    """A built-in scenario name (``"paper"``) or a path to a TOML file.

    Raises
    ------
    FileNotFoundError
        Naming the built-in scenarios.
    """
    try:
        return scenarios.scenario_path(name)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"verify: {exc}") from None


def scenario_label(name: str) -> str:
    """Short name of a scenario: the built-in name or the file's stem."""
    return Path(name).stem


def _roles(system) -> dict[str, str]:
    """``{"plant": component name, "controller": ..., ...}`` found by FMU model name."""
    out = {}
    for c in system.components:
        role = _ROLES.get(Path(str(c.fmu)).stem)
        if role:
            out[role] = c.name
    missing = [r for r in _ROLES.values() if r not in out]
    if missing:
        raise ValueError(f"verify: {system.location}: no component for {', '.join(missing)} "
                         f"(expected FMUs {', '.join(_ROLES)})")
    return out


def _load(scenario: str, fmu_dir: str | None, overrides: Callable[[dict[str, str]], dict] | None = None):
    from .engine.system import load_system
    from .paths import fmu_dir as default_fmu_dir

    if fmu_dir is None:
        fmu_dir = default_fmu_dir()
    path = scenario_file(scenario)
    base = load_system(path, fmu_dir=fmu_dir)
    roles = _roles(base)
    if overrides is None:
        return base, roles
    return load_system(path, overrides(roles), fmu_dir=fmu_dir), roles


def _n_steps(stop_time: float, h: float) -> int:
    """Steps of h that cover [0, stop_time]: the first communication point >= stop_time."""
    return max(1, math.ceil(stop_time / h * (1.0 - _RTOL)))


def _divisor_interval(n: int, h: float, target: float) -> int:
    """Largest m <= target/h dividing n (steps per recorded row)."""
    for m in range(max(1, int(round(target / h))), 0, -1):
        if n % m == 0:
            return m
    return 1


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class RunSpec:
    """One co-simulation run of a study.

    Parameters
    ----------
    scenario
        Built-in name or TOML path.
    algorithm
        ``"gauss-seidel"`` or ``"jacobi"``.
    step
        Communication step h [s].
    h_int
        Largest plant RK4 substep [s].
    horizon
        T [s]; the run stops at the first communication point >= T.
    strict
        ``controller.strict``: stop at the first funnel exit.
    mode
        ``"trajectory"``: record pose, velocities, desired position every
        :data:`RECORD_INTERVAL` (returned); ``"funnel"``: record ``xi.*`` at
        every step and return only peaks (step-limit probes).
    tag
        Which study asked for it (for messages).
    """

    scenario: str
    algorithm: str
    step: float
    h_int: float
    horizon: float
    strict: bool = False
    mode: str = "trajectory"
    tag: str = ""

    @property
    def n_steps(self) -> int:
        return _n_steps(self.horizon, self.step)

    @property
    def stop_time(self) -> float:
        return self.n_steps * self.step

    @property
    def key(self) -> tuple:
        return (self.scenario, self.algorithm, round(self.step * 1e9), round(self.h_int * 1e12),
                self.n_steps, self.strict, self.mode)

    def describe(self) -> str:
        return (f"{scenario_label(self.scenario)} {self.algorithm} h = {self.step * 1e3:g} ms "
                f"h_int = {self.h_int * 1e3:g} ms T = {self.stop_time:g} s"
                + (" strict" if self.strict else ""))

    def cost(self) -> float:
        """Rough wall time [s] on the reference machine: 35 us per step plus
        12 us per extra RK4 substep (findings.md section 5, measured here)."""
        sub = max(1, math.ceil(self.step / self.h_int * (1 - _RTOL)))
        return self.n_steps * (35e-6 + 12e-6 * (sub - 1))


@dataclass
class RunOutcome:
    """What a run produced.

    Attributes
    ----------
    spec
        The run.
    completed
        True if it reached its stop time.
    t_reached
        Last communication point reached [s].
    wall_time
        Wall time of :func:`cosim.master.run` [s].
    steps
        Macro-steps taken.
    peak_xi
        Peak |xi| per channel over the run (the controller's ``xi_peak.*``
        at the last recorded row).
    late_peak_xi
        Peak |xi| per channel over the second half of the run (``"funnel"``
        mode only, from ``xi.*`` recorded at every step; empty otherwise).
    violations
        ``funnel.violations`` at the end (or at the failure).
    exit_time
        First funnel exit [s]: the communication point of a strict failure,
        or the first recorded row with a violation; None if none.
    exit_channel, exit_xi
        Channel and |xi| of a strict failure (from the FMU's log).
    error
        Message of a failure that is not a funnel exit, else None.
    data
        ``"trajectory"`` mode: time, pose, R, velocities, desired position,
        peaks and violations every :data:`RECORD_INTERVAL`; else None.
    """

    spec: RunSpec
    completed: bool
    t_reached: float
    wall_time: float
    steps: int
    peak_xi: dict[str, float]
    late_peak_xi: dict[str, float] = field(default_factory=dict)
    violations: int = 0
    exit_time: float | None = None
    exit_channel: str | None = None
    exit_xi: float | None = None
    error: str | None = None
    data: np.ndarray | None = None

    @property
    def holds(self) -> bool:
        """Prescribed performance held over the whole run: completed, no
        violation, every peak |xi| < 1."""
        return (self.completed and self.error is None and self.violations == 0
                and all(v < 1.0 for v in self.peak_xi.values()))

    @property
    def margin(self) -> float | None:
        """1 - max peak |xi| if the funnel held, else None."""
        return 1.0 - max(self.peak_xi.values()) if self.holds and self.peak_xi else None

    @property
    def late_margin(self) -> float | None:
        return 1.0 - max(self.late_peak_xi.values()) if self.holds and self.late_peak_xi else None

    @property
    def binding_channel(self) -> str | None:
        """Channel of the largest peak |xi|."""
        return max(self.peak_xi, key=self.peak_xi.get) if self.peak_xi else None

    def status(self) -> str:
        """``"held"``, or how it failed."""
        if self.error:
            return f"error: {self.error.splitlines()[0][:120]}"
        if self.holds:
            return "held"
        what = []
        if self.exit_time is not None:
            what.append(f"first exit at t = {self.exit_time:.6g} s")
        if self.exit_channel:
            what.append(f"|xi_{self.exit_channel}| = {self.exit_xi:.4g}")
        if not self.spec.strict:
            what.append(f"{self.violations} exit episodes")
        return "LEFT THE FUNNEL" + (" (" + ", ".join(what) + ")" if what else "")


_EXIT_RE = re.compile(r"\|xi_(\w)\| = ([0-9.eE+-]+)")


def _record_patterns(roles: Mapping[str, str], mode: str) -> list[str]:
    c, p, r = roles["controller"], roles["plant"], roles["reference"]
    common = [f"{c}.xi_peak.*", f"{c}.funnel.violations"]
    if mode == "trajectory":
        return ([f"{p}.pose.{x}" for x in "xyz"] + [f"{p}.pose.R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
                + [f"{p}.nu.*", f"{r}.ref.*"] + common)
    return [f"{c}.xi.*"] + common


def execute(spec: RunSpec, fmu_dir: str | None = None) -> RunOutcome:
    """Run one co-simulation of a study (in a worker process or not).

    Never raises for a failing run: a strict funnel exit (CosimError from
    :func:`cosim.master.run`) and any other failure are returned in the
    outcome.
    """
    from .engine.errors import CosimError

    n = spec.n_steps
    if spec.mode == "trajectory":
        m = round(RECORD_INTERVAL / spec.step)
        if abs(m * spec.step - RECORD_INTERVAL) > 1e-12 or n % m:
            m = _divisor_interval(n, spec.step, RECORD_INTERVAL)
    elif spec.mode == "funnel":
        m = 1
    else:
        raise ValueError(f"verify: unknown run mode {spec.mode!r}")

    def overrides(roles):
        return {"system.step": spec.step, "system.stop_time": n * spec.step,
                "system.algorithm": spec.algorithm, f"{roles['plant']}.h_int": spec.h_int,
                f"{roles['controller']}.strict": spec.strict,
                "recording.variables": _record_patterns(roles, spec.mode),
                "recording.interval": m * spec.step}

    t0 = time.perf_counter()
    try:
        from .engine.master import run

        system, roles = _load(spec.scenario, fmu_dir, overrides)
        try:
            result = run(system)
            exc = None
        except CosimError as e:
            result, exc = e.result, e
    except Exception as e:  # a setup problem: report it with the run
        return RunOutcome(spec, False, 0.0, time.perf_counter() - t0, 0, {}, error=f"{type(e).__name__}: {e}")
    c = roles["controller"]
    data = result.data if result is not None else None
    out = RunOutcome(spec, exc is None, float(data["time"][-1]) if data is not None and len(data) else 0.0,
                     result.wall_time if result is not None else time.perf_counter() - t0,
                     result.steps if result is not None else 0, {})
    if data is not None and len(data):
        out.peak_xi = {ch: float(data[f"{c}.xi_peak.{ch}"][-1]) for ch in _CHANNELS}
        viol = data[f"{c}.funnel.violations"]
        out.violations = int(viol[-1])
        bad = np.flatnonzero(viol > 0)
        if len(bad):
            out.exit_time = float(data["time"][bad[0]])
        if spec.mode == "funnel":
            late = data["time"] >= 0.5 * spec.stop_time
            if late.any():
                out.late_peak_xi = {ch: float(np.max(np.abs(data[f"{c}.xi.{ch}"][late]))) for ch in _CHANNELS}
    if exc is not None:
        text = "\n".join(str(mm) for mm in exc.messages)
        found = _EXIT_RE.findall(text) if "funnel exit" in text else []
        if exc.component == c and found:
            out.exit_time = float(exc.time)
            out.exit_channel, xi = max(found, key=lambda f: float(f[1]))
            out.exit_xi = float(xi)
            out.violations = max(out.violations, 1)
            if out.exit_channel in out.peak_xi:
                out.peak_xi[out.exit_channel] = max(out.peak_xi[out.exit_channel], out.exit_xi)
        else:
            out.error = str(exc)
    if spec.mode == "trajectory" and data is not None:
        names = [n_ for n_ in data.dtype.names if n_ == "time" or not n_.startswith(f"{c}.")]
        keep = np.empty(len(data), dtype=[(n_.replace(f"{roles['plant']}.", "plant.")
                                            .replace(f"{roles['reference']}.", "reference."), data.dtype[n_])
                                           for n_ in names])
        for n_, k_ in zip(names, keep.dtype.names):
            keep[k_] = data[n_]
        out.data = keep
    return out


# --------------------------------------------------------------------------- reference


@dataclass
class ReferenceData:
    """The continuous reference of a scenario, sampled on a grid.

    Attributes
    ----------
    scenario
        Built-in name or path.
    time
        Grid [s], shape (n,), or empty if only peaks were asked for.
    position
        p(t) [m], shape (n, 3).
    state
        The 18 states (p, R row-major, nu), shape (n, 18).
    e_d, e_o, e_t
        Errors (11)-(14) on the grid.
    peak_xi
        Peak |xi| per channel over the whole solution (solver nodes).
    nfev, wall_time, max_orthonormality_error
        Cost and the drift of R^T R from I.
    error
        Message if the reference failed (a funnel exit, for example).
    """

    scenario: str
    t_end: float
    time: np.ndarray
    position: np.ndarray
    state: np.ndarray
    e_d: np.ndarray
    e_o: np.ndarray
    e_t: np.ndarray
    peak_xi: dict[str, float]
    nfev: int = 0
    wall_time: float = 0.0
    max_orthonormality_error: float = 0.0
    error: str | None = None


def reference_parameters(system) -> dict[str, dict[str, Any]]:
    """The components' parameters by role, as :meth:`ReferenceConfig.from_overrides` takes them."""
    roles = _roles(system)
    return {role: dict(system.component(name).parameters) for role, name in roles.items()}


def reference_data(scenario: str, t_end: float, grid_dt: float | None = RECORD_INTERVAL) -> ReferenceData:
    """Integrate the reference of ``scenario`` over [0, t_end] and sample it
    every ``grid_dt`` (None: peaks only).  Never raises for a funnel exit."""
    from .reference import ReferenceConfig, simulate

    t0 = time.perf_counter()
    empty = np.zeros(0)
    try:
        system, _ = _load(scenario, None)
        sol = simulate(ReferenceConfig.from_overrides(**reference_parameters(system)), t_end)
    except Exception as e:
        return ReferenceData(scenario, t_end, empty, empty, empty, empty, empty, empty, {},
                             wall_time=time.perf_counter() - t0, error=f"{type(e).__name__}: {e}")
    if grid_dt:
        k = int(math.floor(t_end / grid_dt * (1 + _RTOL)))
        t = np.arange(k + 1) * grid_dt
        t = t[t <= sol.t_end]
        state = sol.state(t)
        err = sol.errors(t)
        e_d, e_o, e_t = (np.asarray(err[n]) for n in ("e_d", "e_o", "e_t"))
    else:
        t = state = e_d = e_o = e_t = empty
    return ReferenceData(scenario, t_end, t, state[..., 0:3] if len(t) else empty, state, e_d, e_o, e_t,
                         dict(sol.peak_xi), nfev=sol.nfev, wall_time=time.perf_counter() - t0,
                         max_orthonormality_error=sol.max_orthonormality_error)


def _worker_init() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")


# --------------------------------------------------------------------------- comparisons


def cosim_errors(data: np.ndarray) -> dict[str, np.ndarray]:
    """e_d, e_o, e_t (eqs. (11)-(14)) from the recorded pose, R and desired
    position at the same instants (``plant.pose.*``, ``reference.ref.*``)."""
    e = np.stack([data[f"reference.ref.{c}"] - data[f"plant.pose.{c}"] for c in "xyz"], axis=-1)
    e_d = np.linalg.norm(e, axis=-1)
    o = np.stack([data[f"plant.pose.R{i}2"] for i in (1, 2, 3)], axis=-1)
    t = np.stack([data[f"plant.pose.R{i}3"] for i in (1, 2, 3)], axis=-1)
    inv = 1.0 / np.maximum(e_d, 1e-300)
    return {"e_d": e_d, "e_o": np.sum(e * o, axis=-1) * inv, "e_t": np.sum(e * t, axis=-1) * inv}


def compare_to_reference(data: np.ndarray, ref: ReferenceData, t_max: float | None = None) -> dict[str, Any]:
    """Errors of a recorded co-simulation against the reference on the
    common instants ``t <= t_max``.

    Returns
    -------
    dict
        ``time``, ``dp`` (|p_h - p| per instant), ``max_pos``, ``rms_pos``
        [m], ``max_e_d`` [m], ``max_e_o``, ``max_e_t`` [1], and ``de_d``,
        ``de_o``, ``de_t`` (signed differences per instant).

    Raises
    ------
    ValueError
        If the instants do not match the reference grid.
    """
    t = data["time"]
    n = len(ref.time)
    if t_max is not None:
        n = min(n, int(np.searchsorted(ref.time, t_max * (1 + _RTOL), side="right")))
    n = min(n, len(t))
    if n == 0 or np.max(np.abs(t[:n] - ref.time[:n])) > 1e-9:
        raise ValueError("verify: the co-simulation's recorded instants do not match the reference grid")
    p = np.stack([data[f"plant.pose.{c}"][:n] for c in "xyz"], axis=-1)
    dp = np.linalg.norm(p - ref.position[:n], axis=-1)
    errs = cosim_errors(data[:n])
    out = {"time": t[:n], "dp": dp, "max_pos": float(dp.max()), "rms_pos": float(np.sqrt(np.mean(dp * dp)))}
    for k in ("e_d", "e_o", "e_t"):
        d = errs[k] - getattr(ref, k)[:n]
        out[f"d{k}"] = d
        out[f"max_{k}"] = float(np.max(np.abs(d)))
    return out


def observed_order(h: Sequence[float], err: Sequence[float]) -> float:
    """Least-squares slope of ln E against ln h (at least two points)."""
    x, y = np.log(np.asarray(h, float)), np.log(np.asarray(err, float))
    if len(x) < 2:
        raise ValueError("verify: an observed order needs at least two step sizes")
    return float(np.polyfit(x, y, 1)[0])


def pairwise_orders(h: Sequence[float], err: Sequence[float]) -> list[float]:
    """``ln(E_i / E_{i+1}) / ln(h_i / h_{i+1})`` for successive step sizes."""
    return [math.log(err[i] / err[i + 1]) / math.log(h[i] / h[i + 1]) if err[i] > 0 and err[i + 1] > 0
            else math.nan for i in range(len(h) - 1)]


# --------------------------------------------------------------------------- step-limit search


class StepLimitSearch:
    """Largest passing step on an integer grid, assuming pass/fail is
    monotone in h: double from ``start`` while it holds (up to ``maximum``),
    halve while it fails (down to 1), then bisect.

    Use: ``n = s.next_probe()``, run it, ``s.record(n, holds)``, until
    ``next_probe()`` returns None; then :attr:`lo` is the largest passing
    grid point (None: even 1 fails) and :attr:`hi` the smallest failing one
    (None: ``maximum`` still holds).
    """

    def __init__(self, start: int, maximum: int):
        if not 1 <= start <= maximum:
            raise ValueError(f"verify: need 1 <= start = {start} <= maximum = {maximum}")
        self.start, self.maximum = start, maximum
        self.lo: int | None = None
        self.hi: int | None = None
        self.probes: dict[int, bool] = {}
        self._next: int | None = start

    def next_probe(self) -> int | None:
        return self._next

    def record(self, n: int, holds: bool) -> None:
        self.probes[n] = holds
        if holds:
            self.lo = n if self.lo is None else max(self.lo, n)
        else:
            self.hi = n if self.hi is None else min(self.hi, n)
        lo, hi = self.lo, self.hi
        if lo is not None and hi is not None:
            self._next = None if hi - lo <= 1 or lo > hi else (lo + hi) // 2
        elif lo is not None:
            self._next = None if lo >= self.maximum else min(2 * lo, self.maximum)
        else:
            self._next = None if hi <= 1 else max(1, hi // 2)

    @property
    def monotone(self) -> bool:
        """True if no passing probe lies above a failing one."""
        ok = [n for n, v in self.probes.items() if v]
        bad = [n for n, v in self.probes.items() if not v]
        return not ok or not bad or max(ok) < min(bad)


# --------------------------------------------------------------------------- linear model


def linear_step_limit(plant: Mapping[str, float], controller: Mapping[str, float], xi_d: float = 0.0,
                      xi_u: float = 0.0, delay: bool = False, h_max: float = 20e-3,
                      resolution: float = 0.01e-3) -> float:
    """Largest h at which the linearized distance/surge loop, sampled with a
    zero-order hold, is stable (spectral radius < 1).

    The loop, with ``x`` the deviation of e_d and ``y`` that of u from their
    slowly moving equilibrium, the vehicle aligned with the error (cos
    theta_n = 1) and the slow terms (trajectory, current, waves) frozen::

        x' = -y,      m_u y' = X_u y + X                         (3), (5)
        X  = -a (y - g x),   g = d u_d / d e_d = 4 k_d / ((rho_d - rho_low) (1 - xi_d^2))
                             a = -d X / d u  = 2 k_u / (rho_u (1 - xi_u^2))    (15), (16)

    with the steady funnels ``rho_d_inf``, ``rho_u_inf``.  ``delay``: X is
    applied one step late (the Jacobi exchange), otherwise at its own sample
    (Gauss-Seidel, controller first).

    Parameters
    ----------
    plant, controller
        Parameters by FMU name (``m_u``, ``X_u``; ``k_d``, ``k_u``,
        ``rho_d_inf``, ``rho_low``, ``rho_u_inf``).
    xi_d, xi_u
        Operating point of the normalized errors (the local gain grows like
        1 / (1 - xi^2)).
    delay
        One extra step of delay on X.
    h_max, resolution
        Scan range and step [s].

    Returns
    -------
    float
        The limit [s]; ``h_max`` if stable over the whole scan.
    """
    from scipy.linalg import expm

    m_u, X_u = float(plant["m_u"]), float(plant["X_u"])
    g = 4.0 * controller["k_d"] / ((controller["rho_d_inf"] - controller["rho_low"]) * (1.0 - xi_d ** 2))
    a = 2.0 * controller["k_u"] / (controller["rho_u_inf"] * (1.0 - xi_u ** 2))
    A = np.array([[0.0, -1.0, 0.0], [0.0, X_u / m_u, 1.0 / m_u], [0.0, 0.0, 0.0]])
    K = a * np.array([-g, 1.0])
    last = 0.0
    for h in np.arange(resolution, h_max + 0.5 * resolution, resolution):
        E = expm(A * h)
        Ad, Bd = E[:2, :2], E[:2, 2:3]
        if delay:
            Z = np.zeros((3, 3))
            Z[:2, :2], Z[:2, 2:3], Z[2, :2] = Ad, Bd, -K
        else:
            Z = Ad - Bd @ K[None, :]
        if np.max(np.abs(np.linalg.eigvals(Z))) >= 1.0:
            return last
        last = float(h)
    return last


# --------------------------------------------------------------------------- scheduler


class _Scheduler:
    """At most ``workers`` runs in flight; ready tasks by priority (lower
    first), so that the sequential step-limit searches are never stuck
    behind the long convergence runs."""

    def __init__(self, workers: int, progress: Callable[[str], None] | None):
        self.workers = workers
        self.progress = progress
        self.queue: list = []
        self.seq = itertools.count()
        self.running: dict[Future, tuple] = {}
        self.done = 0
        self.t0 = time.perf_counter()
        self.ex = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_worker_init)

    def add(self, priority: float, label: str, fn: Callable, args: tuple, then: Callable[[Any], None]) -> None:
        heapq.heappush(self.queue, (priority, next(self.seq), label, fn, args, then))

    def run(self) -> None:
        try:
            while self.queue or self.running:
                while self.queue and len(self.running) < self.workers:
                    _, _, label, fn, args, then = heapq.heappop(self.queue)
                    self.running[self.ex.submit(fn, *args)] = (label, then, time.perf_counter())
                finished, _ = wait(list(self.running), return_when=FIRST_COMPLETED)
                for fut in finished:
                    label, then, t_start = self.running.pop(fut)
                    value = fut.result()   # worker crashes propagate (BrokenProcessPool)
                    self.done += 1
                    if self.progress:
                        extra = ""
                        if isinstance(value, RunOutcome):
                            extra = f": {value.status()}"
                        self.progress(f"[{time.perf_counter() - self.t0:6.0f} s] {self.done:3d} done, "
                                      f"{len(self.queue) + len(self.running):3d} pending: {label} "
                                      f"({time.perf_counter() - t_start:.1f} s){extra}")
                    then(value)
        finally:
            self.ex.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------- the study


@dataclass
class StudyResult:
    """Everything :func:`run_study` measured (tables as lists of dicts)."""

    config: StudyConfig
    horizon: float
    convergence: list[dict[str, Any]]
    orders: list[dict[str, Any]]
    substeps: list[dict[str, Any]]
    step_limits: list[dict[str, Any]]
    margins: list[dict[str, Any]]
    verdict: dict[str, Any]
    references: dict[str, dict[str, Any]]
    wall_time: float
    files: list[Path] = field(default_factory=list)


def _horizon(scenario: str, stop_time: float | None) -> float:
    if stop_time is not None:
        return float(stop_time)
    system, _ = _load(scenario, None)
    return float(system.stop_time - system.start_time)


def run_study(config: StudyConfig, out_dir: str | os.PathLike, fmu_dir: str | os.PathLike | None = None,
              progress: Callable[[str], None] | None = None) -> StudyResult:
    """Run the three studies and write tables and figures to ``out_dir``.

    Parameters
    ----------
    config
        What to run (:class:`StudyConfig`).
    out_dir
        Output directory (created).
    fmu_dir
        Directory of the built FMUs; None: the scenarios' default
        (``$COSIM_FMU_DIR`` or ``artifacts/fmus``).
    progress
        Called with one line of text per finished run.

    Returns
    -------
    StudyResult

    Raises
    ------
    ValueError
        For an invalid configuration (every problem listed).
    """
    problems = config.problems()
    if problems:
        raise ValueError("\n".join(problems))
    wall0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fdir = None if fmu_dir is None else str(fmu_dir)
    T = _horizon(config.scenario, config.stop_time)
    T_conv = math.ceil(T / RECORD_INTERVAL * (1 - _RTOL)) * RECORD_INTERVAL
    sched = _Scheduler(config.workers, progress)
    runs: dict[tuple, RunOutcome] = {}
    refs: dict[str, ReferenceData] = {}

    def want(spec: RunSpec, priority: float | None = None, then: Callable[[RunOutcome], None] | None = None):
        def store(o: RunOutcome) -> None:
            runs[spec.key] = o
            if then:
                then(o)
        pr = -spec.cost() if priority is None else priority
        sched.add(pr, spec.describe(), execute, (spec, fdir), store)

    # 1. convergence and the error-source series
    conv_specs, sub_specs, fixed_specs = [], [], []
    for alg in config.algorithms:
        for h in config.steps:
            conv_specs.append(RunSpec(config.scenario, alg, h, min(h, H_INT_MAX), T_conv, tag="convergence"))
    for d in config.substep_divisors[1:]:
        sub_specs.append(RunSpec(config.scenario, "gauss-seidel", config.substep_h, config.substep_h / d,
                                 T_conv, tag="h_int"))
    for h in config.steps:
        if abs(config.h_int_fixed - min(h, H_INT_MAX)) > 1e-15:
            fixed_specs.append(RunSpec(config.scenario, "gauss-seidel", h, config.h_int_fixed, T_conv,
                                       tag="fixed h_int"))
    for s in conv_specs + sub_specs + fixed_specs:
        want(s)
    sched.add(-100.0, f"reference {scenario_label(config.scenario)} T = {T_conv:g} s", reference_data,
              (config.scenario, T_conv), lambda r, k=config.scenario: refs.__setitem__(k, r))

    # 2. step-limit searches, each a chain of probes
    searches: dict[tuple[str, str], StepLimitSearch] = {}
    limit_T: dict[str, float] = {}
    probe_runs: dict[tuple[str, str], dict[int, RunOutcome]] = {}

    def probe_spec(scen: str, alg: str, n: int) -> RunSpec:
        h = n * GRID
        return RunSpec(scen, alg, h, min(h, H_INT_MAX), limit_T[scen], strict=True, mode="funnel",
                       tag="step limit")

    def launch(scen: str, alg: str) -> None:
        s = searches[(scen, alg)]
        n = s.next_probe()
        if n is None or n in probe_runs[(scen, alg)]:
            return
        spec = probe_spec(scen, alg, n)

        def then(o: RunOutcome, n=n) -> None:
            probe_runs[(scen, alg)][n] = o
            s.record(n, o.holds)
            launch(scen, alg)
        want(spec, priority=-1e6, then=then)

    for scen in config.limit_scenarios:
        limit_T[scen] = _horizon(scen, config.stop_time)
        if config.reference_for_limits and scen != config.scenario:
            sched.add(-100.0, f"reference {scenario_label(scen)} (peaks)", reference_data,
                      (scen, limit_T[scen], None), lambda r, k=scen: refs.__setitem__(k, r))
        for alg in config.algorithms:
            searches[(scen, alg)] = StepLimitSearch(config.limit_start, config.limit_max)
            probe_runs[(scen, alg)] = {}
            launch(scen, alg)
            for n in config.margin_probes:
                if n < config.limit_start:
                    spec = probe_spec(scen, alg, n)
                    want(spec, then=lambda o, k=(scen, alg), n=n: probe_runs[k].__setitem__(n, o))

    if progress:
        progress(f"verify: {len(sched.queue)} tasks queued on {config.workers} workers "
                 f"(T = {T:g} s; step-limit probes are added as the searches go)")
    sched.run()

    # 3. tables
    ref = refs[config.scenario]
    conv_rows, comparisons = _convergence_rows(config, conv_specs, runs, ref, T_conv)
    order_rows = _order_rows(config, conv_rows)
    sub_rows = _substep_rows(config, conv_specs, sub_specs, fixed_specs, runs, ref, T_conv)
    limit_rows, margin_rows = _limit_rows(config, searches, probe_runs, refs, limit_T)
    verdict = _verdict(config, conv_rows, order_rows, sub_rows, limit_rows)
    references = {scenario_label(k): {"t_end": r.t_end, "nfev": r.nfev, "wall_time_s": round(r.wall_time, 2),
                                      "peak_xi": r.peak_xi, "max_orthonormality_error": r.max_orthonormality_error,
                                      "error": r.error} for k, r in refs.items()}
    result = StudyResult(config, T_conv, conv_rows, order_rows, sub_rows, limit_rows, margin_rows, verdict,
                         references, 0.0)

    # 4. figures and files
    fig_runs = {alg: runs.get(RunSpec(config.scenario, alg, config.figure_step,
                                      min(config.figure_step, H_INT_MAX), T_conv).key)
                for alg in config.algorithms}
    result.files += _figures(config, out, result, comparisons, ref, fig_runs, probe_runs, refs)
    result.wall_time = time.perf_counter() - wall0
    result.files += _write_tables(out, result)
    return result


def _flag(o: RunOutcome) -> str:
    return "held" if o.holds else o.status()


def _convergence_rows(config, specs, runs, ref, T):
    rows, comparisons = [], {}
    for s in specs:
        o = runs[s.key]
        row = {"algorithm": s.algorithm, "h_ms": s.step * 1e3, "h_int_ms": s.h_int * 1e3,
               "funnel": _flag(o), "valid": bool(o.holds and ref.error is None and o.data is not None),
               "peak_abs_xi": max(o.peak_xi.values()) if o.peak_xi else math.nan,
               "wall_s": o.wall_time}
        if o.data is not None and ref.error is None and len(o.data):
            c = compare_to_reference(o.data, ref, T)
            comparisons[(s.algorithm, s.step)] = c
            row.update(max_pos_m=c["max_pos"], rms_pos_m=c["rms_pos"], max_e_d_m=c["max_e_d"],
                       max_e_o=c["max_e_o"], max_e_t=c["max_e_t"], t_end_s=float(c["time"][-1]))
        rows.append(row)
    return rows, comparisons


_ORDER_KEYS = (("max_pos_m", "max |dp|"), ("rms_pos_m", "RMS |dp|"), ("max_e_d_m", "max |de_d|"))


def _order_rows(config, conv_rows):
    out = []
    for alg in config.algorithms:
        rows = sorted((r for r in conv_rows if r["algorithm"] == alg), key=lambda r: r["h_ms"])
        for a, b in zip(rows, rows[1:]):
            row = {"algorithm": alg, "h_small_ms": a["h_ms"], "h_large_ms": b["h_ms"]}
            ok = a["valid"] and b["valid"]
            row["note"] = "" if ok else "n/a: a run left the funnel"
            for k, _ in _ORDER_KEYS:
                row[f"order_{k}"] = (pairwise_orders([b["h_ms"], a["h_ms"]], [b[k], a[k]])[0]
                                     if ok and k in a and k in b else math.nan)
            out.append(row)
        valid = [r for r in rows if r["valid"] and "max_pos_m" in r]
        row = {"algorithm": alg, "h_small_ms": valid[0]["h_ms"] if valid else math.nan,
               "h_large_ms": valid[-1]["h_ms"] if valid else math.nan,
               "note": f"least-squares fit over {len(valid)} valid runs"}
        for k, _ in _ORDER_KEYS:
            row[f"order_{k}"] = (observed_order([r["h_ms"] for r in valid], [r[k] for r in valid])
                                 if len(valid) >= 2 else math.nan)
        out.append(row)
    return out


def _max_distance(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    pa = np.stack([a[f"plant.pose.{c}"][:n] for c in "xyz"], axis=-1)
    pb = np.stack([b[f"plant.pose.{c}"][:n] for c in "xyz"], axis=-1)
    return float(np.max(np.linalg.norm(pa - pb, axis=-1)))


def _substep_rows(config, conv_specs, sub_specs, fixed_specs, runs, ref, T):
    rows = []
    h = config.substep_h
    base = runs[RunSpec(config.scenario, "gauss-seidel", h, min(h, H_INT_MAX), T).key]
    series = [base] + [runs[s.key] for s in sub_specs]
    finest = series[-1]
    for o in series:
        row = {"series": f"h = {h * 1e3:g} ms fixed", "h_ms": h * 1e3, "h_int_ms": o.spec.h_int * 1e3,
               "funnel": _flag(o), "wall_s": o.wall_time}
        if o.data is not None and ref.error is None:
            row["max_pos_m"] = compare_to_reference(o.data, ref, T)["max_pos"]
        if o is not finest and o.data is not None and finest.data is not None:
            row["rk4_part_m"] = _max_distance(o.data, finest.data)
        rows.append(row)
    hf = config.h_int_fixed
    for hh in config.steps:
        std = runs[RunSpec(config.scenario, "gauss-seidel", hh, min(hh, H_INT_MAX), T).key]
        fixed = std if abs(hf - min(hh, H_INT_MAX)) <= 1e-15 else runs[
            RunSpec(config.scenario, "gauss-seidel", hh, hf, T).key]
        row = {"series": f"h_int = {hf * 1e3:g} ms fixed", "h_ms": hh * 1e3, "h_int_ms": hf * 1e3,
               "funnel": _flag(fixed), "wall_s": fixed.wall_time}
        if fixed.data is not None and ref.error is None:
            row["max_pos_m"] = compare_to_reference(fixed.data, ref, T)["max_pos"]
            if std.data is not None:
                row["max_pos_std_m"] = compare_to_reference(std.data, ref, T)["max_pos"]
                row["rk4_part_m"] = _max_distance(std.data, fixed.data) if fixed is not std else 0.0
        rows.append(row)
    return rows


def _limit_rows(config, searches, probe_runs, refs, limit_T):
    from .reference import ReferenceConfig

    limits, margins = [], []
    for (scen, alg), s in searches.items():
        probes = probe_runs[(scen, alg)]
        lo = s.lo * GRID if s.lo is not None else None
        hi = s.hi * GRID if s.hi is not None else None
        at_lo = probes.get(s.lo) if s.lo is not None else None
        at_hi = probes.get(s.hi) if s.hi is not None else None
        f_hold, f_fail = FINDINGS_LIMITS.get(alg, (None, None))
        agrees = None
        if lo is not None and hi is not None and f_hold is not None and limit_T[scen] >= FINDINGS_HORIZON:
            agrees = bool(f_hold - 1e-12 <= lo < f_fail - 1e-12)
        ref = refs.get(scen)
        system, _ = _load(scen, None)
        cfg = ReferenceConfig.from_overrides(**reference_parameters(system))
        op = at_lo or next((o for o in probes.values() if o.holds), None)
        xi_d = op.late_peak_xi.get("d", 0.0) if op else 0.0
        xi_u = op.late_peak_xi.get("u", 0.0) if op else 0.0
        lin = linear_step_limit(cfg.plant, cfg.controller, xi_d, xi_u, delay=(alg == "jacobi"))
        row = {"scenario": scenario_label(scen), "algorithm": alg, "T_s": limit_T[scen],
               "h_limit_ms": lo * 1e3 if lo is not None else math.nan,
               "first_failing_ms": hi * 1e3 if hi is not None else math.nan,
               "limit_note": ("" if hi is not None else f">= {config.limit_max * GRID * 1e3:g} ms (search cap)")
               if lo is not None else f"< {GRID * 1e3:g} ms",
               "margin_at_limit": at_lo.margin if at_lo else math.nan,
               "late_margin_at_limit": at_lo.late_margin if at_lo else math.nan,
               "binding_channel": at_lo.binding_channel if at_lo else "",
               "failure": (f"t = {at_hi.exit_time:.6g} s, |xi_{at_hi.exit_channel}| = {at_hi.exit_xi:.4g}"
                           if at_hi and at_hi.exit_channel else (at_hi.status() if at_hi else "")),
               "monotone": s.monotone,
               "reference_margin": (1.0 - max(ref.peak_xi.values())) if ref is not None and ref.peak_xi else math.nan,
               "linear_limit_ms": lin * 1e3, "linear_xi_d": xi_d, "linear_xi_u": xi_u,
               "findings_md": (f"holds {f_hold * 1e3:g} ms, fails {f_fail * 1e3:g} ms" if f_hold else ""),
               "agrees_with_findings": agrees}
        limits.append(row)
        for n in sorted(probes):
            o = probes[n]
            m = {"scenario": scenario_label(scen), "algorithm": alg, "h_ms": n * GRID * 1e3,
                 "holds": o.holds, "margin": o.margin if o.margin is not None else math.nan,
                 "late_margin": o.late_margin if o.late_margin is not None else math.nan,
                 "binding_channel": o.binding_channel or "",
                 "exit_time_s": o.exit_time if o.exit_time is not None else math.nan,
                 "exit": f"|xi_{o.exit_channel}| = {o.exit_xi:.4g}" if o.exit_channel else (o.error or ""),
                 "wall_s": o.wall_time}
            for ch in _CHANNELS:
                m[f"peak_{ch}"] = o.peak_xi.get(ch, math.nan) if o.holds else math.nan
                m[f"late_{ch}"] = o.late_peak_xi.get(ch, math.nan) if o.holds else math.nan
            margins.append(m)
    return limits, margins


def _verdict(config, conv_rows, order_rows, sub_rows, limit_rows) -> dict[str, Any]:
    v: dict[str, Any] = {}
    for r in order_rows:
        if r["note"].startswith("least-squares"):
            v[f"order_{r['algorithm']}"] = {k: r[f"order_{k}"] for k, _ in _ORDER_KEYS}
    fixed_h = [r for r in sub_rows if r["series"].startswith("h =")]
    tot = fixed_h[0].get("max_pos_m") if fixed_h else None
    rk4 = fixed_h[0].get("rk4_part_m") if fixed_h else None
    if tot and rk4 is not None:
        share = rk4 / tot
        v["dominant"] = {
            "h_ms": config.substep_h * 1e3, "total_max_pos_m": tot, "rk4_part_m": rk4, "rk4_share": share,
            "source": "coupling hold (zero-order hold of the sampled controller and sources)" if share < 0.1
            else ("plant RK4 substeps" if share > 0.9 else "both")}
        v["dominant"]["rk4_at_rounding_level"] = bool(rk4 < ROUNDING_LEVEL)
        if len(fixed_h) >= 3 and fixed_h[1].get("rk4_part_m") and fixed_h[1]["rk4_part_m"] >= ROUNDING_LEVEL:
            a, b = fixed_h[0]["rk4_part_m"], fixed_h[1]["rk4_part_m"]
            ratio = fixed_h[0]["h_int_ms"] / fixed_h[1]["h_int_ms"]
            v["dominant"]["rk4_order"] = math.log(a / b) / math.log(ratio) if a > 0 and b > 0 else math.nan
    v["step_limits"] = {f"{r['scenario']}/{r['algorithm']}": {
        "h_limit_ms": r["h_limit_ms"], "first_failing_ms": r["first_failing_ms"],
        "margin_at_limit": r["margin_at_limit"], "linear_model_limit_ms": r["linear_limit_ms"],
        "agrees_with_findings": r["agrees_with_findings"]}
        for r in limit_rows}
    v["flagged_runs"] = [f"{r['algorithm']} h = {r['h_ms']:g} ms: {r['funnel']}" for r in conv_rows if not r["valid"]]
    return v


# --------------------------------------------------------------------------- tables


def _fmt(x: Any, kind: str) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if kind == "e":
        return f"{x:.3e}"
    if kind == "f2":
        return f"{x:.2f}"
    if kind == "f4":
        return f"{x:.4f}"
    if kind == "f1":
        return f"{x:.1f}"
    if kind == "g":
        return f"{x:g}" if isinstance(x, (int, float)) else str(x)
    return str(x)


_TABLES = {
    "convergence": ("Convergence against the continuous reference", [
        ("algorithm", "algorithm", "s"), ("h_ms", "h [ms]", "g"), ("h_int_ms", "h_int [ms]", "g"),
        ("max_pos_m", "max abs dp [m]", "e"), ("rms_pos_m", "RMS dp [m]", "e"),
        ("max_e_d_m", "max abs de_d [m]", "e"), ("max_e_o", "max abs de_o", "e"), ("max_e_t", "max abs de_t", "e"),
        ("peak_abs_xi", "peak abs xi", "f4"), ("funnel", "funnel", "s"), ("wall_s", "wall [s]", "f1")]),
    "orders": ("Observed order of convergence", [
        ("algorithm", "algorithm", "s"), ("h_small_ms", "h_small [ms]", "g"), ("h_large_ms", "h_large [ms]", "g"),
        ("order_max_pos_m", "order max dp", "f2"), ("order_rms_pos_m", "order RMS dp", "f2"),
        ("order_max_e_d_m", "order max de_d", "f2"), ("note", "note", "s")]),
    "substeps": ("Error sources: coupling hold vs plant RK4 substeps (Gauss-Seidel)", [
        ("series", "series", "s"), ("h_ms", "h [ms]", "g"), ("h_int_ms", "h_int [ms]", "g"),
        ("max_pos_m", "max abs dp vs reference [m]", "e"),
        ("max_pos_std_m", "same with h_int = min(h, 1 ms) [m]", "e"),
        ("rk4_part_m", "RK4 part [m]", "e"), ("funnel", "funnel", "s"), ("wall_s", "wall [s]", "f1")]),
    "step_limit": ("Largest communication step with prescribed performance", [
        ("scenario", "scenario", "s"), ("algorithm", "algorithm", "s"), ("T_s", "T [s]", "g"),
        ("h_limit_ms", "largest h held [ms]", "g"), ("first_failing_ms", "first failing h [ms]", "g"),
        ("limit_note", "note", "s"), ("failure", "failure at first failing h", "s"),
        ("margin_at_limit", "margin at limit", "f4"), ("late_margin_at_limit", "steady margin at limit", "f4"),
        ("binding_channel", "binding channel", "s"), ("reference_margin", "continuous margin", "f4"),
        ("linear_limit_ms", "linear model [ms]", "f2"),
        ("findings_md", "findings.md prototype", "s"), ("agrees_with_findings", "agrees", "s"),
        ("monotone", "monotone", "s")]),
    "margins": ("Funnel margin 1 - peak abs xi against h (every step-limit probe)", [
        ("scenario", "scenario", "s"), ("algorithm", "algorithm", "s"), ("h_ms", "h [ms]", "g"),
        ("holds", "holds", "s"), ("margin", "margin", "f4"), ("binding_channel", "channel", "s"),
        ("late_margin", "steady margin", "f4"),
        *((f"late_{c}", f"steady abs xi_{c}", "f4") for c in _CHANNELS),
        ("exit_time_s", "exit t [s]", "g"), ("exit", "exit", "s"), ("wall_s", "wall [s]", "f1")]),
}


def markdown_table(name: str, rows: Sequence[Mapping[str, Any]]) -> str:
    """A Markdown table of ``rows`` with the columns of table ``name``."""
    _, cols = _TABLES[name]
    lines = ["| " + " | ".join(h for _, h, _ in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k), f).replace("|", "\\|") for k, _, f in cols) + " |")
    return "\n".join(lines) + "\n"


def _write_csv(path: Path, name: str, rows: Sequence[Mapping[str, Any]]) -> Path:
    _, cols = _TABLES[name]
    keys = [k for k, _, _ in cols]
    extra = sorted({k for r in rows for k in r} - set(keys))
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(keys + extra)
        for r in rows:
            w.writerow(["" if r.get(k) is None else r.get(k) for k in keys + extra])
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (np.floating, np.integer)):
        return _jsonable(x.item())
    if isinstance(x, Path):
        return str(x)
    return x


def _write_tables(out: Path, res: StudyResult) -> list[Path]:
    files = []
    tables = {"convergence": res.convergence, "orders": res.orders, "substeps": res.substeps,
              "step_limit": res.step_limits, "margins": res.margins}
    md = [f"# Verification of the co-simulation ({scenario_label(res.config.scenario)})", "",
          f"Command: `{_command(res.config)}`", "",
          f"Horizon T = {res.horizon:g} s; {res.config.workers} worker processes; "
          f"total wall time {res.wall_time:.0f} s on {platform.node()} ({os.cpu_count()} CPUs).", ""]
    md += _verdict_lines(res)
    for name, rows in tables.items():
        files.append(_write_csv(out / f"{name}.csv", name, rows))
        text = markdown_table(name, rows)
        (out / f"{name}.md").write_text(text, encoding="utf-8")
        files.append(out / f"{name}.md")
        md += [f"## {_TABLES[name][0]}", "", text]
    (out / "summary.md").write_text("\n".join(md), encoding="utf-8")
    files.append(out / "summary.md")
    summary = {"command": _command(res.config), "config": asdict(res.config), "horizon_s": res.horizon,
               "wall_time_s": res.wall_time, "cpus": os.cpu_count(), **{k: v for k, v in tables.items()},
               "verdict": res.verdict, "references": res.references, "versions": _versions()}
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=1), encoding="utf-8")
    files.append(out / "summary.json")
    return files


def _versions() -> dict[str, str]:
    try:
        from .analysis import versions
        return versions()
    except Exception:  # pragma: no cover - informational only
        return {"python": platform.python_version()}


def _command(cfg: StudyConfig) -> str:
    parts = ["python -m cosim verify"]
    if cfg.scenario != "paper":
        parts.append(cfg.scenario)
    if cfg.quick:
        parts.append("--quick")
    if cfg.stop_time is not None and not (cfg.quick and cfg.stop_time == 5.0):
        parts.append(f"--stop-time {cfg.stop_time:g}")
    return " ".join(parts)


def _verdict_lines(res: StudyResult) -> list[str]:
    v = res.verdict
    lines = ["## Verdict", ""]
    for alg in res.config.algorithms:
        o = v.get(f"order_{alg}")
        if o:
            lines.append(f"- Observed order ({alg}, least squares over the valid runs): max |dp| "
                         f"{_fmt(o['max_pos_m'], 'f2')}, RMS |dp| {_fmt(o['rms_pos_m'], 'f2')}, "
                         f"max |de_d| {_fmt(o['max_e_d_m'], 'f2')} (expected 1: zero-order hold).")
    d = v.get("dominant")
    if d:
        lines.append(f"- Dominant error source at h = {d['h_ms']:g} ms: {d['source']}; the RK4 substeps "
                     f"(h_int = h) contribute {d['rk4_part_m']:.2e} m of {d['total_max_pos_m']:.2e} m "
                     f"({100 * d['rk4_share']:.2g} %)"
                     + (f"; RK4 part observed order {d['rk4_order']:.2f} in h_int (expected 4)."
                        if "rk4_order" in d and math.isfinite(d["rk4_order"]) else
                        "; the RK4 part is at the rounding level, so no order in h_int can be measured."
                        if d.get("rk4_at_rounding_level") else "."))
    for r in res.step_limits:
        agree = {True: "agrees with", False: "disagrees with", None: "not compared with"}[r["agrees_with_findings"]]
        lim = r["limit_note"] or f"{r['h_limit_ms']:g} ms"
        lines.append(f"- Step limit {r['scenario']} / {r['algorithm']} over T = {r['T_s']:g} s: {lim} "
                     f"(first failing {_fmt(r['first_failing_ms'], 'g')} ms: {r['failure'] or '-'}; margin at "
                     f"the limit {_fmt(r['margin_at_limit'], 'f4')}; linearized distance/surge loop: "
                     f"{_fmt(r['linear_limit_ms'], 'f2')} ms); {agree} findings.md ({r['findings_md'] or '-'}).")
    for f in v.get("flagged_runs", []):
        lines.append(f"- Flagged, not compared: {f}.")
    return lines + [""]


# --------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _ms_ticks(ax, values) -> None:
    """Plain tick labels at the given step sizes on a log x axis."""
    from matplotlib.ticker import FixedFormatter, FixedLocator, NullFormatter, NullLocator

    ax.xaxis.set_major_locator(FixedLocator(list(values)))
    ax.xaxis.set_major_formatter(FixedFormatter([f"{v:g}" for v in values]))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _figures(config, out, res, comparisons, ref, fig_runs, probe_runs, refs) -> list[Path]:
    files = []
    plt = _plt()
    colors = {"gauss-seidel": "C0", "jacobi": "C1"}

    # convergence, log-log
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for alg in config.algorithms:
        rows = sorted((r for r in res.convergence if r["algorithm"] == alg and "max_pos_m" in r),
                      key=lambda r: r["h_ms"])
        for key, ls, lab in (("max_pos_m", "-", "max"), ("rms_pos_m", "--", "RMS")):
            h = [r["h_ms"] for r in rows]
            e = [r[key] for r in rows]
            ax[0].loglog(h, e, ls, color=colors.get(alg), marker="o", label=f"{alg}, {lab} |dp|")
            bad = [(r["h_ms"], r[key]) for r in rows if not r["valid"]]
            if bad:
                ax[0].loglog(*zip(*bad), "x", color="r", ms=10, mew=2)
        ed = [r["max_e_d_m"] for r in rows]
        ax[1].loglog([r["h_ms"] for r in rows], ed, "-", color=colors.get(alg), marker="s",
                     label=f"{alg}, max |de_d|")
    for a in ax:
        hh = np.array(config.steps) * 1e3
        lines = a.get_lines()
        if lines:
            y0 = min(np.min(ln.get_ydata()) for ln in lines)
            a.loglog(hh, y0 * hh / hh[0], "k:", lw=1, label="slope 1")
        a.set_xlabel("communication step h [ms]")
        _ms_ticks(a, hh)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_ylabel("position error vs reference [m]")
    ax[1].set_ylabel("e_d error vs reference [m]")
    fig.suptitle(f"{scenario_label(config.scenario)}: convergence over [0, {res.horizon:g}] s "
                 "(red x: run left the funnel)")
    fig.tight_layout()
    files.append(out / "convergence.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    # error sources, log-log
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    fh = [r for r in res.substeps if r["series"].startswith("h =")]
    xs = [r["h_int_ms"] for r in fh if r.get("rk4_part_m")]
    ys = [r["rk4_part_m"] for r in fh if r.get("rk4_part_m")]
    tot = [r.get("max_pos_m", math.nan) for r in fh]
    ax[0].loglog([r["h_int_ms"] for r in fh], tot, "o-", label="total max |dp| vs reference")
    if xs:
        ax[0].loglog(xs, ys, "s-", label="RK4 part: |p(h_int) - p(finest h_int)|")
        xx = np.array(xs)
        if min(ys) >= ROUNDING_LEVEL:
            ax[0].loglog(xx, ys[0] * (xx / xx[0]) ** 4, "k:", lw=1, label="slope 4")
        else:
            ax[0].axhspan(1e-14, ROUNDING_LEVEL, color="0.85", label="rounding level")
    ax[0].set_xlabel("plant RK4 substep h_int [ms]")
    _ms_ticks(ax[0], [r["h_int_ms"] for r in fh])
    ax[0].set_title(f"h = {config.substep_h * 1e3:g} ms fixed", fontsize=10)
    fx = [r for r in res.substeps if r["series"].startswith("h_int =")]
    ax[1].loglog([r["h_ms"] for r in fx], [r.get("max_pos_m", math.nan) for r in fx], "o-",
                 label=f"h_int = {config.h_int_fixed * 1e3:g} ms fixed")
    ax[1].loglog([r["h_ms"] for r in fx], [r.get("max_pos_std_m", math.nan) for r in fx], "x--",
                 label="h_int = min(h, 1 ms)")
    ax[1].set_xlabel("communication step h [ms]")
    _ms_ticks(ax[1], [r["h_ms"] for r in fx])
    ax[1].set_title("h varies (Gauss-Seidel)", fontsize=10)
    for a in ax:
        a.set_ylabel("max position error [m]")
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    files.append(out / "substeps.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    # margins vs h, one panel per scenario
    scens = list(dict.fromkeys(scen for scen, _ in probe_runs))
    fig, axes = plt.subplots(1, len(scens), figsize=(6.5 * len(scens), 4.8), squeeze=False)
    limits = {(r["scenario"], r["algorithm"]): r for r in res.step_limits}
    for ax, scen in zip(axes[0], scens):
        for j, alg in enumerate(config.algorithms):
            probes = probe_runs.get((scen, alg), {})
            color = colors.get(alg, f"C{j}")
            ns = sorted(probes)
            ok = [(n * GRID * 1e3, probes[n].margin) for n in ns if probes[n].holds]
            late = [(n * GRID * 1e3, probes[n].late_margin) for n in ns if probes[n].holds and probes[n].late_margin]
            bad = [n * GRID * 1e3 for n in ns if not probes[n].holds]
            if ok:
                ax.semilogy(*zip(*ok), "o-", color=color, label=f"{alg}: 1 - peak |xi| (whole run)")
            if late:
                ax.semilogy(*zip(*late), "s:", color=color, mfc="none", label=f"{alg}: same, second half")
            if bad:
                ax.semilogy(bad, [1.5e-4 * (1.6 ** j)] * len(bad), "x", color=color, ms=9, mew=2,
                            label=f"{alg}: funnel left (strict stop)")
            lim = limits.get((scenario_label(scen), alg))
            if lim and math.isfinite(lim["h_limit_ms"]):
                ax.axvline(lim["h_limit_ms"], color=color, lw=1, alpha=0.6)
            if lim and math.isfinite(lim.get("linear_limit_ms", math.nan)):
                ax.axvline(lim["linear_limit_ms"], color=color, lw=1, ls="--", alpha=0.6)
        r = refs.get(scen)
        if r is not None and r.peak_xi:
            ax.axhline(1 - max(r.peak_xi.values()), color="k", lw=0.8, ls="--", label="continuous reference")
        ax.set_ylim(1e-4, 1.5)
        ax.set_xlabel("communication step h [ms]")
        ax.set_ylabel("funnel margin 1 - max_i peak |xi_i|")
        ax.set_title(f"{scenario_label(scen)} (T = {limits[(scenario_label(scen), config.algorithms[0])]['T_s']:g} s):"
                     " solid line: largest h held; dashed: linear model", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    files.append(out / "step_limit.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    # paper figures at figure_step
    from auvppc.control import PpcParams

    from .analysis import settling_time
    from .plots import errors_figure

    system, roles = _load(config.scenario, None)
    cp = dict(system.component(roles["controller"]).parameters)
    P = PpcParams(**{k: v for k, v in cp.items() if k != "strict"})
    main_alg = config.algorithms[0]
    main = fig_runs.get(main_alg)
    if main is not None and main.data is not None and ref.error is None:
        n = min(len(main.data), len(ref.time))
        cs = _error_array(main.data[:n], prefix="controller.err.")
        refarr = np.zeros(n, dtype=[("time", "f8"), ("e_d", "f8"), ("e_o", "f8"), ("e_t", "f8")])
        for k, v in (("time", ref.time), ("e_d", ref.e_d), ("e_o", ref.e_o), ("e_t", ref.e_t)):
            refarr[k] = v[:n]
        overlays = [("continuous reference (DOP853, 1e-10)", refarr)]
        for alg in config.algorithms[1:]:
            o = fig_runs.get(alg)
            if o is not None and o.data is not None:
                arr = _error_array(o.data[:n], prefix="")
                overlays.append((f"co-simulation, {alg}" + ("" if o.holds else " (left the funnel)"), arr))
        files.append(errors_figure(cs, out / "errors_1ms.png", cp, steady_from=settling_time(P),
                                   controller="controller",
                                   title=f"{scenario_label(config.scenario)}: co-simulation ({main_alg}, "
                                         f"h = {config.figure_step * 1e3:g} ms) vs continuous reference",
                                   overlays=overlays))
        fig, ax = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
        for alg in config.algorithms:
            c = comparisons.get((alg, config.figure_step))
            if c is None:
                continue
            for a, (key, lab) in zip(ax, (("dp", "|dp| [m]"), ("de_d", "|de_d| [m]"), ("de_o", "|de_o|"),
                                          ("de_t", "|de_t|"))):
                y = np.abs(c[key])
                y = np.where(y > 0, y, np.nan)
                a.semilogy(c["time"], y, lw=0.8, color=colors.get(alg), label=alg)
                a.set_ylabel(lab)
        for a in ax:
            a.grid(True, which="both", alpha=0.3)
        ax[0].legend(fontsize=8)
        ax[-1].set_xlabel("t [s]")
        fig.suptitle(f"{scenario_label(config.scenario)}: |co-simulation - reference| at h = "
                     f"{config.figure_step * 1e3:g} ms (pose-derived errors, same instants)")
        fig.tight_layout()
        files.append(out / "errors_1ms_difference.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    return files


def _error_array(data: np.ndarray, prefix: str) -> np.ndarray:
    """time plus e_d, e_o, e_t from the pose (:func:`cosim_errors`), named ``prefix + e_*``."""
    e = cosim_errors(data)
    arr = np.zeros(len(data), dtype=[("time", "f8")] + [(f"{prefix}{k}", "f8") for k in ("e_d", "e_o", "e_t")])
    arr["time"] = data["time"]
    for k in ("e_d", "e_o", "e_t"):
        arr[f"{prefix}{k}"] = e[k]
    return arr


# --------------------------------------------------------------------------- CLI


def main(args) -> int:
    """``python -m cosim verify``: see :mod:`cosim.cli` for the arguments
    (``scenario``, ``stop_time``, ``out``, ``quick``).  FMUs come from
    ``$COSIM_FMU_DIR`` if set, else ``artifacts/fmus`` (built if missing)."""
    import sys

    from .build import ensure_built
    from .paths import home

    scenario = getattr(args, "scenario", None) or "paper"
    stop = getattr(args, "stop_time", None)
    cfg = StudyConfig.quick_config(scenario, stop) if getattr(args, "quick", False) else \
        StudyConfig(scenario=scenario, stop_time=stop)
    try:
        known = {scenario_file(x).resolve() for x in cfg.limit_scenarios}
        if not cfg.quick and scenario_file(scenario).resolve() not in known:
            cfg = replace(cfg, limit_scenarios=cfg.limit_scenarios + (scenario,))
    except FileNotFoundError as exc:
        print(f"cosim {exc}", file=sys.stderr)
        return 2
    fmu_dir = ensure_built()
    out = Path(getattr(args, "out", None) or (home() / "verification"))

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        res = run_study(cfg, out, fmu_dir=fmu_dir, progress=say)
    except (ValueError, FileNotFoundError) as exc:
        print(f"cosim {exc}", file=sys.stderr)
        return 2
    print("\n".join(_verdict_lines(res)))
    print(f"wall time {res.wall_time:.0f} s; written to {out}: "
          + ", ".join(sorted({p.name for p in res.files})))
    return 0
