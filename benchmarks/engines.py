#!/usr/bin/env python
"""Wall time of the paper scenario in other engines beside our master, on the same FMUs.

    python benchmarks/engines.py [--stop-time 200] [--repeat 1] [--engines ours-gs,ours-jacobi,...]

Engines (each run in a fresh Python process, so that no engine reuses
another's loaded FMUs or imported slave modules):

``ours-gs``, ``ours-jacobi``
    :func:`cosim.master.run`, Gauss-Seidel (the paper's order) or Jacobi.
``libcosim-ssp``
    libcosimpy on the exported ``.ssp`` (fixed-step, ``numWorkerThreads=0``:
    FMUs stepped in the calling thread).
``libcosim-osp``
    libcosimpy on the exported ``OspSystemStructure.xml`` (fixed-step, the
    default worker-thread pool: OSP files cannot set it).
``container``
    ``fmpy.simulate_fmu`` on the container FMU (fmu-manipulation-toolbox,
    sequential = Gauss-Seidel in the paper's order), communication step 10 ms,
    internal step 1 ms.

With ``--repeat N`` the engines are alternated N times (each round runs every
engine once), so that other load on the machine hits them alike.  Every engine records pose.x/y/z and tau.X/M/N every 10 ms and the final
peak |xi| and funnel violations.  Prints the CPU time (the child's, all its
threads) and the wall time of each run (loading, initialization, stepping and
recording), their medians, microseconds per 1-ms step, and the ratios to
``ours-gs``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "fmu_sources"), str(ROOT / "fmu_sources" / "auvppc_models")]

ENGINES = ("ours-gs", "ours-jacobi", "libcosim-ssp", "libcosim-osp", "container")
RECORD = ["plant.pose.x", "plant.pose.y", "plant.pose.z", "controller.tau.X", "controller.tau.M",
          "controller.tau.N"]
FINAL = [f"controller.xi_peak.{c}" for c in "dotuqr"] + ["controller.funnel.violations"]

CHILD = r'''
import json, sys, time
sys.path[:0] = {paths!r}
engine, target, stop = {engine!r}, {target!r}, {stop!r}
record, final = {record!r}, {final!r}
t0, c0 = time.perf_counter(), time.process_time()
if engine.startswith("ours"):
    from cosim.engine.master import run
    from cosim import scenarios
    s = scenarios.load(target, {{"system.stop_time": stop,
                             "system.algorithm": "jacobi" if engine == "ours-jacobi" else "gauss-seidel"}})
    s = s.replace(record=record + final, output_interval=0.01)
    d = run(s).data
elif engine.startswith("libcosim"):
    from cosim.engine.export import run_libcosim
    d = run_libcosim(target, stop, record + final, 0.01)
else:
    import fmpy
    d = fmpy.simulate_fmu(target, stop_time=stop, output_interval=0.01, output=record + final)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
print("RESULT " + json.dumps({{"wall": wall, "cpu": cpu, "final": {{n: float(d[n][-1]) for n in final}}}}))
'''


def prepare(engine: str, scenario: Path, work: Path) -> str:
    from cosim.build import ensure_built
    from cosim.engine.export import write_container, write_osp, write_ssp
    from cosim.engine.system import load_system

    if engine.startswith("ours"):
        return str(scenario)
    s = load_system(scenario, fmu_dir=ensure_built())
    if engine == "libcosim-ssp":
        return str(write_ssp(s, work / "ssp"))
    if engine == "libcosim-osp":
        return str(write_osp(s, work / "osp")[0])
    return str(write_container(s, work / "container"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "cosim" / "scenarios" / "paper.toml"))
    ap.add_argument("--stop-time", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--engines", default=",".join(ENGINES))
    args = ap.parse_args(argv)

    from cosim.build import ensure_built

    ensure_built()
    engines = [e for e in args.engines.split(",") if e]
    unknown = set(engines) - set(ENGINES)
    if unknown:
        raise SystemExit(f"unknown engines {sorted(unknown)}; use {', '.join(ENGINES)}")
    steps = round(args.stop_time / 0.001)
    medians: dict[str, float] = {}
    cpu_medians: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="engines-") as tmp:
        work = Path(tmp)
        targets = {engine: prepare(engine, Path(args.scenario), work) for engine in engines}
        walls: dict[str, list[float]] = {e: [] for e in engines}
        cpus: dict[str, list[float]] = {e: [] for e in engines}
        final: dict[str, dict] = {}
        errors: dict[str, str] = {}
        for r in range(args.repeat):  # alternated: a burst of other load hits every engine alike
            for engine in engines:
                if engine in errors:
                    continue
                code = CHILD.format(paths=[str(ROOT), str(ROOT / "fmu_sources")], engine=engine,
                                    target=targets[engine], stop=args.stop_time, record=RECORD, final=FINAL)
                cp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
                line = next((ln for ln in cp.stdout.splitlines() if ln.startswith("RESULT ")), None)
                if cp.returncode or line is None:
                    errors[engine] = " | ".join((cp.stderr or cp.stdout).strip().splitlines()[-3:])
                    continue
                out = json.loads(line[7:])
                walls[engine].append(out["wall"])
                cpus[engine].append(out["cpu"])
                final[engine] = out["final"]
                print(f"[{r + 1}/{args.repeat}] {engine}: {out['cpu']:.2f} s CPU, {out['wall']:.2f} s wall", flush=True)
        for engine in engines:
            if engine in errors:
                print(f"{engine:14s} FAILED: {errors[engine]}")
                continue
            med, cpu = statistics.median(walls[engine]), statistics.median(cpus[engine])
            medians[engine], cpu_medians[engine] = med, cpu
            ratio = (f"{cpu / cpu_medians['ours-gs']:5.2f}x ours-gs CPU, {med / medians['ours-gs']:5.2f}x wall"
                     if "ours-gs" in medians else "")
            fin = final[engine]
            peaks = " ".join(f"{k.split('.')[-1]}={v:.3f}" for k, v in fin.items() if "xi_peak" in k)
            print(f"{engine:14s} {cpu:7.2f} s CPU {med:7.2f} s wall  {cpu / steps * 1e6:6.1f} us/step CPU  {ratio:32s} "
                  f"(runs: {', '.join(f'{w:.2f}' for w in walls[engine])})  peak|xi|: {peaks}  "
                  f"violations={fin['controller.funnel.violations']:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
