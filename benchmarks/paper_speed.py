#!/usr/bin/env python
"""Speed of the paper scenario: co-simulation of the four FMUs vs a
monolithic pure-Python loop of the same closed loop, in one process.

    python benchmarks/paper_speed.py [--stop-time 200] [--repeat 3] [--jacobi] [--profile]

Prints, for each variant, the median over ``--repeat`` runs of the
microseconds per macro-step and the real-time factor, and the ratio
co-simulation / monolithic.  The monolithic loop uses the same core
functions (plant RK4, PPC law, waves, trajectory), the same step and the same
exchange; both record every 10 ms.  ``--profile`` adds a cProfile of one
co-simulation run (top functions by own time).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "fmu_sources")]

from cosim.build import DEFAULT_DEST, ensure_built  # noqa: E402
from cosim.cli import SCENARIOS  # noqa: E402
from cosim.master import run  # noqa: E402
from cosim.monolithic import run_monolithic  # noqa: E402
from cosim.system import apply_overrides, load_system  # noqa: E402


def params_by_model(system) -> dict[str, dict]:
    return {Path(str(c.fmu)).stem: dict(c.parameters) for c in system.components}


def time_cosim(system, repeat: int) -> list[tuple[float, int]]:
    out = []
    for _ in range(repeat):
        r = run(system)
        out.append((r.wall_time, r.steps))
    return out


def time_mono(system, repeat: int) -> list[tuple[float, int]]:
    p = params_by_model(system)
    every = max(1, int(round((system.output_interval or system.step) / system.step)))
    out = []
    for _ in range(repeat):
        r = run_monolithic(p.get("AuvPlant"), p.get("PpcController"), p.get("OceanDisturbance"),
                           p.get("ReferenceTrajectory"), step=system.step, stop_time=system.stop_time,
                           start_time=system.start_time, algorithm=system.algorithm, record_every=every)
        out.append((r.wall_time, r.steps))
    return out


def report(label: str, runs, sim_time: float) -> float:
    us = statistics.median(w / n * 1e6 for w, n in runs)
    wall = statistics.median(w for w, _ in runs)
    print(f"{label:34s} {us:8.1f} us/step   {sim_time / wall:7.1f}x real time   "
          f"(median of {len(runs)}: {', '.join(f'{w:.2f}' for w, _ in runs)} s)")
    return us


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--stop-time", type=float, default=None, help="default: the scenario's (200 s)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jacobi", action="store_true", help="also time the Jacobi co-simulation")
    ap.add_argument("--profile", action="store_true", help="cProfile one co-simulation run")
    args = ap.parse_args(argv)
    ensure_built(DEFAULT_DEST)
    system = load_system(SCENARIOS / f"{args.scenario}.toml")
    if args.stop_time is not None:
        system = apply_overrides(system, {"system.stop_time": args.stop_time})
    sim = system.stop_time - system.start_time
    print(f"scenario {system.name}: {sim:g} s at h = {system.step:g} s "
          f"({int(round(sim / system.step))} macro-steps), recording every {system.output_interval} s")
    co = report(f"co-simulation ({system.algorithm})", time_cosim(system, args.repeat), sim)
    mono = report("monolithic loop (same core)", time_mono(system, args.repeat), sim)
    print(f"{'ratio co-simulation / monolithic':34s} {co / mono:8.2f}")
    if args.jacobi:
        sj = apply_overrides(system, {"system.algorithm": "jacobi"})
        cj = report("co-simulation (jacobi)", time_cosim(sj, args.repeat), sim)
        print(f"{'ratio jacobi / monolithic':34s} {cj / mono:8.2f}")
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        run(system)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
