"""The AUV project's glue between its scenarios, its FMU build and the generic engine."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Union

from ..engine.export import export_system
from ..engine.system import System, apply_overrides

__all__ = ["ensure_project_fmus", "export"]


def ensure_project_fmus(system: System) -> None:
    """Build the project's FMUs if ``system`` uses them from the project's FMU directory."""
    from . import MODELS, ensure_built
    from .paths import fmu_dir

    home = fmu_dir().resolve()
    for c in system.components:
        if c.is_bare and str(c.fmu) in MODELS and Path(system.resolve_fmu(c)).parent.resolve() == home:
            ensure_built(home)
            return


def export(scenario: Union[str, Path, System], format: str, out_dir: Union[str, Path], *,
           overrides: Mapping[str, Any] | None = None) -> list[Path]:
    """Export a scenario (name, file or :class:`System`) as ``format`` into ``out_dir``.

    Builds the project's FMUs first when the scenario uses them
    (:func:`ensure_project_fmus`).

    Returns
    -------
    list of Path
        The files written, the main one first.
    """
    from .. import scenarios

    if isinstance(scenario, System):
        system = apply_overrides(scenario, overrides) if overrides else scenario
    else:
        system = scenarios.load(scenario, overrides)
    ensure_project_fmus(system)
    return export_system(system, format, out_dir)
