"""``cosim.engine.check``: an FMI 2.0 co-simulation compliance checker for
anyone's FMUs (``python -m cosim check FMU ...``).

The checklist is data (:data:`REGISTRY`: :class:`Check` objects with a stable
id, a title, the FMI 2.0.4 clause they test and an applicability predicate):

- static (model description only, in this process): ``static.validate``,
  ``static.units``, ``static.variables``, ``static.structure``;
- dynamic, each in its own child process, where a crash is a failed check
  with its signal: ``structure.feedthrough`` (ModelStructure honesty, probed
  by perturbing inputs), ``sequence.*`` (calls out of order, one case per
  check), ``run.start_values``, ``run.stop_time``, ``instances.two``,
  ``reset.rerun``, ``state.get_set``, ``state.serialize``, ``steps.variable``,
  ``robust.nonfinite_inputs``, ``memory.lifecycles`` and, with ``--ref``,
  ``crosscheck.reference``.

Library use::

    from cosim.engine.check import Options, check_fmus, write_reports
    report = check_fmus(["My.fmu"], Options(stop_time=1.0, step=0.01))
    report.exit_status            # 0 all pass, 1 a check failed, 2 unreadable
    write_reports(report, "out")  # report.json, report.md

It imports nothing of the AUV project (``tests/test_layers.py``).
"""

from . import dynamic, sequence, static  # noqa: F401  (register the checks)
from .cli import add_arguments, main
from .model import FmuUnreadable, Options
from .registry import FAIL, NA, PASS, REGISTRY, SKIPPED, STATUSES, Check, Outcome, select
from .report import markdown, table, write_reports
from .runner import FmuReport, OptionsError, Report, check_fmus

__all__ = ["Check", "Outcome", "Options", "Report", "FmuReport", "REGISTRY", "STATUSES", "PASS", "FAIL", "SKIPPED",
           "NA", "FmuUnreadable", "OptionsError", "check_fmus", "select", "write_reports", "markdown", "table",
           "add_arguments", "main"]
