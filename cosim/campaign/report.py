"""Campaign reports: summary.json, campaign.md and figures from the rows.

Every outcome fraction k/n comes with its 95 % Wilson score interval
(Wilson 1927; E. B. Wilson, "Probable inference, the law of succession, and
statistical inference", JASA 22, 209-212)::

    p = k/n,  z = 1.959964,  centre = (p + z^2/(2n)) / (1 + z^2/n),
    half = z sqrt(p (1 - p)/n + z^2/(4 n^2)) / (1 + z^2/n)

and is split by the rows' plausibility class (``slender``: m_v >= m_u and
m_w >= m_u).  Munk-ratio tables appear only when the spec asks for them
(``report = ["munk"]``).  A table with runs missing (an interrupted
campaign) says so, with the missing indices.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..engine.io import write_text
from ..analysis.exits import CHANNELS
from ..analysis.records import cell, write_json
from ..analysis.plots import save
from .spec import EARLY_EXIT_S, OUTCOMES, CampaignSpec, Parameter
from .targets import base_system

log = logging.getLogger("cosim.campaign")

__all__ = ["wilson", "write_reports", "rebuild_reports", "read_rows", "plot_map", "plot_peaks"]

#: z of a two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """The Wilson score interval (lo, hi) of a fraction k/n; None if n = 0."""
    if n <= 0:
        return None
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact ends: rounding must not hide a 0 or a 1
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _fraction(k: int, n: int) -> dict[str, Any]:
    ci = wilson(k, n)
    return {"k": k, "n": n, "fraction": k / n if n else None, "wilson95": list(ci) if ci else None}


def _fmt_fraction(f: Mapping[str, Any]) -> str:
    if not f or not f["n"]:
        return "-"
    lo, hi = f["wilson95"]
    return f"{f['k']}/{f['n']} = {f['fraction']:.1%} [{lo:.1%}, {hi:.1%}]"




def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _sensitivity(spec: CampaignSpec, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per drawn parameter, over the runs that started: pass rate below and above
    the median draw, and Spearman's rank correlation of the draw with log10 of
    the largest peak |xi| (positive: larger values, larger peaks)."""
    from scipy.stats import spearmanr

    started = [r for r in rows if r.get("outcome") in ("pass", "funnel-exit", "sim-failed")]
    out = []
    for p in spec.parameters:
        col = _draw_column(p)
        pts = [(float(r[col]), r) for r in started if _finite(r.get(col))]
        xs = np.array([x for x, _ in pts])
        if len(pts) < 4 or np.ptp(xs) == 0:
            continue
        med = float(np.median(xs))
        lo = [r for x, r in pts if x <= med]
        hi = [r for x, r in pts if x > med]
        rate = (lambda rs: sum(r["outcome"] == "pass" for r in rs) / len(rs) if rs else None)
        fin = [(x, math.log10(r["peak_max"])) for x, r in pts if _finite(r.get("peak_max")) and r["peak_max"] > 0]
        rho = float(spearmanr([a for a, _ in fin], [b for _, b in fin])[0]) if len(fin) >= 4 else None
        out.append({"parameter": col, "median_draw": med, "pass_rate_at_or_below_median": rate(lo),
                    "pass_rate_above_median": rate(hi), "spearman_draw_vs_log_peak": rho})
    out.sort(key=lambda d: -abs(d["spearman_draw_vs_log_peak"] or 0.0))
    return out


#: Classes of the first funnel exit time [s] in the Munk-ratio table.
EXIT_CLASSES = (("exit < 1 s", 0.0, 1.0), ("exit 1-10 s", 1.0, 10.0), ("exit >= 10 s", 10.0, math.inf))


def _by_munk_ratio(rows: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Outcome counts (passes, first exits by time class, others) for
    max(m_u/m_v, m_u/m_w) < 1 (a slender body) and >= 1 (the Munk coupling
    (m_u - m_v) u v, (m_w - m_u) u w of eqs. (9)-(10) of the other sign)."""
    out: dict[str, dict[str, int]] = {}
    for label, test in (("munk_ratio < 1", lambda x: x < 1.0), ("munk_ratio >= 1", lambda x: x >= 1.0)):
        rs = [r for r in rows if _finite(r.get("munk_ratio")) and test(r["munk_ratio"])]
        d = {"runs": len(rs), "pass": sum(r.get("outcome") == "pass" for r in rs)}
        for name, a, b in EXIT_CLASSES:
            d[name] = sum(1 for r in rs if r.get("outcome") == "funnel-exit" and _finite(r.get("first_exit_t"))
                          and a <= r["first_exit_t"] < b)
        d["other"] = d["runs"] - d["pass"] - sum(d[n] for n, _, _ in EXIT_CLASSES)
        out[label] = d
    return out


def _by_class(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every outcome fraction (with its Wilson interval), over all rows and per plausibility class."""
    groups = {"all": rows}
    for c in sorted({r.get("class") for r in rows if r.get("class")}):
        groups[c] = [r for r in rows if r.get("class") == c]
    out = {}
    for g, rs in groups.items():
        n = len(rs)
        started = [r for r in rs if r.get("outcome") in ("pass", "funnel-exit", "sim-failed")]
        d = {o: _fraction(sum(1 for r in rs if r.get("outcome") == o), n) for o in OUTCOMES}
        d["pass_of_started"] = _fraction(sum(1 for r in started if r["outcome"] == "pass"), len(started))
        out[g] = d
    return out


def _summarize(spec: CampaignSpec, rows: list[dict[str, Any]], wall: float, pcols: list[str]) -> dict[str, Any]:
    counts = {o: sum(1 for r in rows if r.get("outcome") == o) for o in OUTCOMES}
    ran = counts["pass"] + counts["funnel-exit"] + counts["sim-failed"]
    channels = {}
    for ch in CHANNELS:
        vals = [r[f"peak_{ch}"] for r in rows if _finite(r.get(f"peak_{ch}"))]
        channels[ch] = {"median_peak": float(np.median(vals)) if vals else None,
                        "max_peak": float(max(vals)) if vals else None,
                        "runs_with_peak_ge_1": sum(1 for v in vals if v >= 1.0),
                        "first_exit_here": sum(1 for r in rows if ch in (r.get("first_exit_channels") or "").split("+"))}
    walls = [r["wall_s"] for r in rows if _finite(r.get("wall_s"))]
    worst = sorted((r for r in rows if _finite(r.get("peak_max"))), key=lambda r: -r["peak_max"])[:10]
    exits = [r["first_exit_t"] for r in rows if _finite(r.get("first_exit_t"))]
    early = sum(1 for t in exits if t < EARLY_EXIT_S)
    return {
        "spec": spec.as_dict(),
        "runs": len(rows),
        "outcomes": counts,
        "pass_rate_all": counts["pass"] / len(rows) if rows else None,
        "pass_rate_of_started": counts["pass"] / ran if ran else None,
        "note": "pass_rate_of_started excludes init-failed, invalid, crashed and error runs",
        "channels": channels,
        "first_exit_time": {"min": min(exits), "median": float(np.median(exits)), "max": max(exits),
                            f"before_{EARLY_EXIT_S:g}_s": early, f"at_or_after_{EARLY_EXIT_S:g}_s": len(exits) - early}
        if exits else None,
        "sensitivity": _sensitivity(spec, rows),
        **({"by_munk_ratio": _by_munk_ratio(rows)} if "munk" in spec.report else {}),
        "fractions": _by_class(rows),
        "expected_runs": spec.n_runs,
        "missing_runs": sorted(set(range(spec.n_runs)) - {int(r["run"]) for r in rows}),
        "redraws": {r: int(sum(int(x.get(f"redraws_{r}") or 0) for x in rows)) for r in spec.require},
        "worst_runs": [{k: r.get(k) for k in ["run", "class", "outcome", "peak_max", "margin", "worst_channel",
                                              "first_exit_t", "first_exit_channels"] + pcols
                        + (["m_u/m_v", "m_u/m_w"] if "munk" in spec.report else [])}
                       for r in worst],
        "wall_time_s": wall,
        "run_wall_s": {"sum": float(sum(walls)), "median": float(np.median(walls)), "max": float(max(walls))}
        if walls else None,
        "parallel_speedup": float(sum(walls) / wall) if walls and wall else None,
        "failures": [{"run": r["run"], "outcome": r["outcome"], "error": r.get("error")}
                     for r in rows if r.get("outcome") in ("init-failed", "sim-failed", "invalid", "crashed", "error")],
    }


def _g(x: Any, fmt: str = ".3g") -> str:
    return "-" if isinstance(x, str) and x == "" else cell(x, fmt)


def _pct(x: Any) -> str:
    return "-" if x is None else f"{x:.0%}"


def _grid_axes(spec: CampaignSpec) -> list[Parameter] | None:
    """The grid's parameters with more than one value (None if not a grid)."""
    if spec.sampling != "grid":
        return None
    return [p for p in spec.parameters if len(p.grid_values()) > 1]


def _draw_column(p: Parameter) -> str:
    return f"scale:{p.name}" if p.is_scale else (f"offset:{p.name}" if p.is_offset else p.targets[0])


def _markdown(spec: CampaignSpec, rows: list[dict[str, Any]], s: dict[str, Any], pcols: list[str]) -> str:
    o = s["outcomes"]
    L = [f"# Campaign `{spec.name}`", "", spec.description or "", "",
         f"- base scenario: `{spec.scenario}` ({s['base_system']['stop_time']:g} s at h = "
         f"{s['base_system']['step']:g} s, {s['base_system']['algorithm']}); spec: {spec.source}",
         ("- fixed overrides ([set]): " + ", ".join(f"`{k} = {v}`" for k, v in spec.set.items())
          if spec.set else "- fixed overrides ([set]): none"),
         f"- sampling: {spec.sampling}, {s['runs']} runs, seed {spec.seed}, {spec.workers} worker(s)",
         f"- wall time: {_g(s['wall_time_s'], '.1f')} s" + (
             f" (per run: median {s['run_wall_s']['median']:.1f} s, max {s['run_wall_s']['max']:.1f} s; "
             f"sum of run wall times / campaign wall time = {_g(s['parallel_speedup'], '.2f')})"
             if s.get("run_wall_s") else ""),
         (f"- load average (1 min) at start / end: {s['load_average_start'][0]:.2f} / "
          f"{s['load_average_end'][0]:.2f} (other jobs share the machine)" if "load_average_start" in s else ""),
         ""]
    if s["missing_runs"]:
        miss = s["missing_runs"]
        L += [f"**INCOMPLETE: {s['runs']} of {s['expected_runs']} runs; {len(miss)} missing** (indices "
              + ", ".join(str(i) for i in miss[:20]) + (" ..." if len(miss) > 20 else "")
              + "). Every fraction below is over the runs present; continue with `--resume`.", ""]
    if s.get("redraws"):
        L += ["- redrawn before running (draws that broke a `require` condition, counted per condition): "
              + ", ".join(f"{k}: {v}" for k, v in s["redraws"].items()), ""]
    L += ["## Outcomes", "", "| outcome | runs |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in o.items() if v]
    fr = s["fractions"]
    groups = list(fr)
    L += ["", "## Fractions with 95 % Wilson intervals, by plausibility class", "",
          "| outcome | " + " | ".join(groups) + " |", "|---" * (len(groups) + 1) + "|"]
    for k in list(OUTCOMES) + ["pass_of_started"]:
        if any(fr[g][k]["k"] for g in groups) or k in ("pass", "pass_of_started"):
            L.append(f"| {k} | " + " | ".join(_fmt_fraction(fr[g][k]) for g in groups) + " |")
    pr = s["pass_rate_all"]
    ps = s["pass_rate_of_started"]
    L += ["", f"Pass rate: {pr:.1%} of all runs" + (f", {ps:.1%} of the runs that started (not init-failed, "
                                                     f"invalid, crashed or error)" if ps is not None else ""), ""]
    L += ["## Channels", "", "| channel | median peak abs(xi) | max peak abs(xi) | runs with peak >= 1 | "
          "first exit in it |", "|---|---|---|---|---|"]
    for ch, c in s["channels"].items():
        L.append(f"| {ch} | {_g(c['median_peak'])} | {_g(c['max_peak'])} | {c['runs_with_peak_ge_1']} | "
                 f"{c['first_exit_here']} |")
    if s.get("first_exit_time"):
        fe = s["first_exit_time"]
        L += ["", f"First funnel exit time over the failing runs: min {fe['min']:.3g} s, median "
                  f"{fe['median']:.3g} s, max {fe['max']:.3g} s; {fe[f'before_{EARLY_EXIT_S:g}_s']} in the "
                  f"first {EARLY_EXIT_S:g} s (initial transient), {fe[f'at_or_after_{EARLY_EXIT_S:g}_s']} later."]
    bm = s.get("by_munk_ratio") or {} if "munk" in spec.report else {}
    if any(d["runs"] for d in bm.values()):
        keys = ["runs", "pass"] + [n for n, _, _ in EXIT_CLASSES] + ["other"]
        L += ["", "## By Munk ratio max(m_u/m_v, m_u/m_w) and first-exit time", "",
              "| | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
        L += [f"| {label} | " + " | ".join(str(d[k]) for k in keys) + " |" for label, d in bm.items()]
    if s.get("sensitivity"):
        L += ["", "## Sensitivity (runs that started)", "",
              "| parameter | median draw | pass rate at or below | pass rate above | Spearman draw vs log peak |",
              "|---|---|---|---|---|"]
        for d in s["sensitivity"]:
            L.append(f"| {d['parameter']} | {_g(d['median_draw'])} | {_pct(d['pass_rate_at_or_below_median'])} | "
                     f"{_pct(d['pass_rate_above_median'])} | {_g(d['spearman_draw_vs_log_peak'], '+.2f')} |")
    shown = [c for c in pcols if c.startswith(("scale:", "offset:"))][:14] or pcols[:6]
    munk = "munk" in spec.report
    extra_h = " m_u/m_v | m_u/m_w |" if munk else ""
    L += ["", "## Worst runs (by largest peak abs(xi); margin = 1 - peak)", "",
          "| run | class | outcome | peak | margin | channel | first exit [s] | " + " | ".join(shown) + " |" + extra_h,
          "|---" * (8 + len(shown) + (2 if munk else 0)) + "|"]
    for r in s["worst_runs"]:
        L.append(f"| {r['run']} | {r.get('class') or '-'} | {r['outcome']} | {_g(r['peak_max'])} | {_g(r.get('margin'))} | "
                 f"{r['worst_channel']} | "
                 f"{_g(r['first_exit_t'])} {('(' + r['first_exit_channels'] + ')') if r.get('first_exit_channels') else ''} | "
                 + " | ".join(_g(r.get(c)) for c in shown) + " |"
                 + (f" {_g(r.get('m_u/m_v'))} | {_g(r.get('m_u/m_w'))} |" if munk else ""))
    axes = _grid_axes(spec)
    if axes and len(axes) == 2:
        px, py = axes
        cx, cy = _draw_column(px), _draw_column(py)
        xs, ys = px.grid_values(), py.grid_values()
        L += ["", f"## Map: largest peak abs(xi) (outcome), rows {cy}, columns {cx}", "",
              f"| {cy} \\ {cx} | " + " | ".join(_g(x) for x in xs) + " |", "|---" * (len(xs) + 1) + "|"]
        idx = {(r.get(cx), r.get(cy)): r for r in rows}
        ratio = {x: next((r.get("m_u/m_v") for r in rows if r.get(cx) == x), None) for x in xs}
        if munk and any(_finite(v) for v in ratio.values()) and len({round(v, 9) for v in ratio.values() if _finite(v)}) > 1:
            L.append("| (m_u/m_v) | " + " | ".join(_g(ratio[x]) for x in xs) + " |")
        for y in ys:
            cells = []
            for x in xs:
                r = idx.get((x, y), {})
                tag = {"pass": "ok", "funnel-exit": f"exit {_g(r.get('first_exit_t'))} s {r.get('first_exit_channels') or ''}"}.get(
                    r.get("outcome"), r.get("outcome", "?"))
                cells.append(f"{_g(r.get('peak_max'))} ({tag.strip()})")
            L.append(f"| {_g(y)} | " + " | ".join(cells) + " |")
    if s["failures"]:
        L += ["", "## Failures other than funnel exits", ""]
        for f_ in s["failures"][:20]:
            L.append(f"- run {f_['run']} ({f_['outcome']}): {(f_['error'] or '')[:300]}")
    return "\n".join(L) + "\n"


def plot_map(spec: CampaignSpec, rows: list[dict[str, Any]], path: Path) -> Path:
    """Heat map of the largest peak |xi| over a 2-D grid, with the |xi| = 1 contour.

    Colour: log10 of the largest peak |xi| over the six channels (a diverged
    run reaches 1e4; white is |xi| = 1); the black line separates passing
    from failing grid points (level 0.5 of the pass/fail indicator, so it
    runs midway between neighbours); cells marked x left a funnel, "?" did
    not run to a verdict (init-failed, invalid, crashed, error).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    px, py = _grid_axes(spec)
    cx, cy = _draw_column(px), _draw_column(py)
    xs, ys = px.grid_values(), py.grid_values()
    Z = np.full((len(ys), len(xs)), np.nan)
    outcome = np.full((len(ys), len(xs)), "", dtype=object)
    for r in rows:
        try:
            i, j = ys.index(r.get(cy)), xs.index(r.get(cx))
        except ValueError:
            continue
        if _finite(r.get("peak_max")) and r["peak_max"] > 0:
            Z[i, j] = math.log10(r["peak_max"])
        outcome[i, j] = r.get("outcome", "")
    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    finite = np.isfinite(Z)
    lo = min(math.log10(0.3), float(np.nanmin(Z)) if finite.any() else -1.0)
    hi = max(1.0, float(np.nanmax(Z)) if finite.any() else 1.0)
    im = ax.imshow(Z, origin="lower", cmap="RdYlGn_r", norm=TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi),
                   aspect="auto", extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
    fail = np.where(outcome == "pass", 0.0, np.where(outcome == "funnel-exit", 1.0, np.nan))
    if len(xs) > 1 and len(ys) > 1 and np.nanmin(fail) == 0.0 and np.nanmax(fail) == 1.0:
        # the pass/fail boundary: level 0.5 of the indicator, midway between a passing and a failing point
        ax.contour(np.arange(len(xs)), np.arange(len(ys)), fail, levels=[0.5], colors="k", linewidths=2)
    for i in range(len(ys)):
        for j in range(len(xs)):
            txt = "n/a" if not np.isfinite(Z[i, j]) else f"{10 ** Z[i, j]:.3g}"
            mark = {"funnel-exit": "\u00d7 ", "pass": ""}.get(outcome[i, j], "? ")
            ax.text(j, i, mark + txt, ha="center", va="center", fontsize=8)
    ratios = {x: next((r.get("m_u/m_v") for r in rows if r.get(cx) == x), None) for x in xs}
    if "munk" in spec.report and all(_finite(v) for v in ratios.values()) and len({round(v, 9) for v in ratios.values()}) > 1:
        ax.set_xticks(range(len(xs)), [f"{x:.3g}\n({ratios[x]:.2f})" for x in xs])
        ax.set_xlabel(f"{cx}  (m_u/m_v)")
    else:
        ax.set_xticks(range(len(xs)), [_g(x) for x in xs])
        ax.set_xlabel(cx)
    ax.set_yticks(range(len(ys)), [_g(y) for y in ys])
    ax.set_ylabel(cy)
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("log10 of the largest peak |xi| over the 6 channels")
    ax.set_title(f"{spec.name}: prescribed performance held (green) or lost (red, \u00d7); "
                 f"black: pass/fail boundary", fontsize=9)
    save(fig, path, dpi=120)
    plt.close(fig)
    return path



def plot_peaks(rows: list[dict[str, Any]], path: Path) -> Path:
    """Histograms of the peak |xi| per channel (log x; the line at 1 is the funnel)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(11, 6), constrained_layout=True)
    for ax, ch in zip(axes.ravel(), CHANNELS):
        v = np.array([r[f"peak_{ch}"] for r in rows if _finite(r.get(f"peak_{ch}")) and r[f"peak_{ch}"] > 0])
        if len(v):
            lo, hi = max(1e-4, float(v.min())), max(2.0, float(v.max()))
            ax.hist(v, bins=np.geomspace(lo, hi, 40), color="C0")
            ax.set_xscale("log")
        ax.axvline(1.0, color="r", lw=1)
        ax.set_title(f"peak |xi_{ch}| ({int(np.sum(v >= 1))} of {len(v)} >= 1)", fontsize=9)
        ax.set_xlabel(f"peak |xi_{ch}|")
    axes[0, 0].set_ylabel("runs")
    axes[1, 0].set_ylabel("runs")
    save(fig, path, dpi=110)
    plt.close(fig)
    return path


def _read_json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


def write_reports(spec: CampaignSpec, rows: list[dict[str, Any]], out: Path, wall: float | None, system,
                  extra: Mapping[str, Any] | None = None) -> list[Path]:
    """summary.json, campaign.md and (2-D grid) map.png from the rows; the files written."""
    from .run import _param_columns

    pcols = _param_columns(spec)
    summary = _summarize(spec, rows, wall, pcols)
    summary.update(extra or {})
    summary.update(out_dir=str(out), base_system={"scenario": str(spec.scenario_path()), "step": system.step,
                                                  "stop_time": system.stop_time, "algorithm": system.algorithm})
    files = [out / "campaign.csv", out / "summary.json", out / "campaign.md"]
    write_json(out / "summary.json", summary, indent=2)
    if any(_finite(r.get("peak_max")) for r in rows):
        try:
            files.append(plot_peaks(rows, out / "peaks.png"))
        except Exception as exc:  # a figure must not cost the campaign's tables
            log.warning("peaks.png not written: %s", exc)
    grid = _grid_axes(spec)
    if grid is not None and len(grid) == 2:
        try:
            files.append(plot_map(spec, rows, out / "map.png"))
        except Exception as exc:  # a figure must not cost the campaign's tables
            log.warning("map.png not written: %s", exc)
    write_text(out / "campaign.md", _markdown(spec, rows, summary, pcols))
    return files


_TEXT_COLUMNS = {"outcome", "worst_channel", "first_exit_channels", "first_exit_source", "error", "class"}


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a campaign.csv (numbers as int or float, empty cells as None), in run order."""
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if v == "" or v is None:
                    row[k] = None
                elif k in _TEXT_COLUMNS:
                    row[k] = v
                else:
                    try:
                        row[k] = int(v)
                    except ValueError:
                        try:
                            row[k] = float(v)
                        except ValueError:
                            row[k] = v
            rows.append(row)
    return sorted(rows, key=lambda r: r["run"])


def rebuild_reports(spec: CampaignSpec, out_dir: str | Path, fmu_dir: str | Path | None = None) -> list[Path]:
    """Rewrite summary.json, campaign.md and the figures from the finished rows
    (the part files in ``rows/``, else campaign.parquet, else campaign.csv),
    e.g. after an interrupted campaign; runs that are missing are named in
    the report.  Timings are kept from a previous summary.json if there is one."""
    from .store import read_parquet_rows

    from .store import CampaignStateError

    out = Path(out_dir)
    parts = sorted((out / "rows").glob("run-*.parquet")) if (out / "rows").is_dir() else []
    rows, damaged = None, []
    if parts:
        try:
            rows = sorted((read_parquet_rows(p)[0] for p in parts), key=lambda r: r["run"])
        except Exception as exc:  # pyarrow raises its own types for a torn file
            damaged.append(f"rows/ ({exc})")
    if rows is None and (out / "campaign.parquet").exists():
        try:
            rows = read_parquet_rows(out / "campaign.parquet")
        except Exception as exc:
            damaged.append(f"{out / 'campaign.parquet'} ({str(exc).splitlines()[0][:200]})")
    if rows is None and (out / "campaign.csv").exists():
        try:
            rows = read_rows(out / "campaign.csv")
        except (OSError, ValueError, KeyError) as exc:
            damaged.append(f"{out / 'campaign.csv'} ({exc})")
    if rows is None:
        raise CampaignStateError(f"{out}: --report-only: no readable rows: " + "; ".join(damaged or ["none found"]))
    for d in damaged:
        log.warning("damaged, skipped: %s; the report is rebuilt from the next source", d)
    try:
        old = _read_json(out / "summary.json") if (out / "summary.json").exists() else {}
    except (OSError, ValueError):
        old = {}
    keep = {k: old[k] for k in ("started", "load_average_start", "load_average_end", "fmu_sha256", "columns")
            if k in old}
    keep["rebuilt_from_csv"] = True
    return write_reports(spec, rows, out, old.get("wall_time_s"), base_system(spec, fmu_dir=fmu_dir), keep)
