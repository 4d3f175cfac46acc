"""The report page of one run folder (``results.csv``, ``system.toml``, ``summary.json``): the system
diagram, the verdicts and figures of merit, a time plot of any recorded variable picked from a list
(with the funnels around the errors and the first exits marked), the FMU log and the command that
reproduces the run.  A system without project roles (:mod:`cosim.analysis.roles`) gets its own
variables only, with no AUV figures."""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .diagram import edges, svg
from .page import MAX_POINTS, Markup, esc, fmt, nums, page, series, table

__all__ = ["read_results", "run_page"]


def read_results(path: Path) -> np.ndarray:
    """``results.csv`` as a structured array of float columns (``time`` first); booleans as 0/1."""
    import pyarrow.csv as pacsv

    tab = pacsv.read_csv(path)
    cols = {}
    for name in tab.column_names:
        col = tab.column(name).to_numpy(zero_copy_only=False)
        cols[name] = np.asarray(col, dtype=float)
    n = tab.num_rows
    arr = np.zeros(n, dtype=[(k, np.float64) for k in cols])
    for k, v in cols.items():
        arr[k] = v
    return arr


def _read_json(path: Path) -> dict[str, Any]:
    if not path.exists():
        return {}
    return json.loads(path.read_text(encoding="utf-8"))


def _funnels(data: np.ndarray, ctrl: str, cparams: Mapping[str, Any],
             t_nums: list | None = None) -> dict[str, dict[str, Any]]:
    """Bounds per error variable: ``{"<ctrl>.err.e_d": {"lo": ..., "hi": ...}, "<ctrl>.xi.d": ...}``.

    rho from the recorded ``<ctrl>.rho.*`` when it was recorded, else from the controller's
    parameters (eq. (17)); xi is bounded by +-1 in every channel.
    """
    from auvppc.control import CHANNELS, PpcParams

    names = set(data.dtype.names)
    t = data["time"]
    try:
        P = PpcParams(**{k: v for k, v in cparams.items() if k != "strict"})
    except (TypeError, ValueError):
        P = PpcParams()
    out: dict[str, dict[str, Any]] = {}
    for ch, var in (("d", "e_d"), ("o", "e_o"), ("t", "e_t")):
        col = f"{ctrl}.err.{var}"
        if col not in names:
            continue
        if f"{ctrl}.rho.{ch}" in names:
            rho = data[f"{ctrl}.rho.{ch}"]
        else:
            f = P.funnel(ch)
            rho = (f.rho_0 - f.rho_inf) * np.exp(-f.l * t) + f.rho_inf
        lo = np.full_like(t, P.rho_low) if ch == "d" else -rho
        out[col] = {"channel": ch, "hi": series(t, rho, t_nums=t_nums), "lo": series(t, lo, t_nums=t_nums)}
    for ch in CHANNELS:
        if f"{ctrl}.xi.{ch}" in names:
            out[f"{ctrl}.xi.{ch}"] = {"channel": ch, "const": 1.0}
    return out


def _verdicts(summary: Mapping[str, Any], auv: bool) -> str:
    rows = []

    def row(name: str, value: Any, good: bool | None = None) -> None:
        cls = "" if good is None else ("ok" if good else "bad")
        rows.append(Markup(f'<tr><th>{esc(name)}</th><td class="{cls}">{esc(fmt(value))}</td></tr>'))

    row("completed", summary.get("completed"), summary.get("completed"))
    if summary.get("failure"):
        row("failure", summary["failure"].get("message"), False)
    if summary.get("interrupted"):
        row("interrupted", summary["interrupted"].get("reason"), False)
    row("time reached [s]", summary.get("time_reached"))
    row("macro-steps", summary.get("macro_steps"))
    row("step h [s]", summary.get("step"))
    row("algorithm", summary.get("algorithm"))
    row("wall time [s]", summary.get("wall_time_s"))
    row("real-time factor", summary.get("real_time_factor"))
    if auv:
        row("funnel held", summary.get("funnel_held"), summary.get("funnel_held"))
        row("funnel violations (controller's count)", summary.get("violations"))
        ss = summary.get("steady_state") or {}
        if "meets_paper_specs" in ss:
            row(f"steady state from t [s]", ss.get("from_time"))
            row("e_d in [m]", f"[{fmt(ss.get('e_d_min'))}, {fmt(ss.get('e_d_max'))}]", ss.get("e_d_within_spec"))
            row("max |e_o|", ss.get("abs_e_o_max"), ss.get("e_o_within_spec"))
            row("max |e_t|", ss.get("abs_e_t_max"), ss.get("e_t_within_spec"))
            row("paper's specifications met", ss.get("meets_paper_specs"), ss.get("meets_paper_specs"))
        elif ss.get("note"):
            row("steady state", ss["note"])
    html = '<table id="verdicts"><tbody>' + "".join(rows) + "</tbody></table>"
    if auv and summary.get("funnel"):
        html += "<h3>Funnels, per channel</h3>" + table(
            ["channel", "peak |xi|", "margin 1 - peak", "time of recorded peak [s]", "first exit [s]"],
            [[ch, v.get("peak_abs_xi"), v.get("margin"), v.get("time_of_recorded_peak"),
              v.get("first_exit_time")] for ch, v in summary["funnel"].items()], attrs='id="funnel-table"')
    eff = {k: v for k, v in (summary.get("control_effort") or {}).items() if k != "note"}
    if auv and eff:
        html += "<h3>Control effort</h3>" + table(["figure", "value"], [[k, v] for k, v in eff.items()],
                                                  attrs='id="effort-table"')
        html += f'<p class="note">{esc(summary["control_effort"].get("note", ""))}</p>'
    return html


def _messages(folder: Path, summary: Mapping[str, Any]) -> list[dict[str, str]]:
    msgs = _read_json(folder / "messages.json").get("messages") if (folder / "messages.json").exists() else None
    if msgs is None:
        msgs = [{"component": (summary.get("failure") or {}).get("component") or "", "status": "", "category": "",
                 "message": m} for m in (summary.get("failure") or {}).get("messages", [])]
    return list(msgs)


def run_page(folder: Path, messages_note: str = "", data: np.ndarray | None = None) -> str:
    """The HTML of the report page of the run in ``folder``.

    ``data``, if given, is the recording ``results.csv`` was written from (the run's
    :attr:`~cosim.engine.master.Result.data`): the page is drawn from it instead of the file read
    back, the same numbers (the CSV holds each value's shortest round-trip text) without parsing
    21 MB again.

    Raises
    ------
    FileNotFoundError
        If ``results.csv`` or ``system.toml`` is missing.
    """
    from ..analysis.roles import controller_params, model_of, roles
    from ..engine.system import load_system

    folder = Path(folder)
    system = load_system(folder / "system.toml")
    data = read_results(folder / "results.csv") if data is None else data
    summary = _read_json(folder / "summary.json")
    found = roles(system)
    auv = bool(found)
    names = [n for n in data.dtype.names if n != "time"]
    t = data["time"]
    ctrl, cparams = controller_params(system)
    t_nums = nums(np.asarray(t, dtype=float).tolist())  # the time column, formatted once for every series
    funnels = _funnels(data, ctrl, cparams, t_nums) if auv and len(t) else {}
    exits = {}
    if auv:
        for ch, v in (summary.get("funnel") or {}).items():
            if v.get("first_exit_time") is not None:
                exits[ch] = v["first_exit_time"]
    variables = {n: series(t, data[n], t_nums=t_nums) for n in names}
    decimated = sum(1 for v in variables.values() if v["decimated"])
    default = next((n for n in (f"{ctrl}.err.e_d", f"{ctrl}.xi.d") if n in variables), names[0] if names else "")
    comps = [(c.name, model_of(c)) for c in system.components]
    conns = edges(system)
    diagram = svg(comps, conns)
    conn_table = table(["connection", "type", "units", "scalar connections"],
                       [[e.text, e.kind, e.units, e.members] for e in conns], attrs='id="connections"')
    msgs = _messages(folder, summary)
    msg_html = (table(["component", "status", "category", "message"],
                      [[m.get("component"), m.get("status"), m.get("category"), m.get("message")] for m in msgs],
                      attrs='id="fmu-log"') if msgs else '<p id="fmu-log">No message was logged by the FMUs.</p>')
    cmd = (f"python -m cosim run {shlex.quote(str(folder / 'system.toml'))} "
           f"--out {shlex.quote(str(folder) + '-rerun')}")
    options = "".join(f'<option value="{esc(n)}"{" selected" if n == default else ""}>{esc(n)}</option>'
                      for n in names)
    note = (f"{decimated} of {len(names)} series have more than {MAX_POINTS} samples and are drawn decimated: "
            f"each of {MAX_POINTS // 2} consecutive buckets keeps its minimum and maximum, so peaks survive."
            if decimated else f"Every series is drawn at every recorded sample (at most {MAX_POINTS} points each).")
    body = [f'<section><h2>System</h2><p class="note">{len(comps)} components, {len(conns)} connections; arrows '
            f"labelled with the port's OSP-IS type (or the FMI type) and the members' units.</p>{diagram}"
            f"{conn_table}</section>",
            f'<section><h2>Verdicts and figures of merit</h2>{_verdicts(summary, auv)}</section>']
    if funnels:
        body.append('<section><h2>Tracking errors and their funnels</h2><div id="funnel-plot" class="plot"></div>'
                    '<p class="note">Grey band: the funnel (rho_low &lt; e_d &lt; rho_d(t); |e_o| &lt; rho_o(t); '
                    '|e_t| &lt; rho_t(t)); red lines: the first exit of a channel.</p></section>')
    body.append(f'<section><h2>Recorded variables</h2><label for="var-select">Variable: </label>'
                f'<select id="var-select">{options}</select><div id="var-plot" class="plot"></div>'
                f'<p class="note" id="decimation-note">{esc(note)}</p></section>')
    body.append(f'<section><h2>FMU log messages</h2><div class="log">{msg_html}</div>'
                f'<p class="note">{esc(messages_note)}</p></section>')
    body.append(f'<section><h2>Reproduce this run</h2><pre id="command">{esc(cmd)}</pre></section>')
    data_obj = {"variables": variables, "funnels": funnels, "exits": exits, "default": default,
                "controller": ctrl if auv else None}
    title = f"{system.name}: run report"
    sub = (f"{len(t)} recorded rows, t = {fmt(t[0] if len(t) else None)} .. {fmt(t[-1] if len(t) else None)} s; "
           f"h = {fmt(system.step)} s, {system.algorithm}" + ("" if auv else "; a system without project roles: "
                                                                     "its own variables only"))
    return page(title, sub, "".join(body), data_obj, _SCRIPT)


_SCRIPT = r"""
var R = window.REPORT;
var CH = {e_d:'d', e_o:'o', e_t:'t'};
function exitShapes(ch){
  var t = R.exits[ch]; if (t === undefined || t === null) return [[],[]];
  return [[{type:'line', xref:'x', yref:'paper', x0:t, x1:t, y0:0, y1:1, line:{color:'#c00', width:1.5}}],
          [{x:t, y:1, xref:'x', yref:'paper', text:'first exit of '+ch+' at '+t.toFixed(3)+' s', showarrow:false,
            font:{color:'#c00', size:11}, xanchor:'left', yanchor:'bottom'}]];
}
function drawVar(name){
  var s = R.variables[name], traces = [], shapes = [], ann = [];
  var f = R.funnels[name];
  if (f && f.hi){
    traces.push({x:f.lo.t, y:f.lo.y, mode:'lines', line:{color:'#999', dash:'dash', width:1}, name:'lower bound'});
    traces.push({x:f.hi.t, y:f.hi.y, mode:'lines', line:{color:'#999', dash:'dash', width:1}, name:'upper bound',
                 fill:'tonexty', fillcolor:'rgba(150,150,150,0.15)'});
  } else if (f && f.const){
    shapes.push({type:'line', xref:'paper', x0:0, x1:1, y0:1, y1:1, line:{color:'#999', dash:'dash'}});
    shapes.push({type:'line', xref:'paper', x0:0, x1:1, y0:-1, y1:-1, line:{color:'#999', dash:'dash'}});
  }
  if (f){ var ex = exitShapes(f.channel); shapes = shapes.concat(ex[0]); ann = ann.concat(ex[1]); }
  traces.push({x:s.t, y:s.y, mode:'lines', line:{color:'#17324d', width:1.2}, name:name});
  var note = s.decimated ? ' (decimated: '+s.t.length+' of '+s.n+' samples, min/max kept)' : '';
  Plotly.react('var-plot', traces, {title:{text:name+note, font:{size:13}}, margin:{t:40, r:20, b:40, l:60},
    xaxis:{title:{text:'t [s]'}}, shapes:shapes, annotations:ann, showlegend:!!f, legend:{orientation:'h'}},
    {responsive:true});
}
var sel = document.getElementById('var-select');
sel.addEventListener('change', function(){ drawVar(sel.value); });
if (R.default) drawVar(R.default);
if (document.getElementById('funnel-plot')){
  var traces = [], shapes = [], ann = [], k = 0;
  ['e_d','e_o','e_t'].forEach(function(v){
    var name = R.controller+'.err.'+v, f = R.funnels[name], s = R.variables[name];
    if (!f || !s) return;
    k += 1; var ax = k === 1 ? '' : String(k);
    traces.push({x:f.lo.t, y:f.lo.y, xaxis:'x'+ax, yaxis:'y'+ax, mode:'lines', line:{color:'#999', width:0.8},
                 showlegend:false, hoverinfo:'skip'});
    traces.push({x:f.hi.t, y:f.hi.y, xaxis:'x'+ax, yaxis:'y'+ax, mode:'lines', line:{color:'#999', width:0.8},
                 fill:'tonexty', fillcolor:'rgba(150,150,150,0.2)', name:'funnel', showlegend:k===1});
    traces.push({x:s.t, y:s.y, xaxis:'x'+ax, yaxis:'y'+ax, mode:'lines', line:{color:'#17324d', width:1.1}, name:v});
    var t = R.exits[CH[v]];
    if (t !== undefined && t !== null){
      shapes.push({type:'line', xref:'x'+ax, yref:'y'+ax+' domain', x0:t, x1:t, y0:0, y1:1, line:{color:'#c00'}});
      ann.push({xref:'x'+ax, yref:'y'+ax+' domain', x:t, y:1, text:'exit '+t.toFixed(3)+' s', showarrow:false,
                font:{color:'#c00', size:10}, xanchor:'left'});
    }
  });
  var lay = {grid:{rows:k, columns:1, pattern:'independent'}, height:160*k+80, margin:{t:20, r:20, b:40, l:60},
             shapes:shapes, annotations:ann, legend:{orientation:'h'}};
  Plotly.newPlot('funnel-plot', traces, lay, {responsive:true});
  document.getElementById('funnel-plot').style.height = (160*k+80)+'px';
}
"""
