"""Writers of the check report: ``report.json``, ``report.md`` and the
terminal table (one row per check, one column per FMU)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .registry import FAIL, NA, PASS, SKIPPED
from .runner import Report

__all__ = ["write_reports", "table", "markdown"]

_MARK = {PASS: "pass", FAIL: "FAIL", SKIPPED: "skipped", NA: "n/a"}


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def _cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def markdown(report: Report) -> str:
    """``report.md``: per FMU, one row per check with status, evidence, FMI call and clause."""
    lines = ["# FMU compliance report", ""]
    j = report.to_json()
    if getattr(report, "interrupted", None):
        lines += [f"**Interrupted by {report.interrupted}**: only the checks that finished are listed.", ""]
    lines.append(f"Checked {len(report.fmus)} FMU(s) in {report.seconds:.1f} s: " +
                 ", ".join(f"{n} {s}" for s, n in j["counts"].items()) + f"; exit status {report.exit_status}.")
    lines.append("")
    for f in report.fmus:
        lines.append(f"## {f.model or Path(f.fmu).name}")
        lines.append("")
        lines.append(f"`{f.fmu}`")
        lines.append("")
        if f.error:
            lines += [f"**Cannot be read:** {_cell(f.error)}", ""]
            continue
        e = f.experiment
        lines.append(f"Experiment: t = {e['start']:g} to {e['stop']:g} s, step {e['step']:g} s"
                     + (f" ({e['note']})" if e.get("note") else "") + ".")
        lines += ["", "| check | status | evidence | FMI call | clause |", "|---|---|---|---|---|"]
        for c, o in f.results:
            ev = o.evidence + (f" *Note: {o.note}*" if o.note else "")
            lines.append(f"| `{c.id}` | {_MARK[o.status]} | {_cell(ev)} | {_cell(o.call)} | {_cell(c.clause)} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def table(report: Report, width: int = 110) -> str:
    """The terminal table: checks down, FMUs across; then the evidence of every failure."""
    names = [f.model or Path(f.fmu).stem for f in report.fmus]
    ids = []
    for f in report.fmus:
        for c, _ in f.results:
            if c.id not in ids:
                ids.append(c.id)
    ids.sort()
    w0 = max([len(i) for i in ids] + [5])
    cols = [max(len(n), 7) for n in names]
    out = ["check".ljust(w0) + "  " + "  ".join(n.ljust(w) for n, w in zip(names, cols))]
    for i in ids:
        row = []
        for f, w in zip(report.fmus, cols):
            st = next((o.status for c, o in f.results if c.id == i), None)
            row.append((_MARK[st] if st else ("unread" if f.error else "-")).ljust(w))
        out.append(i.ljust(w0) + "  " + "  ".join(row))
    for f, n in zip(report.fmus, names):
        if f.error:
            out.append(f"{n}: cannot be read: {f.error}")
        for c, o in f.results:
            if o.status == FAIL:
                text = f"{n} {c.id}: {o.evidence}"
                out.append(text if len(text) <= 3 * width else text[:3 * width - 3] + "...")
    return "\n".join(out)


def write_reports(report: Report, out: str | Path) -> tuple[Path, Path]:
    """Write ``report.json`` and ``report.md`` into ``out`` (created), each atomically."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pj, pm = out / "report.json", out / "report.md"
    _atomic_write(pj, json.dumps(report.to_json(), indent=1))
    _atomic_write(pm, markdown(report))
    return pj, pm
