"""The report page of a campaign folder (its rows and ``summary.json``): the table of runs, sortable
and filtered by outcome; each perturbed parameter against peak |xi| and margin, the hover naming the
run and its ``--replay`` command; the outcome fractions with their Wilson intervals; the worst runs."""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path
from typing import Any, Mapping

from .page import Markup, esc, fmt, page, table

__all__ = ["campaign_page", "read_campaign_rows", "replay_command"]

#: Columns of the table of runs besides the perturbed parameters (in this order, when present).
TABLE_COLUMNS = ("run", "class", "outcome", "peak_max", "margin", "worst_channel", "first_exit_t",
                 "first_exit_channels", "e_d_final", "t_end", "wall_s")


def read_campaign_rows(folder: Path) -> list[dict[str, Any]]:
    """The finished rows of a campaign folder: ``rows/`` part files, else campaign.parquet, else campaign.csv."""
    from ..campaign.report import read_rows
    from ..campaign.store import read_parquet_rows

    parts = sorted((folder / "rows").glob("run-*.parquet")) if (folder / "rows").is_dir() else []
    if parts:
        return sorted((read_parquet_rows(p)[0] for p in parts), key=lambda r: r["run"])
    if (folder / "campaign.parquet").exists():
        return read_parquet_rows(folder / "campaign.parquet")
    return read_rows(folder / "campaign.csv")


def _spec_argument(spec: Mapping[str, Any]) -> tuple[str, str | None]:
    """The ``--spec`` argument of a campaign (its built-in name or its file) and that spec's own scenario."""
    from ..campaign.spec import BUILTIN_SPECS, load_spec

    src = str(spec.get("source") or "")
    arg = str(spec.get("name")) if spec.get("name") in BUILTIN_SPECS and src.startswith("built-in") else src
    try:
        own = load_spec(arg).scenario
    except Exception:  # a spec file moved or removed since: the command still names it
        own = None
    return arg, own


def replay_command(spec: Mapping[str, Any], folder: Path, run: int, spec_arg: tuple[str, str | None] | None = None) -> str:
    """The command that re-simulates run ``run`` alone (``python -m cosim campaign ... --replay N``),
    with the spec options the campaign was run with (``summary.json``'s ``spec``)."""
    arg, own = spec_arg or _spec_argument(spec)
    parts = ["python", "-m", "cosim", "campaign", "--spec", arg]
    if spec.get("scenario") and spec["scenario"] != own:  # the scenario was given on the command line
        parts.append(str(spec["scenario"]))
    if spec.get("runs") is not None and spec.get("sampling") != "grid":
        parts += ["--runs", str(spec["runs"])]
    if spec.get("seed") is not None:
        parts += ["--seed", str(spec["seed"])]
    if spec.get("stop_time") is not None:
        parts += ["--stop-time", f"{spec['stop_time']:g}"]
    parts += ["--out", str(folder), "--replay", str(run)]
    return " ".join(shlex.quote(p) for p in parts)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "item"):
        return _jsonable(v.item())
    return v


def campaign_page(folder: Path) -> str:
    """The HTML of the report page of the campaign in ``folder``."""
    folder = Path(folder)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    rows = read_campaign_rows(folder)
    spec = summary.get("spec") or {}
    sarg = _spec_argument(spec)
    pcols = []
    for r in rows[:1]:
        known = set(TABLE_COLUMNS) | {"steps", "setup_s", "pid", "error", "violations", "first_exit_source",
                                      "ss_from", "e_d_min", "e_d_max", "max_abs_p", "max_abs_u", "max_abs_v",
                                      "max_abs_w"}
        pcols = [k for k in r if k not in known and not k.startswith("peak_") and not k.startswith("redraws_")
                 and isinstance(r[k], (int, float)) and not isinstance(r[k], bool)]
    cols = [c for c in TABLE_COLUMNS if rows and c in rows[0]] + pcols
    outcomes = sorted({r.get("outcome") or "-" for r in rows})
    body_rows = []
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c)
            cells.append(f"<td>{esc(fmt(v))}</td>")
        body_rows.append(f'<tr data-outcome="{esc(r.get("outcome") or "-")}" data-run="{int(r["run"])}">'
                         + "".join(cells) + "</tr>")
    runs_table = ('<table id="runs-table" class="sortable"><thead><tr>' + "".join(f"<th>{esc(c)}</th>" for c in cols)
                  + "</tr></thead><tbody>" + "".join(body_rows) + "</tbody></table>")
    filt = ('<label for="outcome-filter">Outcome: </label><select id="outcome-filter"><option value="">all</option>'
            + "".join(f'<option value="{esc(o)}">{esc(o)} ({sum(1 for r in rows if (r.get("outcome") or "-") == o)})'
                      f"</option>" for o in outcomes) + '</select> <span id="shown-count" class="note"></span>')
    frac_rows = []
    for group, d in (summary.get("fractions") or {}).items():
        for o, f in d.items():
            if not f or not f.get("n") or not f.get("k") and o not in ("pass", "pass_of_started"):
                continue
            ci = f.get("wilson95")
            frac_rows.append([group, o, f"{f['k']} / {f['n']}", f.get("fraction"),
                              f"[{fmt(ci[0], '.3f')}, {fmt(ci[1], '.3f')}]" if ci else "-"])
    fractions = table(["runs", "outcome", "k / n", "fraction", "95 % Wilson interval"], frac_rows,
                      attrs='id="wilson-table"')
    worst = summary.get("worst_runs") or []
    wcols = [c for c in ("run", "class", "outcome", "peak_max", "margin", "worst_channel", "first_exit_t",
                         "first_exit_channels") if worst and c in worst[0]]
    worst_table = table(wcols + ["replay"], [[w.get(c) for c in wcols]
                                            + [Markup(f"<code>{esc(replay_command(spec, folder, int(w['run']), sarg))}</code>")]
                                            for w in worst], attrs='id="worst-table"')
    points = [{"run": int(r["run"]), "outcome": r.get("outcome"), "peak": _jsonable(r.get("peak_max")),
               "margin": _jsonable(r.get("margin")), "params": {p: _jsonable(r.get(p)) for p in pcols},
               "replay": replay_command(spec, folder, int(r["run"]), sarg)} for r in rows]
    options = "".join(f'<option value="{esc(p)}">{esc(p)}</option>' for p in pcols)
    body = [f'<section><h2>Outcomes and their 95 % Wilson intervals</h2>{fractions}'
            f'<p class="note">{esc(summary.get("note", ""))}; the interval is Wilson\'s score interval '
            '(E. B. Wilson 1927).</p></section>',
            '<section><h2>Perturbed parameters against peak |xi| and margin</h2>'
            f'<label for="param-select">Parameter: </label><select id="param-select">{options}</select>'
            '<div class="row"><div><div id="peak-plot" class="plot small"></div></div>'
            '<div><div id="margin-plot" class="plot small"></div></div></div>'
            '<p class="note">Hover a point for its run index and the command that replays it; |xi| = 1 is the '
            'funnel\'s edge.</p><pre id="hover-replay" class="note"></pre></section>',
            f'<section><h2>Worst runs</h2>{worst_table}</section>',
            f'<section><h2>Runs</h2>{filt}<div style="overflow-x:auto">{runs_table}</div><p class="note">Click a column head to sort.</p></section>']
    if summary.get("missing_runs"):
        body.insert(0, f'<section><h2>Missing runs</h2><p>{esc(", ".join(map(str, summary["missing_runs"])))}'
                       "</p></section>")
    oc = summary.get("outcomes") or {}
    sub = (f"{len(rows)} runs of {spec.get('scenario') or '?'} ({spec.get('sampling', '?')}, seed "
           f"{spec.get('seed', '?')}): " + ", ".join(f"{k} {v}" for k, v in oc.items() if v))
    return page(f"campaign {spec.get('name', folder.name)}: report", sub, "".join(body),
                {"points": points, "params": pcols}, _SCRIPT)


_SCRIPT = r"""
var R = window.REPORT;
var COLORS = {'pass':'#1a7f37', 'funnel-exit':'#c00', 'sim-failed':'#d97706', 'init-failed':'#7c3aed',
              'invalid':'#777', 'crashed':'#000', 'error':'#000'};
function drawParam(p){
  var groups = {};
  R.points.forEach(function(q){ (groups[q.outcome] = groups[q.outcome] || []).push(q); });
  var a = [], b = [];
  Object.keys(groups).forEach(function(o){
    var g = groups[o];
    var text = g.map(function(q){ return 'run '+q.run+' ('+o+')<br>'+q.replay; });
    var common = {mode:'markers', name:o, marker:{color:COLORS[o] || '#333', size:8}, text:text,
                  customdata:g.map(function(q){return q.replay;}), hovertemplate:'%{text}<extra></extra>'};
    a.push(Object.assign({x:g.map(function(q){return q.params[p];}), y:g.map(function(q){return q.peak;})}, common));
    b.push(Object.assign({x:g.map(function(q){return q.params[p];}), y:g.map(function(q){return q.margin;})}, common));
  });
  var line = function(y){ return [{type:'line', xref:'paper', x0:0, x1:1, y0:y, y1:y, line:{color:'#999', dash:'dash'}}]; };
  Plotly.react('peak-plot', a, {margin:{t:30, r:20, b:50, l:60}, title:{text:'peak |xi|', font:{size:13}},
    xaxis:{title:{text:p}}, yaxis:{title:{text:'peak |xi|'}}, shapes:line(1), hovermode:'closest'}, {responsive:true});
  Plotly.react('margin-plot', b, {margin:{t:30, r:20, b:50, l:60}, title:{text:'margin 1 - peak |xi|', font:{size:13}},
    xaxis:{title:{text:p}}, yaxis:{title:{text:'margin'}}, shapes:line(0), hovermode:'closest'}, {responsive:true});
  ['peak-plot', 'margin-plot'].forEach(function(id){
    document.getElementById(id).on('plotly_hover', function(ev){
      document.getElementById('hover-replay').textContent = ev.points[0].customdata; });
  });
}
var ps = document.getElementById('param-select');
if (ps.value){ drawParam(ps.value); }
ps.addEventListener('change', function(){ drawParam(ps.value); });
var of = document.getElementById('outcome-filter');
function applyFilter(){
  var n = 0;
  document.querySelectorAll('#runs-table tbody tr').forEach(function(tr){
    var show = !of.value || tr.dataset.outcome === of.value; tr.style.display = show ? '' : 'none'; if (show) n++; });
  document.getElementById('shown-count').textContent = n+' runs shown';
}
of.addEventListener('change', applyFilter); applyFilter();
"""
