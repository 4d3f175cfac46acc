"""Controllers compared on the same scenario: PPC against the LOS-PID baseline.

``python -m cosim compare SCENARIO [--controllers ppc,los-pid] [--stop-time T] [--out DIR]``
runs the scenario once per controller in the controller's place and writes
``comparison.json``, ``comparison.md``, ``compare_errors.png`` and
``compare_effort.png``; ``--plants perturbed`` runs the perturbed slender
plants instead (``plants.json``, ``plants.md``).

Units: :mod:`.swap` (a controller put in a loaded system's place), :mod:`.runner`
(runs and reports), :mod:`.plants` (the perturbed-plant study, cases of
:mod:`cosim.studies.runner`), :mod:`.cli` (``add_arguments``, ``main``); the figures of
merit are :func:`cosim.analysis.metrics.controller_metrics`.
"""

from ..analysis.metrics import controller_metrics, funnel_rho, tracking_errors
from ..analysis.roles import Roles
from .runner import COMPARISON_FILES, compare, markdown, ppc_params, run_controller, steady_window
from .swap import CONTROLLERS, roles_of, swap_controller

__all__ = ["CONTROLLERS", "COMPARISON_FILES", "Roles", "compare", "controller_metrics", "funnel_rho", "markdown",
           "ppc_params", "roles_of", "run_controller", "steady_window", "swap_controller", "tracking_errors"]
