#!/usr/bin/env python
"""Wall time of the paper scenario in other engines beside our master, on the same FMUs.

    python benchmarks/engines.py [--stop-time 200] [--repeat 1] [--engines ours-gs,ours-jacobi,...] [--cofmupy-python PY]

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
``cofmupy`` (with ``--cofmupy-python PY``: a Python with cofmupy installed, e.g. a venv of
    its own, ``python -m venv /tmp/cofmupy && /tmp/cofmupy/bin/pip install cofmupy``; this
    project does not install it)
    cofmupy's ``Coordinator`` stepped at 1 ms, Jacobi (cofmupy 1.0 solves a loop by
    Jacobi only: compare it with ``ours-jacobi``).  Three workarounds, each needed for our
    FMUs and none changing what is computed: cofmupy sets every value with ``setReal``
    and reads every output with ``getReal``, so only the Real parameters are given (the
    others must equal their FMUs' start values, checked) and outputs are read with the getter of
    their type (one call per output, as cofmupy does); it initializes each FMU alone,
    so each input is given its connected output's initial value (from one step of ours).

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

ENGINES = ("ours-gs", "ours-jacobi", "libcosim-ssp", "libcosim-osp", "container", "cofmupy")
#: the engines run by default (cofmupy only with --cofmupy-python)
DEFAULT = ENGINES[:-1]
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
elif engine == "cofmupy":
    from cofmupy import Coordinator
    from cofmupy import wrappers

    def step(self, current_time, step_size, input_dict):  # cofmupy's Fmu2Handler.step, outputs read by type
        for name, value in input_dict.items():
            self.fmu.setReal([self.var_name2attr[name].valueReference], value)
        self.fmu.doStep(currentCommunicationPoint=current_time, communicationStepSize=step_size)
        return {{name: self.get_variable(name) for name in self.get_output_names()}}

    wrappers.Fmu2Handler.step = step
    co = Coordinator()
    co.start(target)
    for _ in range(round(stop / 0.001)):
        co.do_step(0.001)
    d = {{n: co.get_variable(tuple(n.split(".", 1))) for n in final}}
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
    if engine == "cofmupy":
        return str(cofmupy_config(s, work / "cofmupy.json"))
    return str(write_container(s, work / "container"))


def cofmupy_config(system, path: Path) -> Path:
    """cofmupy's JSON configuration of ``system`` (Jacobi), with the workarounds of the module's
    docstring: Real parameters only (the others checked against their start values), and each
    input set to its connected output's initial value."""
    import json as _json

    from fmpy import read_model_description

    from cosim.engine.export.common import _parameters, _resolved
    from cosim.engine.master import run

    res = _resolved(system)
    fmus, start_of = [], {}
    for c in system.components:
        fmu = str(res.fmus[c.name])
        md = read_model_description(fmu, validate=False)
        types = {v.name: (v.type, v.start) for v in md.modelVariables}
        init = {}
        for v, text in _parameters(res, c.name):
            kind, start = types[v.name]
            if kind == "Real":
                init[v.name] = float(text)
            elif str(start).lower() != text.lower():
                raise SystemExit(f"cofmupy: {c.name}.{v.name} = {text} differs from its start value {start}, "
                                 f"and cofmupy can set only Reals")
        fmus.append({"id": c.name, "path": fmu, "initialization": init})
        start_of[c.name] = init
    first = run(system.replace(stop_time=system.start_time + system.step, output_interval=system.step,
                               record=[f"{rc.src}.{rc.src_var.name}" for rc in res.connections])).data
    for rc in res.connections:
        start_of[rc.dst][rc.dst_var.name] = float(first[f"{rc.src}.{rc.src_var.name}"][0])
    conns = [{"source": {"id": rc.src, "variable": rc.src_var.name, "unit": rc.src_var.unit or ""},
              "target": [{"id": rc.dst, "variable": rc.dst_var.name, "unit": rc.dst_var.unit or ""}]}
             for rc in res.connections]
    path.write_text(_json.dumps({"root": "", "edge_sep": " -> ", "cosim_method": "jacobi", "iterative": False,
                                 "fmus": fmus, "connections": conns}, indent=1))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "cosim" / "scenarios" / "paper.toml"))
    ap.add_argument("--stop-time", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--engines", default=",".join(DEFAULT))
    ap.add_argument("--cofmupy-python", default=None,
                    help="a Python with cofmupy installed: adds the engine cofmupy")
    args = ap.parse_args(argv)

    from cosim.build import ensure_built

    ensure_built()
    engines = [e for e in args.engines.split(",") if e]
    if args.cofmupy_python and "cofmupy" not in engines:
        engines.append("cofmupy")
    if "cofmupy" in engines and not args.cofmupy_python:
        raise SystemExit("the engine cofmupy needs --cofmupy-python PY (a Python with cofmupy installed)")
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
                python = args.cofmupy_python if engine == "cofmupy" else sys.executable
                cp = subprocess.run([python, "-c", code], capture_output=True, text=True)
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
            base = "ours-jacobi" if engine == "cofmupy" else "ours-gs"  # cofmupy runs Jacobi only
            ratio = (f"{cpu / cpu_medians[base]:5.2f}x {base} CPU, {med / medians[base]:5.2f}x wall"
                     if base in medians else "")
            fin = final[engine]
            peaks = " ".join(f"{k.split('.')[-1]}={v:.3f}" for k, v in fin.items() if "xi_peak" in k)
            print(f"{engine:14s} {cpu:7.2f} s CPU {med:7.2f} s wall  {cpu / steps * 1e6:6.1f} us/step CPU  {ratio:32s} "
                  f"(runs: {', '.join(f'{w:.2f}' for w in walls[engine])})  peak|xi|: {peaks}  "
                  f"violations={fin['controller.funnel.violations']:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
