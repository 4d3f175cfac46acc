"""Campaign throughput: 1 and 2 workers of the process pool, and Dask's LocalCluster.

``python benchmarks/campaign_scaling.py [--runs N] [--stop-time T] [--repeat R] [--no-dask]``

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
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim import campaign as C  # noqa: E402


def _one(spec, out: Path, dask: str | None) -> tuple[float, list[dict]]:
    t0 = time.perf_counter()
    res = C.run_campaign(spec, out, overwrite=True, dask=dask)
    return time.perf_counter() - t0, res.rows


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
    a = ap.parse_args()
    base = C.load_spec("robustness").replace(runs=a.runs, stop_time=a.stop_time)
    load0 = os.getloadavg()
    configs = (("pool, 1 worker", 1, None), ("pool, 2 workers", 2, None),
               *((("dask local, 2 workers", 2, "local"),) if not a.no_dask else ()))
    walls: dict[str, list[float]] = {c[0]: [] for c in configs}
    results = {}
    with tempfile.TemporaryDirectory(prefix="campaign_scaling_") as tmp:
        for rep in range(a.repeat):
            for label, workers, dask in configs:
                wall, rows = _one(base.replace(workers=workers),
                                  Path(tmp) / label.replace(" ", "_").replace(",", ""), dask)
                walls[label].append(wall)
                results[label] = (statistics.median(walls[label]), rows)
                print(f"[{rep + 1}/{a.repeat}] {label:24s}: {a.runs} runs x {a.stop_time:g} s in {wall:7.1f} s = "
                      f"{60 * a.runs / wall:6.2f} runs/min; median run "
                      f"{statistics.median(r['wall_s'] for r in rows):.2f} s; load {os.getloadavg()[0]:.2f}",
                      flush=True)
    for label, ws in walls.items():
        m = statistics.median(ws)
        print(f"median of {len(ws)}: {label:24s} {m:7.1f} s = {60 * a.runs / m:6.2f} runs/min")
    w1, rows1 = results["pool, 1 worker"]
    w2, rows2 = results["pool, 2 workers"]
    print(f"parallel efficiency at 2 workers: {w1 / (2 * w2):.1%} (target >= 90 %)")
    if "dask local, 2 workers" in results:
        wd, rowsd = results["dask local, 2 workers"]
        print(f"dask local vs process pool (2 workers): {wd - w2:+.2f} s in all, {(wd - w2) / a.runs:+.3f} s per run "
              f"= {(wd / w2 - 1):+.1%} per run (target <= +5 %; includes starting the LocalCluster)")
        same = [{k: v for k, v in r.items() if k not in C.TIMING_COLUMNS} for r in rowsd] == \
               [{k: v for k, v in r.items() if k not in C.TIMING_COLUMNS} for r in rows2]
        print(f"dask rows equal to the process pool's, timing columns excluded: {same}")
    f, later = _setup_split(rows2 + rows1)
    loop = statistics.median((r["wall_s"] or 0) - (r["setup_s"] or 0) for r in rows1)
    print(f"outside the loop: setup (load, extract, instantiate, initialize) median {f:.3f} s for a worker's first "
          f"run, {later:.3f} s for later runs (extraction kept per worker); the rest of a run, median {loop:.2f} s")
    print(f"load average (1, 5, 15 min) at start: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; at end: "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()) + f"; {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
