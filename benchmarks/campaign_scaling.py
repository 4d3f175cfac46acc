"""Campaign throughput: 1 and 2 workers of the process pool, and Dask's LocalCluster.

``python benchmarks/campaign_scaling.py [--runs N] [--stop-time T] [--repeat R] [--no-dask] [--spec S]
[--only pool1|pool2|dask] [--root CHECKOUT]``

Runs the built-in ``robustness`` campaign (N runs of T s each, default 8 x
10 s) three times into temporary folders: the process pool with 1 worker,
with 2 workers, and ``--dask local`` with 2 workers.  Prints runs per minute,
the parallel efficiency at 2 workers (rate(2) / (2 rate(1)); target >= 90 %
on a 2-core machine), Dask's overhead per run against the process pool
(target <= 5 %), where a run's time goes outside the stepping loop (the
master's ``setup`` timing: loading, extraction, instantiation and
initialization; the first run of each worker extracts the FMUs, the later
ones reuse the extraction), and the load average, since other jobs may share
the cores.  With ``--repeat R`` the three configurations are run R times,
interleaved (so a burst of other load hits all of them alike), and the
medians are reported.  The tables of the campaigns are also compared row for row.
Every figure is given in wall time and in CPU time (this process and its
finished children, ``RUSAGE_CHILDREN``), since other jobs may share the
cores.  ``--root`` times another checkout of the project (old main, run with
its own venv) with this same script; ``--spec`` another campaign.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

# --root: time another checkout (old main) with this script; it must come first on the path
_ROOT = next((sys.argv[i + 1] for i, x in enumerate(sys.argv[:-1]) if x == "--root"), None)
if _ROOT is not None:
    i = sys.argv.index("--root")
    del sys.argv[i:i + 2]
sys.path.insert(0, str(Path(_ROOT).resolve() if _ROOT else Path(__file__).resolve().parents[1]))

from cosim import campaign as C  # noqa: E402


def _cpu() -> tuple[float, float]:
    """CPU seconds (user + system) of this process and of its finished children
    (the pool's workers, a LocalCluster's worker processes)."""
    me, ch = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, ch.ru_utime + ch.ru_stime


def _one(spec, out: Path, dask: str | None) -> tuple[float, float, list[dict]]:
    t0, (p0, c0) = time.perf_counter(), _cpu()
    res = C.run_campaign(spec, out, overwrite=True, dask=dask)
    p1, c1 = _cpu()
    print(f"  CPU: parent (spec, build check, reports{', scheduler' if dask else ''}) {p1 - p0:.1f} s, "
          f"workers {c1 - c0:.1f} s = {(c1 - c0) / len(res.rows):.2f} s per run", flush=True)
    return time.perf_counter() - t0, (p1 - p0) + (c1 - c0), res.rows


def _setup_split(rows: list[dict]) -> tuple[float, float]:
    """Median setup [s] of each worker's first run and of the later runs."""
    by: dict[int, list[dict]] = {}
    for r in sorted(rows, key=lambda r: r["run"]):
        by.setdefault(r["pid"], []).append(r)
    first = [rs[0]["setup_s"] for rs in by.values() if rs[0].get("setup_s") is not None]
    later = [r["setup_s"] for rs in by.values() for r in rs[1:] if r.get("setup_s") is not None]
    return (statistics.median(first) if first else float("nan"),
            statistics.median(later) if later else float("nan"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--stop-time", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--spec", default="robustness", help="a built-in campaign or a spec file (default robustness)")
    ap.add_argument("--only", choices=("pool1", "pool2", "dask"), action="append", default=None,
                    help="run only these configurations (repeatable); default all three")
    a = ap.parse_args()
    base = C.load_spec(a.spec).replace(runs=a.runs, stop_time=a.stop_time)
    print(f"cosim from {C.__file__}; spec {a.spec}: [set] {dict(base.set)}")
    load0 = os.getloadavg()
    every = (("pool1", "pool, 1 worker", 1, None), ("pool2", "pool, 2 workers", 2, None),
             ("dask", "dask local, 2 workers", 2, "local"))
    want = set(a.only or ("pool1", "pool2", *(() if a.no_dask else ("dask",))))
    configs = [c[1:] for c in every if c[0] in want]
    walls: dict[str, list[float]] = {c[0]: [] for c in configs}
    cpus: dict[str, list[float]] = {c[0]: [] for c in configs}
    results = {}
    with tempfile.TemporaryDirectory(prefix="campaign_scaling_") as tmp:
        for rep in range(a.repeat):
            for label, workers, dask in configs:
                wall, cpu, rows = _one(base.replace(workers=workers),
                                       Path(tmp) / label.replace(" ", "_").replace(",", ""), dask)
                walls[label].append(wall)
                cpus[label].append(cpu)
                results[label] = rows
                print(f"[{rep + 1}/{a.repeat}] {label:24s}: {a.runs} runs x {a.stop_time:g} s in {wall:7.1f} s wall "
                      f"{cpu:7.1f} s CPU = {60 * a.runs / wall:6.2f} runs/min wall, {60 * a.runs / cpu:6.2f} per "
                      f"CPU-minute; median run {statistics.median(r['wall_s'] for r in rows):.2f} s; "
                      f"load {os.getloadavg()[0]:.2f}", flush=True)
    med = {k: (statistics.median(walls[k]), statistics.median(cpus[k])) for k in walls}
    for label, (w, c) in med.items():
        print(f"median of {len(walls[label])}: {label:24s} {w:7.1f} s wall = {60 * a.runs / w:6.2f} runs/min; "
              f"{c:7.1f} s CPU = {60 * a.runs / c:6.2f} runs per CPU-minute")
    if "pool, 1 worker" in med and "pool, 2 workers" in med:
        w1, w2 = med["pool, 1 worker"][0], med["pool, 2 workers"][0]
        print(f"parallel efficiency at 2 workers: {w1 / (2 * w2):.1%} wall (target >= 90 %)")
    if "dask local, 2 workers" in med and "pool, 2 workers" in med:
        (wd, cd), (w2, c2) = med["dask local, 2 workers"], med["pool, 2 workers"]
        rowsd, rows2 = results["dask local, 2 workers"], results["pool, 2 workers"]
        rd = statistics.median(r["wall_s"] for r in rowsd)
        r2 = statistics.median(r["wall_s"] for r in rows2)
        print(f"dask local vs process pool (2 workers), per run: CPU {cd / a.runs:.3f} vs {c2 / a.runs:.3f} s = "
              f"{cd / c2 - 1:+.1%}; wall {wd / a.runs:.3f} vs {w2 / a.runs:.3f} s = {wd / w2 - 1:+.1%} (both include "
              f"starting the workers); a run inside its worker {rd:.3f} vs {r2:.3f} s = {rd / r2 - 1:+.1%} "
              f"(target <= +5 %)")
        same = [{k: v for k, v in r.items() if k not in C.TIMING_COLUMNS} for r in rowsd] == \
               [{k: v for k, v in r.items() if k not in C.TIMING_COLUMNS} for r in rows2]
        print(f"dask rows equal to the process pool's, timing columns excluded: {same}")
    some = [r for k in ("pool, 2 workers", "pool, 1 worker") if k in results for r in results[k]]
    if some:
        f, later = _setup_split(some)
        loop = statistics.median((r["wall_s"] or 0) - (r["setup_s"] or 0) for r in some)
        print(f"outside the loop: setup (load, extract, instantiate, initialize) median {f:.3f} s for a worker's "
              f"first run, {later:.3f} s for later runs (extraction kept per worker); the rest of a run, median "
              f"{loop:.2f} s")
    print(f"load average (1, 5, 15 min) at start: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; at end: "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()) + f"; {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
