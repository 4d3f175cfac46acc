"""One self-contained ``report.html`` per run, comparison or campaign folder: plotly.js inline, no
network request, series decimated above :data:`MAX_POINTS` points (see README, "Reports").

:func:`write_report` writes it for a folder (the kind is told by the files in it);
:func:`report_beside` is the hook the commands call after their outputs are written: a failure logs a
warning and never fails the command.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Iterable, Mapping

from .page import MAX_POINTS, decimate

log = logging.getLogger("cosim.report")

__all__ = ["MAX_POINTS", "REPORT_FILE", "ReportError", "decimate", "kind_of", "write_report", "report_beside",
           "write_messages"]

#: The file written into the folder.
REPORT_FILE = "report.html"


class ReportError(ValueError):
    """A folder that is no run, comparison or campaign folder (the message names what is missing)."""


def kind_of(folder: Path) -> str:
    """``"comparison"``, ``"campaign"`` or ``"run"``: what the files in ``folder`` make it.

    Raises
    ------
    ReportError
        Naming the folder and the files each kind needs.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such directory; give a run, comparison or campaign folder")
    if (folder / "comparison.json").is_file():
        return "comparison"
    if (folder / "summary.json").is_file() and any(
            (folder / n).exists() for n in ("rows", "campaign.parquet", "campaign.csv")):
        return "campaign"
    if (folder / "results.csv").is_file() and (folder / "system.toml").is_file():
        return "run"
    raise ReportError(f"{folder}: not a run (results.csv and system.toml), comparison (comparison.json) or "
                      f"campaign folder (summary.json and campaign.csv); run 'python -m cosim run|compare|campaign' "
                      f"with --out {folder} first")


def write_messages(folder: Path, messages: Mapping[str, Iterable[Any]]) -> Path:
    """``messages.json``: the FMU log of a run, ``{"messages": [{component, status, category, message}]}``.

    ``messages`` maps a component to its :class:`cosim.engine.errors.LogMessage` items.
    """
    from ..engine.errors import status_name
    from ..engine.io import write_text

    out = []
    for comp, items in messages.items():
        for m in items:
            out.append({"component": comp, "status": status_name(m.status), "category": m.category,
                        "message": m.message})
    return write_text(Path(folder) / "messages.json", json.dumps({"messages": out}, indent=1) + "\n")


def write_report(folder: Path | str, data: Any = None) -> Path:
    """Write ``<folder>/report.html`` for the run, comparison or campaign in ``folder``; return its path.

    ``data``: for a run folder, the recording its ``results.csv`` was written from (the page is
    then drawn from it, not from the file read back; :func:`~.run_page.run_page`)."""
    from ..engine.io import write_text

    folder = Path(folder)
    kind = kind_of(folder)
    if kind == "comparison":
        from .compare_page import compare_page

        text = compare_page(folder)
    elif kind == "campaign":
        from .campaign_page import campaign_page

        text = campaign_page(folder)
    else:
        from .run_page import run_page

        text = run_page(folder, data=data)
    return write_text(folder / REPORT_FILE, text)


def report_beside(folder: Path | str, messages: Mapping[str, Iterable[Any]] | None = None,
                  data: Any = None) -> Path | None:
    """The commands' hook: ``messages.json`` (if given) and ``report.html`` in ``folder``
    (``data``: a run's recording, as :func:`write_report` takes it).

    Any failure is logged as a warning and None returned: a report never fails or loses a run.
    """
    try:
        if messages is not None:
            write_messages(Path(folder), messages)
        return write_report(folder, data)
    except Exception as exc:  # the outputs are written already; the page is a view of them
        log.warning("report.html not written in %s: %s: %s", folder, type(exc).__name__, exc)
        return None
