#!/usr/bin/env python
"""Speed of the paper scenario: co-simulation of the four FMUs vs a
monolithic pure-Python loop of the same closed loop, in one process.

    python benchmarks/paper_speed.py [--stop-time 200] [--repeat 3] [--jacobi] [--profile] [--no-cli] [--supervised]

Prints, for each variant, the median over ``--repeat`` runs of the
microseconds per macro-step and the real-time factor, and the ratio
co-simulation / monolithic.  The monolithic loop uses the same core
functions (plant RK4, PPC law, waves, trajectory), the same step and the same
exchange; both record every 10 ms.  ``--profile`` adds a cProfile of one
co-simulation run (top functions by own time).  A third line calls the
four slave classes directly from Python (no FMI layer), which splits the
co-simulation's overhead into the slave layer and the FMI bridge plus master.
The whole CLI (``python -m cosim run``, in a child process: start, imports,
run, results.csv, summary.json, figures) is timed too, its ratio to the
monolithic loop printed, and the CSV writer and the figures timed alone.
Every figure is CPU time (other jobs may share the cores) beside wall time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "fmu_sources"), str(ROOT / "fmu_sources" / "auvppc_models")]

from cosim.build import ensure_built  # noqa: E402
from cosim.cli import SCENARIOS  # noqa: E402
from cosim.engine.master import run  # noqa: E402
from cosim.oracles.monolithic import run_monolithic  # noqa: E402
from cosim.engine.system import apply_overrides, load_system  # noqa: E402


def params_by_model(system) -> dict[str, dict]:
    return {Path(str(c.fmu)).stem: dict(c.parameters) for c in system.components}


def time_cosim(system, repeat: int) -> list[tuple[float, float, int]]:
    out = []
    for _ in range(repeat):
        c0 = time.process_time()
        r = run(system)
        out.append((r.wall_time, time.process_time() - c0, r.steps))
    return out


def time_mono(system, repeat: int) -> list[tuple[float, float, int]]:
    p = params_by_model(system)
    every = max(1, int(round((system.output_interval or system.step) / system.step)))
    out = []
    for _ in range(repeat):
        c0 = time.process_time()
        r = run_monolithic(p.get("AuvPlant"), p.get("PpcController"), p.get("OceanDisturbance"),
                           p.get("ReferenceTrajectory"), step=system.step, stop_time=system.stop_time,
                           start_time=system.start_time, algorithm=system.algorithm, record_every=every)
        out.append((r.wall_time, time.process_time() - c0, r.steps))
    return out


def time_slaves_direct(system, repeat: int) -> list[tuple[float, float, int]]:
    """The four slave classes called directly from Python, in the master's
    Gauss-Seidel pattern (set, doStep, get), with no FMI layer at all: the
    slave layer's own cost, without pythonfmu's C bridge or the master."""
    import importlib

    p = params_by_model(system)
    pose = ["pose.x", "pose.y", "pose.z"] + [f"pose.R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    feed = pose + ["nu.u", "nu.q", "nu.r"]
    src = [f"wave.{d}" for d in "XYZKMN"] + [f"current.{c}" for c in "xyz"]
    out = []
    for _ in range(repeat):
        sl = {}
        for m in ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory"):
            s = getattr(importlib.import_module(m), m)(instance_name=m)
            s.setup_experiment(system.start_time, None, None)
            s.enter_initialization_mode()
            for k, val in p.get(m, {}).items():
                s._v[s.vr(k)] = val
            sl[m] = s
        P, C, D, R = (sl[m] for m in ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory"))
        for s in (P, D, R):
            s.exit_initialization_mode()
        pv, cv = [P.vr(n) for n in feed], [C.vr(n) for n in feed]
        rv, crv = [R.vr(f"ref.{c}") for c in "xyz"], [C.vr(f"ref.{c}") for c in "xyz"]
        ct, pt = [C.vr(f"tau.{c}") for c in "XMN"], [P.vr(f"tau.{c}") for c in "XMN"]
        dv, pd = [D.vr(n) for n in src], [P.vr(n) for n in src]
        C.set_real(cv, P.get_real(pv))
        C.set_real(crv, R.get_real(rv))
        C.exit_initialization_mode()
        h, t0, n = system.step, system.start_time, int(round((system.stop_time - system.start_time) / system.step))
        w0, c0 = time.perf_counter(), time.process_time()
        for k in range(n):
            t = t0 + k * h
            C.set_real(cv, P.get_real(pv))
            C.set_real(crv, R.get_real(rv))
            C.do_step(t, h)
            P.set_real(pt, C.get_real(ct))
            P.set_real(pd, D.get_real(dv))
            P.do_step(t, h)
            D.do_step(t, h)
            R.do_step(t, h)
        out.append((time.perf_counter() - w0, time.process_time() - c0, n))
    return out


def time_cli(scenario: str, stop_time: float | None, repeat: int) -> list[tuple[float, float, int]]:
    """``python -m cosim run SCENARIO`` in a child process, as a user runs it:
    the interpreter's start, the imports, the run, results.csv, summary.json
    and the figures.  CPU time from ``RUSAGE_CHILDREN`` (user + system)."""
    import resource
    import subprocess
    import tempfile

    cmd = [sys.executable, "-m", "cosim", "run", scenario]
    if stop_time is not None:
        cmd += ["--set", f"system.stop_time={stop_time}"]
    out = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="paper_speed_cli_") as tmp:
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            w0 = time.perf_counter()
            subprocess.run(cmd + ["--out", str(Path(tmp) / "out")], cwd=ROOT, check=True,
                           stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - w0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        out.append((wall, cpu, 0))
    return out


def time_outputs(system, repeat: int) -> dict[str, list[tuple[float, float]]]:
    """(wall, CPU) [s] of each part of what ``cosim run`` writes after the loop, in this process:
    results.csv; summary.json, the figures and report.html together (as ``run`` writes them, into a
    folder that holds results.csv and system.toml); and report.html alone, written again (from the
    recording in memory, as ``run`` writes it)."""
    import tempfile

    from cosim.engine.io import write_text
    from cosim.engine.system import dump_system
    from cosim.outputs import write_outputs
    from cosim.report import write_report

    r = run(system)
    parts: dict[str, list[tuple[float, float]]] = {"results.csv": [], "summary.json + figures + report.html": [],
                                                    "report.html alone": []}
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="paper_speed_out_") as tmp:
            write_text(Path(tmp) / "system.toml", dump_system(r.system))
            for label, call in (("results.csv", lambda: r.write_csv(Path(tmp) / "results.csv")),
                                ("summary.json + figures + report.html", lambda: write_outputs(r, system, Path(tmp))),
                                ("report.html alone", lambda: write_report(Path(tmp), r.data))):
                w0, c0 = time.perf_counter(), time.process_time()
                call()
                parts[label].append((time.perf_counter() - w0, time.process_time() - c0))
    return parts


def _cpu() -> float:
    """CPU time [s] of this process and of its waited-for children (a supervised run's child)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def time_supervision(system, repeat: int) -> None:
    """In process vs supervised (``run(..., supervise=True)``: the FMUs in a forked child that
    publishes every FMI call), alternated so that a change of the machine's load hits both alike.

    CPU time, not wall time, so that the other processes of a loaded machine do not count (this
    process's and its waited-for children's).  Each mode runs the scenario and a 10-step run of
    it; the difference is the CPU per macro-step without the fixed cost of a run (loading,
    fork, copy-on-write of the parent's pages, teardown), which is printed apart.  Then the cost
    of publishing alone: FMI calls per step times a microbenchmark of one publish.
    """
    short = apply_overrides(system, {"system.stop_time": system.start_time + 10 * system.step})
    per_step: dict[bool, list[float]] = {False: [], True: []}
    fixed: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(repeat):
        for sup in (False, True):
            c = _cpu()
            r0 = run(short, supervise=sup)
            c0 = _cpu() - c
            c = _cpu()
            r1 = run(system, supervise=sup)
            c1 = _cpu() - c
            per_step[sup].append((c1 - c0) / (r1.steps - r0.steps) * 1e6)
            fixed[sup].append(c0)
    ia, sb = per_step[False], per_step[True]
    diff = statistics.median(y - x for x, y in zip(ia, sb))
    print(f"{'CPU per step, in process':34s} {statistics.median(ia):8.1f} us   ({', '.join(f'{x:.1f}' for x in ia)})")
    print(f"{'CPU per step, supervised':34s} {statistics.median(sb):8.1f} us   ({', '.join(f'{x:.1f}' for x in sb)})")
    print(f"{'supervised - in process (paired)':34s} {diff:8.2f} us/step   "
          f"({100 * diff / statistics.median(ia):.1f} %)")
    print(f"{'CPU of a 10-step run, in process':34s} {statistics.median(fixed[False]):8.3f} s")
    print(f"{'CPU of a 10-step run, supervised':34s} {statistics.median(fixed[True]):8.3f} s")
    calls, ns = calls_per_step(system), publish_cost_ns()
    print(f"{'FMI calls per macro-step':34s} {calls:8.1f}")
    print(f"{'publishing, per call (microbench)':34s} {ns:8.1f} ns   -> {calls * ns / 1000:.2f} us/step "
          f"({100 * calls * ns / 1000 / statistics.median(ia):.2f} % of the in-process CPU per step)")


def calls_per_step(system) -> float:
    """FMI calls per macro-step of the stepping loop: a short in-process run with counting raw functions."""
    from cosim.engine.fmi import fmi2

    count = [0]
    original = fmi2.Library2.raw_functions

    def counting(lib):
        def wrap(f):
            def call(*a):
                count[0] += 1
                return f(*a)
            return call
        return {k: wrap(f) for k, f in original(lib).items()}

    short = apply_overrides(system, {"system.stop_time": system.start_time + 1000 * system.step})
    fmi2.Library2.raw_functions = counting
    try:
        r = run(short)
    finally:
        fmi2.Library2.raw_functions = original
    return count[0] / r.steps


def publish_cost_ns(n: int = 200_000, repeat: int = 5) -> float:
    """Median extra time [ns] of a call through :meth:`Board.publishing`'s wrapper over the same raw
    ctypes call (``labs`` of the C library, a call that does nothing measurable itself), in CPU time."""
    import ctypes

    from cosim.engine.master.supervise import Board

    f = ctypes.CDLL(None).labs
    f.restype, f.argtypes = ctypes.c_long, None
    x = ctypes.c_long(3)
    g = Board(["u"]).publishing(0, {"fmi2DoStep": f})["fmi2DoStep"]
    diffs = []
    for _ in range(repeat):  # CPU time: a loaded machine's other processes do not count
        t = time.process_time()
        for _ in range(n):
            f(x)
        raw = time.process_time() - t
        t = time.process_time()
        for _ in range(n):
            g(x)
        diffs.append((time.process_time() - t - raw) / n * 1e9)
    return statistics.median(diffs)


def report(label: str, runs, sim_time: float) -> float:
    """Print the medians of one variant; return its CPU us per macro-step
    (the figure compared, since other jobs may share the cores)."""
    us = statistics.median(w / n * 1e6 for w, _, n in runs)
    cpu = statistics.median(c / n * 1e6 for _, c, n in runs)
    wall = statistics.median(w for w, _, _ in runs)
    print(f"{label:34s} {cpu:8.1f} us/step CPU {us:8.1f} wall   {sim_time / wall:7.1f}x real time   "
          f"(median of {len(runs)}: {', '.join(f'{w:.2f}' for w, _, _ in runs)} s wall)")
    return cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--stop-time", type=float, default=None, help="default: the scenario's (200 s)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jacobi", action="store_true", help="also time the Jacobi co-simulation")
    ap.add_argument("--profile", action="store_true", help="cProfile one co-simulation run")
    ap.add_argument("--no-cli", action="store_true", help="skip the whole-CLI runs (python -m cosim run)")
    ap.add_argument("--supervised", action="store_true",
                    help="only: in-process vs supervised runs, alternated (the cost of surviving crashes)")
    args = ap.parse_args(argv)
    ensure_built()
    system = load_system(SCENARIOS / f"{args.scenario}.toml", fmu_dir=ensure_built())
    if args.stop_time is not None:
        system = apply_overrides(system, {"system.stop_time": args.stop_time})
    sim = system.stop_time - system.start_time
    print(f"scenario {system.name}: {sim:g} s at h = {system.step:g} s "
          f"({int(round(sim / system.step))} macro-steps), recording every {system.output_interval} s")
    if args.supervised:
        time_supervision(system, args.repeat)
        return 0
    co = report(f"co-simulation ({system.algorithm})", time_cosim(system, args.repeat), sim)
    mono = report("monolithic loop (same core)", time_mono(system, args.repeat), sim)
    print(f"{'ratio co-simulation / monolithic':34s} {co / mono:8.2f}   (CPU)")
    if not args.no_cli:
        n = int(round(sim / system.step))
        cli = time_cli(args.scenario, args.stop_time, args.repeat)
        cpu = statistics.median(c for _, c, _ in cli)
        wall = statistics.median(w for w, _, _ in cli)
        print(f"{'python -m cosim run ' + args.scenario:34s} {cpu / n * 1e6:8.1f} us/step CPU {wall / n * 1e6:8.1f} "
              f"wall   ({cpu:.2f} s CPU, {wall:.2f} s wall: start, imports, run, CSV, summary, figures)")
        print(f"{'ratio CLI / monolithic':34s} {cpu / n * 1e6 / mono:8.2f}   (CPU; target <= 2.5)")
        for label, ts in time_outputs(system, args.repeat).items():
            c = statistics.median(c for _, c in ts)
            print(f"  of which {label:37s} {c:6.2f} s CPU {statistics.median(w for w, _ in ts):6.2f} s wall "
                  f"({100 * c / cpu:.1f} % of the CLI's CPU)")
        print(f"README: whole CLI / monolithic loop, CPU (python -m cosim run {args.scenario}, {sim:g} s, median of "
              f"{args.repeat}): {cpu / n * 1e6 / mono:.2f}x, co-simulation alone {co / mono:.2f}x (target <= 2.5x)")
    if system.algorithm == "gauss-seidel":
        direct = report("slave classes called directly", time_slaves_direct(system, args.repeat), sim)
        print(f"  of the {co - mono:.1f} us/step above the monolithic loop: slave layer {direct - mono:.1f}, "
              f"pythonfmu C bridge + master {co - direct:.1f}")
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
