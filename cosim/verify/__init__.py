"""Verification of the co-simulation against the continuous-time reference.

``python -m cosim verify [SCENARIO] [--stop-time T] [--out DIR] [--quick]``
runs three studies and writes CSV and Markdown tables and figures to ``DIR``
(default ``artifacts/verification``).  The oracle is :mod:`cosim.oracles.reference`,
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
   reference overlaid (:func:`cosim.analysis.plots.errors_figure`) and their
   difference on a log scale.

Timing of the outputs.  The controller's ``err.*`` outputs recorded at t_k
were computed inside ``doStep(t_{k-1}, h)`` from the state at t_{k-1}: they
lag the recorded time by one step (an O(h) offset that is bookkeeping, not
simulation error).  The studies therefore compute e_d, e_o, e_t from the
recorded pose and desired position at t_k, eqs. (11)-(14).

The runs are independent, so they go to :data:`WORKERS` worker processes of
the shared pool (:mod:`cosim.studies.pool`: priorities, and a worker crash becomes a
failed run of that task, not the end of the study); each worker extracts
the FMUs once.  A funnel exit is read from recorded data (:mod:`cosim.analysis.exits`),
never from the controller's log text.

Modules: :mod:`.runs` (configuration, one run, the reference, comparisons,
the step-limit search, the linear model), :mod:`.study` (the scheduler and
:func:`run_study`), :mod:`.report` (tables and figures).  The default study
(T = 200 s, the paper's full horizon) took 5 min 36 s on the project's
2-core machine when it was nearly idle, and 9 min 23 s while other processes
kept its load average at 3 to 4; ``--quick`` takes about 15 s
(docs/verification.md).
"""

from __future__ import annotations


from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .report import FigureInputs, figures, markdown_table, write_tables, _verdict_lines
from .runs import (ALGORITHMS, FINDINGS_HORIZON, FINDINGS_LIMITS, GRID, H_INT_MAX, LIMIT_SCENARIOS, QUICK_STEPS,
                   RECORD_INTERVAL, ROUNDING_LEVEL, STEPS, WORKERS, ReferenceData, RunOutcome, RunSpec,
                   StepLimitSearch, StudyConfig, compare_to_reference, cosim_errors, execute, linear_step_limit,
                   observed_order, pairwise_orders, reference_data, reference_parameters, scenario_file,
                   scenario_label)
from .study import StudyResult, run_study

__all__ = [
    "STEPS", "QUICK_STEPS", "ALGORITHMS", "LIMIT_SCENARIOS", "GRID", "H_INT_MAX", "WORKERS",
    "StudyConfig", "RunSpec", "RunOutcome", "ReferenceData", "StepLimitSearch", "StudyResult", "FigureInputs",
    "scenario_file", "execute", "reference_data", "compare_to_reference", "observed_order",
    "pairwise_orders", "run_study", "main", "figures", "markdown_table", "write_tables", "cosim_errors",
    "linear_step_limit", "reference_parameters", "scenario_label", "FINDINGS_HORIZON", "FINDINGS_LIMITS",
    "RECORD_INTERVAL", "ROUNDING_LEVEL",
]


def main(args) -> int:
    """``python -m cosim verify``: see :mod:`cosim.cli` for the arguments
    (``scenario``, ``stop_time``, ``out``, ``quick``).  FMUs come from
    ``$COSIM_FMU_DIR`` if set, else ``artifacts/fmus`` (built if missing)."""
    import sys

    from ..build import ensure_built
    from ..build.paths import home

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
    from ..engine.io import DirectoryLock, check_writable
    from ..usage import Interrupted, raise_on_signals

    out = Path(getattr(args, "out", None) or (home() / "verification"))
    check_writable(out, ("summary.json", "summary.md"))

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        with DirectoryLock(out, f"cosim verify {scenario}"), raise_on_signals():
            fmu_dir = ensure_built()
            res = run_study(cfg, out, fmu_dir=fmu_dir, progress=say)
    except (ValueError, FileNotFoundError) as exc:
        print(f"cosim {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"cosim verify: interrupted by {exc.reason}; the finished runs are in {out / 'summary.json'} "
              f"(marked interrupted; no tables)", file=sys.stderr)
        return exc.status
    print("\n".join(_verdict_lines(res)))
    print(f"wall time {res.wall_time:.0f} s; written to {out}: "
          + ", ".join(sorted({p.name for p in res.files})))
    return 0
