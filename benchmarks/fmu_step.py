#!/usr/bin/env python
"""Microseconds per set + doStep + get of each FMU alone, against the bridge's floor.

    python benchmarks/fmu_step.py [--steps 20000] [--repeat 5] [--old DIR] [--best] [--models M ...]

Per FMU, three builds are stepped the way the master steps them (raw ctypes
``fmi2SetReal`` of every Real input, ``fmi2DoStep`` at 1 ms, ``fmi2GetReal``
of every Real output, into preallocated arrays, no ``argtypes``):

- ``floor``: a no-op pythonfmu FMU with the same numbers of variables of each
  type and causality (``get_real`` returns a list of zeros, ``set_real`` and
  ``do_step`` do nothing): what pythonfmu 0.7.0's C bridge costs by itself;
- ``old`` (with ``--old DIR``, a checkout of another revision): its FMU;
- ``ours``: this checkout's FMU.

``core`` is the pure-core work of one step of the model (the calls its
``do_step`` makes into :mod:`auvppc`, in a plain loop, no FMI, no slave), so
``ours - floor - core`` is what the slave layer itself costs per step.  Each
figure is CPU time of the stepping thread (``time.thread_time``: other
processes on the machine slow it less than wall time): per run, the median of
10 bursts; then the median over ``--repeat`` runs (with ``--best``, the fastest burst of all
runs and the fastest core run instead: on a loaded machine, what the load adds is dropped).  The variants are
alternated, each run in a fresh child process (two pythonfmu FMUs with one
script name cannot share a process).

    python benchmarks/fmu_step.py --direct [--callgrind] [--steps N] [--models M ...]

steps the slave *classes* directly from Python instead (no FMU, no C bridge), the way the bridge
calls them (a fresh list of value references and one of values per call): ``ours`` against a no-op
class (``floor``) and the pure-core loop (``core``), so ``ours - floor - core`` is the slave layer.
With ``--callgrind`` each figure is instructions per step under ``valgrind --tool=callgrind``
(deterministic, whatever the load: the difference of a run of 2N steps and one of N, divided by
N, so start-up and imports cancel); without it, CPU microseconds per step.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
H = 1e-3
#: admissible controller inputs: the paper's start, p(0) = (-65, -15, 5) m, yaw +90 deg, p_d(0) = (-50, 0, 0) m
CTRL_INPUTS = {"pose.x": -65.0, "pose.y": -15.0, "pose.z": 5.0, "pose.R11": 0.0, "pose.R12": -1.0,
               "pose.R21": 1.0, "pose.R22": 0.0, "pose.R33": 1.0, "ref.x": -50.0}
ALLOC_INPUTS = {"tau.X": 20.0, "tau.M": 1.0, "tau.N": -1.0, "nu.u": 1.5}

FLOOR = '''
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

SPECS = {specs!r}
_TYPES = {{"Real": Real, "Integer": Integer, "Boolean": Boolean}}
_ZERO = {{"Real": 0.0, "Integer": 0, "Boolean": False}}


class {name}(Fmi2Slave):
    """No-op FMU with the variable counts of {model}: the bridge's floor."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, kind, causality in SPECS:
            kw = dict(causality=getattr(Fmi2Causality, causality), getter=lambda k=kind: _ZERO[k],
                      setter=lambda x: None)
            disc = Fmi2Variability.continuous if kind == "Real" else Fmi2Variability.discrete
            if causality == "parameter":
                kw.update(variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact, start=_ZERO[kind])
            elif causality == "output":
                kw.update(variability=disc, initial=Fmi2Initial.calculated)
            else:
                kw.update(variability=disc, start=_ZERO[kind])
            self.register_variable(_TYPES[kind](name, **kw), nested=False)

    def get_real(self, vrs):
        return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        pass

    def do_step(self, current_time, step_size):
        return True
'''


def scripts(sources: Path) -> Path:
    """The directory of the slave scripts in a ``fmu_sources`` (flat, or in ``auvppc_models/``)."""
    return sources / "auvppc_models" if (sources / "auvppc_models" / "AuvPlant.py").is_file() else sources


def _specs(model: str) -> list[tuple[str, str, str]]:
    sys.path[:0] = [str(scripts(ROOT / "fmu_sources")), str(ROOT / "fmu_sources")]
    import importlib

    mod = importlib.import_module(model)
    return [(v.name, v.kind, v.causality) for v in mod.VARIABLES]


def build(sources: Path, dest: Path, models) -> dict[str, Path]:
    """``{model: FMU}`` built from the slave scripts and packages of ``sources`` (a ``fmu_sources``)."""
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    for m in models:
        out[m] = Path(FmuBuilder.build_FMU(scripts(sources) / f"{m}.py", dest=dest,
                                           project_files=[sources / "auvppc", sources / "auvppc_fmi"], **OPTIONS))
    return out


def build_floors(dest: Path, models) -> dict[str, Path]:
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    for m in models:
        name = f"Floor{m}"
        script = dest / f"{name}.py"
        script.write_text(FLOOR.format(specs=_specs(m), name=name, model=m))
        out[m] = Path(FmuBuilder.build_FMU(script, dest=dest))
    return out


# --------------------------------------------------------------------------- the child: one timed run

def child(path: str, model: str, steps: int) -> dict:
    from ctypes import c_double, c_int, c_size_t, c_uint, c_void_p

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(path, validate=False)
    mvs = md.modelVariables
    r_in = [v for v in mvs if v.causality == "input" and v.type == "Real"]
    r_out = [v for v in mvs if v.causality == "output" and v.type == "Real"]
    start = {**(CTRL_INPUTS if model in ("PpcController", "LosPidController") else {}),
             **(ALLOC_INPUTS if model == "WrenchAllocator" else {})}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    if r_in:
        s.setReal([v.valueReference for v in r_in],
                  [start.get(v.name, float(v.start) if v.start is not None else 0.0) for v in r_in])
    s.exitInitializationMode()
    lib = s.dll
    fns = {}
    for name in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"):
        f = lib[name]
        f.restype, f.argtypes = c_int, None
        fns[name] = f
    setr, dostep, getr = fns["fmi2SetReal"], fns["fmi2DoStep"], fns["fmi2GetReal"]
    comp = c_void_p(s.component)
    n_in, n_out = len(r_in), len(r_out)
    vin = (c_uint * max(1, n_in))(*[v.valueReference for v in r_in])
    xin = (c_double * max(1, n_in))(*[start.get(v.name, float(v.start) if v.start is not None else 0.0)
                                       for v in r_in])
    vout = (c_uint * max(1, n_out))(*[v.valueReference for v in r_out])
    xout = (c_double * max(1, n_out))()
    nin, nout, tv, hv, yes = c_size_t(n_in), c_size_t(n_out), c_double(0.0), c_double(H), c_int(1)
    k = 0

    def loop(n: int) -> None:
        nonlocal k
        for _ in range(n):
            tv.value = k * H
            if n_in and setr(comp, vin, nin, xin) > 1:
                raise RuntimeError(f"{model}: fmi2SetReal failed at step {k}")
            if dostep(comp, tv, hv, yes) > 1:
                raise RuntimeError(f"{model}: fmi2DoStep failed at step {k}")
            if getr(comp, vout, nout, xout) > 1:
                raise RuntimeError(f"{model}: fmi2GetReal failed at step {k}")
            k += 1

    loop(200)  # warm-up
    bursts, cpu = 10, []
    w0 = time.perf_counter()
    for _ in range(bursts):
        c0 = time.thread_time()
        loop(steps // bursts)
        cpu.append((time.thread_time() - c0) / (steps // bursts))
    wall = (time.perf_counter() - w0) / (bursts * (steps // bursts))
    dostep_only_c0 = time.thread_time()
    for _ in range(steps // 4):
        tv.value = k * H
        dostep(comp, tv, hv, yes)
        k += 1
    dcpu = time.thread_time() - dostep_only_c0
    s.terminate()
    s.freeInstance()
    return {"us": statistics.median(cpu) * 1e6, "min_us": min(cpu) * 1e6, "wall_us": wall * 1e6,
            "dostep_us": dcpu / (steps // 4) * 1e6, "n_in": n_in, "n_out": n_out}


def core_us(sources: str, model: str, steps: int) -> float:
    """CPU microseconds per step of the pure-core calls the model's doStep makes (no slave, no FMI),
    with the core of ``sources`` (a ``fmu_sources`` directory)."""
    sys.path[:0] = [sources]
    from auvppc import allocation, control, disturbance, funnel, lospid, paper, plant, remus100, so3, trajectory
    from auvppc.vehicle import TORPEDO_215

    P0, R0 = paper.P0, paper.R0
    if model == "AuvPlant":
        par, x, U = TORPEDO_215.as_tuple(), plant.initial_state(P0, R0, (0.0,) * 6), (0.0,) * 12

        def one(t):
            nonlocal x
            x = plant.advance(t, x, U, par, H, 0.001)
            R = plant.rotation(x)
            so3.rot_to_euler_zyx(R)
    elif model == "Remus100Plant":
        c = remus100.REMUS100.compile()
        x, U = remus100.initial_state(P0, R0, (0.0,) * 6, (0.0,) * 3), (0.0,) * 12

        def one(t):
            nonlocal x
            x = remus100.advance(t, x, U, c, H, 0.01)
            R = remus100.rotation(x)
            so3.rot_to_euler_zyx(R)
            ur, vr, wr = remus100.relative_velocity(x, U)
            remus100.actuator_forces(x[13], x[14], x[15], ur, vr, wr, c)
    elif model == "PpcController":
        law, mon = control.PpcLaw(control.PpcParams()), funnel.FunnelMonitor()

        def one(t):
            out = law.evaluate(t, -65.0, -15.0, 5.0, R0, 0.0, 0.0, 0.0, -50.0, 0.0, 0.0)
            mon.update(t, out[3], out[5])  # the funnel bookkeeping of the FMU's doStep
    elif model == "LosPidController":
        law = lospid.LosPidLaw(lospid.LosPidParams())
        st = law.initial_state(0.0, (-50.0, 0.0, 0.0))

        def one(t):
            nonlocal st
            out = law.evaluate(st, t, -65.0, -15.0, 5.0, R0, 0.0, 0.0, 0.0, -50.0, 0.0, 0.0)
            st = law.advance(st, out, H)
    elif model == "OceanDisturbance":
        P = disturbance.DisturbanceParams()
        table, drift = disturbance.draw_waves(P), disturbance.CurrentDrift(P)

        def one(t):
            drift.advance(H)
            drift.current() + disturbance.waves(t + H, table)
    elif model == "ReferenceTrajectory":
        traj = trajectory.Trajectory(trajectory.TrajectoryParams())

        def one(t):
            traj(t + H)
    elif model == "WrenchAllocator":
        alloc = allocation.Allocator(allocation.AllocatorParams())

        def one(t):
            alloc.allocate(20.0, 1.0, -1.0, 1.5, 0.0, 0.0)
    else:
        raise ValueError(f"no core loop for {model!r}; add one to core_us()")
    for k in range(200):
        one(k * H)
    c0 = time.thread_time()
    for k in range(steps):
        one(k * H)
    return (time.thread_time() - c0) / steps * 1e6


# --------------------------------------------------------------------------- direct: the slave classes

class _NoOp:
    """The floor of the direct mode: the three callbacks doing nothing (as the floor FMU's)."""

    def get_real(self, vrs):
        return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        pass

    def do_step(self, current_time, step_size):
        return True


def direct_child(model: str, variant: str, steps: int) -> float:
    """CPU microseconds per step of ``variant`` (ours, floor or core) of ``model`` stepped directly
    (after 200 warm-up steps); under callgrind only the instruction count matters."""
    if variant == "core":
        return core_us(str(ROOT / "fmu_sources"), model, steps)
    sys.path[:0] = [str(scripts(ROOT / "fmu_sources")), str(ROOT / "fmu_sources")]
    import importlib

    mod = importlib.import_module(model)
    specs = mod.VARIABLES
    r_in = [i for i, v in enumerate(specs) if v.causality == "input" and v.kind == "Real"]
    r_out = [i for i, v in enumerate(specs) if v.causality == "output" and v.kind == "Real"]
    start = {**(CTRL_INPUTS if model in ("PpcController", "LosPidController") else {}),
             **(ALLOC_INPUTS if model == "WrenchAllocator" else {})}
    xin = [start.get(specs[i].name, float(specs[i].start) if specs[i].start is not None else 0.0) for i in r_in]
    s = getattr(mod, model)(instance_name="bench", resources=".", logger=0, visible=False)
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    if r_in:
        s.set_real(list(r_in), list(xin))
    s.exit_initialization_mode()
    if variant == "floor":
        s = _NoOp()
    setr, dostep, getr = s.set_real, s.do_step, s.get_real
    k = 0

    def loop(n: int) -> None:
        nonlocal k
        for _ in range(n):
            if r_in:
                setr(list(r_in), list(xin))
            if dostep(k * H, H) is not True:
                raise RuntimeError(f"{model}: do_step failed at step {k}")
            getr(list(r_out))
            k += 1

    loop(200)
    c0 = time.thread_time()
    loop(steps)
    return (time.thread_time() - c0) / steps * 1e6


def _instructions(model: str, variant: str, steps: int) -> int:
    """Instructions of a whole direct child of ``steps`` steps under callgrind."""
    env = {**os.environ, "PYTHONHASHSEED": "0"}  # dict layouts, and so the counts, repeat
    cp = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable,
                         __file__, "--direct-child", model, variant, str(steps)],
                        capture_output=True, text=True, timeout=1800, env=env)
    if cp.returncode != 0:
        raise RuntimeError(f"{model} {variant} under callgrind failed:\n{cp.stderr[-2000:]}")
    m = re.search(r"Collected : (\d+)", cp.stderr)
    if m is None:
        raise RuntimeError(f"no 'Collected' line from callgrind:\n{cp.stderr[-2000:]}")
    return int(m.group(1))


def direct(models, steps: int, repeat: int, callgrind: bool) -> None:
    unit = "instructions" if callgrind else "CPU us"
    print(f"the slave classes stepped directly (no FMU, no C bridge), {unit} per step"
          + (f" (runs of {2 * steps} and {steps} steps, difference / {steps})" if callgrind
             else f", {steps} steps, median of {repeat} alternated runs"))
    print(f"{'FMU':20s} {'floor':>10s} {'ours':>10s} {'core':>10s} {'layer':>10s}")
    for m in models:
        fig = {}
        for variant in ("floor", "ours", "core"):
            if callgrind:
                fig[variant] = (_instructions(m, variant, 2 * steps) - _instructions(m, variant, steps)) / steps
        if not callgrind:
            runs = {v: [] for v in ("floor", "ours", "core")}
            for _ in range(repeat):
                for variant in runs:
                    runs[variant].append(_run_child("--direct-child", m, variant, steps))
            fig = {v: statistics.median(r) for v, r in runs.items()}
        layer = fig["ours"] - fig["floor"] - fig["core"]
        f = "{:10.0f}" if callgrind else "{:10.2f}"
        print(f"{m:20s} " + " ".join(f.format(fig[v]) for v in ("floor", "ours", "core")) + " " + f.format(layer),
              flush=True)


def _run_child(mode: str, path, model: str, steps: int):
    cp = subprocess.run([sys.executable, __file__, mode, str(path), model, str(steps)], capture_output=True,
                        text=True, timeout=900)
    if cp.returncode != 0:
        raise RuntimeError(f"{model} ({path}): child failed:\n{cp.stderr[-2000:]}")
    return json.loads(cp.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--old", type=Path, default=None, help="a checkout of another revision to compare with")
    ap.add_argument("--models", nargs="*", default=list(MODELS))
    ap.add_argument("--child", nargs=3, metavar=("FMU", "MODEL", "STEPS"), help=argparse.SUPPRESS)
    ap.add_argument("--core", nargs=3, metavar=("SOURCES", "MODEL", "STEPS"), help=argparse.SUPPRESS)
    ap.add_argument("--best", action="store_true",
                    help="the fastest burst of all runs instead of the median (on a loaded machine)")
    ap.add_argument("--direct", action="store_true", help="step the slave classes directly (no FMU)")
    ap.add_argument("--callgrind", action="store_true", help="with --direct: instructions per step, by callgrind")
    ap.add_argument("--direct-child", nargs=3, metavar=("MODEL", "VARIANT", "STEPS"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.direct_child:
        print(json.dumps(direct_child(args.direct_child[0], args.direct_child[1], int(args.direct_child[2]))))
        return 0
    if args.child:
        print(json.dumps(child(args.child[0], args.child[1], int(args.child[2]))), flush=True)
        # pythonfmu 0.7.0's library destructor reads freed memory at exit ("corrupted double-linked
        # list" aborts, docs/facts.md); the figures are printed, so leave before it runs
        os._exit(0)
    if args.core:
        print(json.dumps(core_us(args.core[0], args.core[1], int(args.core[2]))))
        return 0
    unknown = sorted(set(args.models) - set(MODELS))
    if unknown:
        ap.error(f"unknown models {unknown}; choose from {list(MODELS)}")
    if args.direct:
        direct(args.models, args.steps, args.repeat, args.callgrind)
        return 0
    if args.old is not None and not (args.old / "fmu_sources").is_dir():
        ap.error(f"--old {args.old}: no fmu_sources/ there; give the root of a checkout")
    best = args.best
    with tempfile.TemporaryDirectory(prefix="fmu_step_") as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        variants = {"floor": build_floors(tmp / "floor", args.models)}
        if args.old is not None:
            variants["old"] = build(args.old.resolve() / "fmu_sources", tmp / "old", args.models)
        variants["ours"] = build(ROOT / "fmu_sources", tmp / "ours", args.models)
        print(f"built {sum(len(v) for v in variants.values())} FMUs in {time.perf_counter() - t0:.1f} s; "
              f"{args.steps} steps of {H * 1e3:g} ms per run, "
              f"{'fastest burst' if best else 'median'} of {args.repeat} alternated runs, "
              f"CPU us per step (pid {os.getpid()})")
        cols = list(variants)
        sources = {"old": args.old.resolve() / "fmu_sources" if args.old is not None else None,
                   "ours": ROOT / "fmu_sources"}
        ours = [c for c in cols if c != "floor"]
        print(f"{'FMU':20s} {'in':>3s} {'out':>3s} {'floor':>7s} " +
              " ".join(f"{c:>7s} {'core':>6s} {'layer':>6s}" for c in ours))
        total = {c: 0.0 for c in ours}
        for m in args.models:
            runs: dict[str, list[dict]] = {c: [] for c in cols}
            cores: dict[str, list[float]] = {c: [] for c in ours}
            for _ in range(args.repeat):
                for c in cols:
                    runs[c].append(_run_child("--child", variants[c][m], m, args.steps))
                    if c != "floor":
                        cores[c].append(_run_child("--core", sources[c], m, args.steps))
            if best:  # the fastest burst of any run, and the fastest core run: what load adds is dropped
                med = {c: min(r["min_us"] for r in runs[c]) for c in cols}
                core = {c: min(cores[c]) for c in ours}
            else:
                med = {c: statistics.median(r["us"] for r in runs[c]) for c in cols}
                core = {c: statistics.median(cores[c]) for c in ours}
            layer = {c: med[c] - med["floor"] - core[c] for c in ours}
            for c in ours:
                total[c] += layer[c]
            r0 = runs["floor"][0]
            print(f"{m:20s} {r0['n_in']:3d} {r0['n_out']:3d} {med['floor']:7.2f} " +
                  " ".join(f"{med[c]:7.2f} {core[c]:6.2f} {layer[c]:6.2f}" for c in ours), flush=True)
        print("layer = FMU - floor - core: the slave layer's own cost; summed over these FMUs: " +
              ", ".join(f"{c} {total[c]:.2f} us" for c in ours))
    return 0


if __name__ == "__main__":
    sys.exit(main())
