"""The one study runner: a case, its run on the pool, one outcome word, then the study's row.

A study (verification, a campaign, a comparison, an ad-hoc study) is a list
of :class:`Case` objects, one worker function that turns a case into a row
(it calls :func:`execute` and reduces the :class:`Run` with the figures of
:mod:`cosim.analysis.metrics`), and :func:`run_cases`, which runs them on
:class:`cosim.studies.pool.Pool` (priorities, crash retry, workers that die
with the parent).  Every run ends in one :class:`Outcome`; the words the
studies used before, and the campaign table still writes, are mapped in
:mod:`cosim.studies.outcome`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from ..analysis.exits import is_strict_exit
from ..analysis.metrics import own_funnel
from ..analysis.roles import Roles, loop_roles
from .outcome import CAMPAIGN_WORDS, Outcome
from .pool import Crash, Failure, Pool

__all__ = ["Outcome", "CAMPAIGN_WORDS", "Case", "Run", "classify", "execute", "run_cases", "refused",
           "worker_logging", "one_line"]


@dataclass(frozen=True)
class Case:
    """One run of a study: what to load, what to change, what to record, and its id.

    Parameters
    ----------
    id
        The case's key (a run index, a label, a tuple); it is the pool's task key.
    scenario
        A built-in scenario name or a TOML path, loaded with ``overrides``
        (:func:`cosim.scenarios.load`); or
    system
        a loaded :class:`cosim.engine.system.System`, to which ``overrides``
        are applied (:func:`cosim.engine.system.apply_overrides`).
    overrides
        ``{"component.parameter": value, "system.step": ..., "recording.*": ...}``.
    record
        Recording patterns replacing the system's (None: keep them).
    record_interval
        Recording interval [s], rounded to a whole number (>= 1) of steps
        (0: every step; None: keep the system's).
    fmu_dir
        Where bare FMU names of ``scenario`` resolve (None: the project's).
    out_dir
        If given, the master writes ``results.csv`` and ``system.toml`` there.
    priority
        Lower starts first on the pool.
    extra
        What the study's worker function needs besides the run (labels, a
        steady-state window, ...); the runner does not read it.
    halt
        A :class:`cosim.engine.master.Halt` the run looks at before every step
        (a command's signal handler requests it); None: none.
    """

    id: Any
    scenario: str | Path | None = None
    system: Any = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    record: tuple[str, ...] | None = None
    record_interval: float | None = None
    fmu_dir: str | Path | None = None
    out_dir: str | Path | None = None
    priority: float = 0.0
    extra: Mapping[str, Any] = field(default_factory=dict)
    halt: Any = field(default=None, compare=False)

    def load(self):
        """The system this case runs (raises what loading or an override raises)."""
        if (self.scenario is None) == (self.system is None):
            raise ValueError(f"case {self.id!r}: give exactly one of scenario and system")
        if self.system is not None:
            from ..engine.system import apply_overrides

            system = apply_overrides(self.system, dict(self.overrides)) if self.overrides else self.system
        else:
            from .. import scenarios

            system = scenarios.load(self.scenario, dict(self.overrides),
                                    fmu_dir=None if self.fmu_dir is None else str(self.fmu_dir))
        changes: dict[str, Any] = {}
        if self.record_interval is not None:
            changes["output_interval"] = max(1, int(round(self.record_interval / system.step))) * system.step
        if self.record is not None:
            changes["record"] = tuple(self.record)
        return system.replace(**changes) if changes else system


@dataclass
class Run:
    """What one case produced (in the worker; a study reduces it to its row).

    Attributes
    ----------
    case, outcome
        The case and how it ended.
    system, roles
        The system as run and its roles (None if it never loaded).
    result
        The master's :class:`Result` (possibly partial), or None.
    data
        The recording (possibly partial; empty, with a ``time`` column, if none).
    error
        The exception that ended the run (a :class:`CosimError`, a refused
        description, a bug), or None.
    wall_time
        Wall time of the master's run [s] (0 if it never started).
    steps
        Macro-steps taken.
    """

    case: Case
    outcome: Outcome
    system: Any
    roles: Roles | None
    result: Any
    data: np.ndarray
    error: BaseException | None
    wall_time: float
    steps: int
    pid: int = field(default_factory=os.getpid)

    @property
    def reached_stop(self) -> bool:
        """The run went to its stop time (completed, or a non-strict funnel exit)."""
        return self.error is None and self.outcome in (Outcome.COMPLETED, Outcome.FUNNEL_EXIT)

    @property
    def message(self) -> str | None:
        """The error's text, or None."""
        return None if self.error is None else str(self.error)


_EMPTY = np.zeros(0, dtype=[("time", np.float64)])


def classify(error: BaseException | None, steps: int, data: np.ndarray, controller: str) -> Outcome:
    """The :class:`Outcome` of a run that loaded (see the table of :class:`Outcome`).

    ``error`` is what :func:`cosim.engine.master.run` raised (None: it
    returned); ``steps`` the macro-steps taken; ``data`` the recording;
    ``controller`` the controller's instance name (its own ``xi_peak.*`` and
    ``funnel.violations`` decide a funnel exit of a run that completed).
    """
    from ..engine.errors import CosimError

    if error is None:
        peaks, violations = own_funnel(data, controller)
        worst = max(peaks.values(), key=lambda v: v if np.isfinite(v) else np.inf) if peaks else None
        left = (violations or 0) > 0 or (worst is not None and worst >= 1.0)
        return Outcome.FUNNEL_EXIT if left else Outcome.COMPLETED
    if isinstance(error, CosimError):
        if error.call != "fmi2DoStep" and steps == 0:
            return Outcome.INIT_FAILURE
        if is_strict_exit(error, controller):
            return Outcome.FUNNEL_EXIT
        return Outcome.FMU_FAILURE
    return Outcome.ERROR


def refused(exc: BaseException) -> Outcome:
    """The outcome of a case whose loading raised ``exc``: ``invalid`` for a refused
    system description, ``error`` for anything else."""
    from ..engine.errors import SystemDescriptionError

    return Outcome.INVALID if isinstance(exc, SystemDescriptionError) else Outcome.ERROR


def execute(case: Case, prepare: Callable[[Any], Any] | None = None, controller: str | None = None) -> Run:
    """Load, run and classify one case in this process; never raises for a failing run.

    ``prepare`` (optional) turns the loaded system into the one to run (the
    comparison puts another controller in its place); what it raises counts
    as the loading's.  ``controller``: the controller's instance name, if
    not the one :func:`cosim.analysis.roles.loop_roles` finds.
    """
    from ..engine.errors import CosimError, SystemDescriptionError
    from ..engine.master import batch_call_timeout, run

    try:
        system = case.load()
        if prepare is not None:
            system = prepare(system)
        roles = loop_roles(system, controller)
    except SystemDescriptionError as exc:
        return Run(case, Outcome.INVALID, None, None, None, _EMPTY, exc, 0.0, 0)
    except Exception as exc:  # a study's case that cannot load: an outcome, not a lost study
        return Run(case, Outcome.ERROR, None, None, None, _EMPTY, exc, 0.0, 0)
    t0 = time.perf_counter()
    error: BaseException | None = None
    try:
        result = run(system, out_dir=None if case.out_dir is None else Path(case.out_dir), halt=case.halt,
                     call_timeout=batch_call_timeout())
    except CosimError as exc:
        result, error = exc.result, exc
    except SystemDescriptionError as exc:  # refused by the master's resolution, before any FMU
        return Run(case, Outcome.INVALID, system, roles, None, _EMPTY, exc, time.perf_counter() - t0, 0)
    except Exception as exc:  # a bug below the study: keep it with the case
        result, error = None, exc
    wall = time.perf_counter() - t0
    # the outputs read after the last step too: verdicts never depend on the recording interval
    data = result.with_final() if result is not None else _EMPTY
    steps = int(result.steps) if result is not None else 0
    return Run(case, classify(error, steps, data, roles.controller), system, roles, result, data, error, wall,
               steps)


def run_cases(cases: Iterable[Case], work: Callable[[Case], Any], workers: int,
              failed: Callable[[Case, Outcome, str], Any], *, on_row: Callable[[Any], None] | None = None,
              initializer: Callable | None = None, retries: int = 1) -> list[Any]:
    """Run ``work(case)`` for every case on the pool; the rows in case order.

    Parameters
    ----------
    cases
        The cases (each ``id`` unique).
    work
        An importable function ``case -> row`` (it runs in a spawned worker).
    workers
        Worker processes (>= 1).
    failed
        ``failed(case, outcome, message) -> row`` for a case whose worker
        died twice (:attr:`Outcome.CRASHED`) or whose ``work`` raised
        (:attr:`Outcome.ERROR`, the message with its traceback).
    on_row
        Called with each row as it finishes (in finishing order).
    initializer, retries
        As :class:`cosim.studies.pool.Pool`.

    Leaving by an exception (an interruption) terminates the workers; the
    rows already passed to ``on_row`` are the study's to keep.
    """
    cases = list(cases)
    by_id = {c.id: c for c in cases}
    if len(by_id) != len(cases):
        raise ValueError("run_cases: case ids must be unique")
    rows: dict[Any, Any] = {}
    with Pool(workers, initializer=initializer, retries=retries) as pool:
        for c in cases:
            pool.submit(c.id, work, (c,), priority=c.priority)
        for key, value in pool.results():
            if isinstance(value, Crash):
                value = failed(by_id[key], Outcome.CRASHED, f"{value} (the second time in a fresh worker)")
            elif isinstance(value, Failure):
                value = failed(by_id[key], Outcome.ERROR, f"{value}\n{value.traceback}")
            rows[key] = value
            if on_row is not None:
                on_row(value)
    return [rows[c.id] for c in cases]


def worker_logging() -> None:
    """Pool initializer: warnings and errors of the workers on their stderr."""
    import logging

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")


def one_line(message: Any, limit: int | None = None) -> str:
    """``message`` on one line (its non-blank lines joined by `` | ``), cut at ``limit`` characters."""
    text = " | ".join(line.strip() for line in str(message).splitlines() if line.strip())
    return text if limit is None or len(text) <= limit else text[:limit] + " ..."
