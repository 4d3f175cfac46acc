#!/usr/bin/env python
"""Microseconds per doStep of each FMU alone, called through fmpy at a 1 ms step.

    python benchmarks/fmu_step.py [--steps 20000] [--repeat 3]

Each FMU is instantiated with its defaults (the controller's inputs are set
to the paper's initial pose and p_d(0), so its admissibility check passes)
and stepped ``--steps`` times; two figures per FMU, medians of ``--repeat``:

- ``fmpy doStep``: ``FMU2Slave.doStep`` alone (fmpy's checked wrapper);
- ``raw doStep``: the raw ctypes ``fmi2DoStep``, as the master calls it.

Also prints the build time of the four FMUs (a forced rebuild).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "fmu_sources"), str(ROOT / "fmu_sources" / "auvppc_models")]

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from cosim.build import MODELS, build_all  # noqa: E402

CTRL_INPUTS = {"pose.x": -65.0, "pose.y": -15.0, "pose.z": 5.0, "pose.R11": 0.0, "pose.R12": -1.0,
               "pose.R21": 1.0, "pose.R22": 0.0, "pose.R33": 1.0, "ref.x": -50.0}


def time_fmu(path: Path, steps: int, raw: bool) -> float:
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    if md.modelName == "PpcController":
        s.setReal([vr[k] for k in CTRL_INPUTS], list(CTRL_INPUTS.values()))
    s.exitInitializationMode()
    h = 1e-3
    if raw:
        f, c = s._functions["fmi2DoStep"], s.component
        t0 = time.perf_counter()
        for k in range(steps):
            if f(c, k * h, h, 1):
                raise RuntimeError(f"{md.modelName}: doStep failed at step {k}")
    else:
        t0 = time.perf_counter()
        for k in range(steps):
            s.doStep(k * h, h)
    wall = time.perf_counter() - t0
    s.terminate()
    s.freeInstance()
    return wall / steps * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        build_all(Path(tmp), force=True)
        print(f"build of the four FMUs (forced, validated): {time.perf_counter() - t0:.2f} s")
        print(f"{'FMU':22s} {'fmpy doStep':>12s} {'raw doStep':>12s}   (us per step, median of {args.repeat})")
        for m in MODELS:
            p = Path(tmp) / f"{m}.fmu"
            a = statistics.median(time_fmu(p, args.steps, False) for _ in range(args.repeat))
            b = statistics.median(time_fmu(p, args.steps, True) for _ in range(args.repeat))
            print(f"{m:22s} {a:12.2f} {b:12.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
