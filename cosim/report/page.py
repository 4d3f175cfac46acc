"""The parts every report page shares: the HTML skeleton with plotly.js inline, escaping, tables,
data embedded as JSON, and the min/max-preserving decimation that bounds a page's size."""

from __future__ import annotations

import html
import json
import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

__all__ = ["MAX_POINTS", "decimate", "kept_samples", "esc", "fmt", "nums", "table", "page", "series"]

#: Points per plotted series above which a series is decimated (min/max per bucket, so that peaks
#: and funnel exits survive).  2,000 points is far more than a plot is wide in pixels, and keeps
#: the paper run's page (64 series of 20,001 rows) at 6.7 MB, 4.8 MB of which is plotly.js (plotly 7.2).
MAX_POINTS = 2000


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to at most ``max_points`` samples, keeping each bucket's min and max.

    The samples are cut into ``max_points // 2`` buckets of consecutive indices; each bucket keeps
    its smallest and largest ``y`` (in time order), and the first and last samples are always kept.
    A series of ``max_points`` samples or fewer is returned as it is.

    Parameters
    ----------
    t, y : ndarray, shape (n,)
        Time [s] and values.
    max_points : int
        The bound (>= 4).

    Returns
    -------
    (ndarray, ndarray)
        The kept times and values, in time order.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    idx = kept_samples(y, max_points)
    return (t, y) if idx is None else (t[idx], y[idx])


def kept_samples(y: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray | None:
    """The indices :func:`decimate` keeps of ``y``, in order; None if it keeps every sample."""
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n <= max_points:
        return None
    buckets = max(2, max_points // 2)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    starts = edges[:-1][edges[1:] > edges[:-1]]   # the non-empty buckets
    finite = np.where(np.isfinite(y), y, 0.0)
    # per bucket, the first index of its minimum and of its maximum (np.argmin's and np.argmax's
    # choice), for all buckets at once: a Python loop over the buckets cost 64 series x 1,000
    # buckets x 2 calls per report page
    bucket = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, n)))
    keep = [np.array([0, n - 1])]
    for extreme in (np.minimum, np.maximum):
        hit = np.flatnonzero(finite == extreme.reduceat(finite, starts)[bucket])
        first = np.flatnonzero(np.diff(bucket[hit], prepend=-1))
        keep.append(hit[first])
    return np.unique(np.concatenate(keep))


def nums(values: Iterable[float]) -> list[float | None]:
    """Each of ``values`` (Python floats) with 7 significant digits for JSON, None for NaN or inf
    (a gap in the plot); one comprehension: a report formats about 240,000 of them."""
    isfinite = math.isfinite
    return [float(f"{x:.7g}") if isfinite(x) else None for x in values]


def series(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS,
           t_nums: Sequence[float | None] | None = None) -> dict[str, Any]:
    """``{"t": [...], "y": [...], "n": samples recorded, "decimated": bool}`` of one series.

    ``t_nums``, if given, is :func:`nums` of all of ``t``: the series of one recording share their
    time column, which is then formatted once instead of once per series."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    idx = kept_samples(y, max_points)
    if idx is None:
        tt = list(t_nums) if t_nums is not None else nums(t.tolist())
        yy = nums(y.tolist())
    else:
        tt = [t_nums[i] for i in idx.tolist()] if t_nums is not None else nums(t[idx].tolist())
        yy = nums(y[idx].tolist())
    return {"t": tt, "y": yy, "n": int(len(t)), "decimated": bool(len(tt) < len(t))}


def esc(x: Any) -> str:
    """HTML-escaped text of ``x``."""
    return html.escape(str(x), quote=True)


def fmt(v: Any, spec: str = ".4g") -> str:
    """A table cell: '-' for None, yes/no for booleans, numbers by ``spec``."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "-" if not math.isfinite(float(v)) else format(float(v), spec)
    return str(v)


def table(header: Sequence[str], rows: Iterable[Sequence[Any]], cls: str = "", attrs: str = "") -> str:
    """An HTML table; cells are escaped (pass ``markup(...)`` strings to keep HTML)."""
    out = [f'<table class="{esc(cls)}" {attrs}><thead><tr>']
    out += [f"<th>{esc(h)}</th>" for h in header]
    out.append("</tr></thead><tbody>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{c if isinstance(c, Markup) else esc(fmt(c))}</td>" for c in r) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


class Markup(str):
    """Text that is HTML already (not escaped again by :func:`table`)."""


def data_script(name: str, obj: Any) -> str:
    """``<script>`` defining ``window.<name>`` as ``obj`` (JSON; ``</`` escaped so it cannot close the tag)."""
    text = json.dumps(obj, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")
    return f"<script>window.{name} = {text};</script>"


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0;color:#1b1b1b;background:#fafafa}
header{background:#17324d;color:#fff;padding:14px 24px}
header h1{margin:0;font-size:20px} header p{margin:4px 0 0;font-size:13px;opacity:.85}
main{padding:8px 24px 40px;max-width:1400px}
section{background:#fff;border:1px solid #ddd;border-radius:6px;padding:10px 16px;margin:14px 0}
h2{font-size:16px;margin:6px 0 10px}
table{border-collapse:collapse;font-size:13px;margin:6px 0}
th,td{border:1px solid #ddd;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#eef2f6} table.sortable th{cursor:pointer;user-select:none}
td.ok{color:#0a6b2b;font-weight:600} td.bad{color:#a4161a;font-weight:600}
code,pre{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:12px}
pre{background:#f3f3f3;padding:8px;overflow-x:auto;white-space:pre-wrap}
.note{font-size:12px;color:#555} .plot{width:100%;height:420px} .small{height:340px}
.row{display:flex;flex-wrap:wrap;gap:12px} .row>div{flex:1 1 480px}
label{font-size:13px} select{font-size:13px;max-width:420px}
.log{max-height:300px;overflow-y:auto}
"""

_SORT_JS = """
function cosimSortable(tbl){
  tbl.querySelectorAll('th').forEach(function(th,i){
    th.addEventListener('click',function(){
      var body=tbl.tBodies[0], rows=Array.from(body.rows), asc=th.dataset.dir!=='asc';
      tbl.querySelectorAll('th').forEach(function(h){h.dataset.dir='';});
      th.dataset.dir=asc?'asc':'desc';
      rows.sort(function(a,b){
        var x=a.cells[i].textContent, y=b.cells[i].textContent, fx=parseFloat(x), fy=parseFloat(y);
        var c=(!isNaN(fx)&&!isNaN(fy))?fx-fy:x.localeCompare(y);
        return asc?c:-c;});
      rows.forEach(function(r){body.appendChild(r);});
    });
  });
}
document.querySelectorAll('table.sortable').forEach(cosimSortable);
"""


def plotly_js() -> str:
    """plotly.js of the installed ``plotly`` package, to be inlined (no network request)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def page(title: str, subtitle: str, body: str, data: Mapping[str, Any], script: str) -> str:
    """A whole self-contained page: styles, plotly.js, ``window.REPORT = data``, ``body`` and ``script``."""
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width,initial-scale=1\"><title>{esc(title)}</title>"
            f"<style>{_CSS}</style><script>{plotly_js()}</script></head><body>"
            f"<header><h1>{esc(title)}</h1><p>{esc(subtitle)}</p></header><main>{body}</main>"
            f"{data_script('REPORT', data)}<script>{_SORT_JS}\n{script}</script></body></html>\n")
