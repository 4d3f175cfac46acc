"""What every study writes, once: the package versions, strict JSON and Markdown table cells.

A study's row, table or summary goes through these so that verify, campaign,
compare and the ad-hoc studies agree on how a missing value, a non-finite
float or a Boolean looks; the study runner (:mod:`cosim.studies.runner`) and
the CLI's ``summary.json`` use the same ``versions()``.
"""

from __future__ import annotations

import json
import math
import platform
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["VERSIONED", "versions", "json_ready", "write_json", "cell", "markdown_table"]

#: The distributions whose versions decide a run's numbers (recorded in manifests and summaries).
VERSIONED = ("auv-ppc-cosim", "fmpy", "pythonfmu", "numpy", "scipy")


def versions() -> dict[str, str]:
    """Versions of Python and of :data:`VERSIONED` (``"absent"`` for one not installed)."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in VERSIONED:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "absent"
    return out


def json_ready(obj: Any) -> Any:
    """``obj`` as strict JSON can hold it.

    Non-finite floats become None, numpy scalars and arrays Python numbers
    and lists, paths strings, mapping keys strings; anything else is left
    for :func:`json.dumps` to accept or refuse.
    """
    if isinstance(obj, Mapping):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | Path, obj: Any, indent: int = 2) -> None:
    """Write ``obj`` as strict JSON (:func:`json_ready`), atomically."""
    from ..engine.io import write_text

    write_text(path, json.dumps(json_ready(obj), indent=indent, allow_nan=False) + "\n")


def cell(value: Any, spec: str = ".3g") -> str:
    """One Markdown table cell.

    None and NaN are ``-``, Booleans ``yes``/``no``, integers under a ``g``
    spec whole, other numbers formatted with the format ``spec`` (``"s"``:
    as text), anything else as text; a ``|`` inside is escaped so that it
    cannot split the cell.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)) and spec.endswith("g"):  # a count or an index: whole
        return str(value)
    if spec != "s" and isinstance(value, (int, float, np.integer, np.floating)):
        return format(value, spec)
    return str(value).replace("|", "\\|")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table: the ``header`` line, the rule, one line per row of cells (no final newline)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
