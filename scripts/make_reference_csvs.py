#!/usr/bin/env python
"""Write the FMI cross-check style reference files of the project's seven FMUs.

    python scripts/make_reference_csvs.py [--fmu-dir DIR] [--out DIR]

For each model, under ``--out`` (default ``tests/reference``) ``<Model>/``:

- ``<Model>_ref.opt``: StartTime, StopTime, StepSize, RelTol (as in the
  modelica/fmi-cross-check repository);
- ``<Model>_in.csv`` (the models with inputs): the inputs, one row per
  communication point;
- ``<Model>_ref.csv``: every output, from ``fmpy.simulate_fmu`` with the
  FMU's default parameters and the inputs above.

10 s at a communication step of 0.05 s (201 rows; 0.01 s would make the
plant's and the controller's files larger than 200 kB).  The inputs are given
at every communication point, so the importer's interpolation never matters.
Inputs are deterministic:

- AuvPlant: smooth sinusoidal wrench, waves and current (below);
- PpcController and LosPidController (the same inputs): the closed loop of
  the paper's scenario (PPC, defaults of the four original models) run on
  the pure core at h = 1 ms, Gauss-Seidel, sampled every 0.05 s: pose,
  actuated velocities and reference as a controller would see them;
- Remus100Plant: a propeller command around 1000 rpm, slow rudder and
  stern-plane sinusoids, waves scaled to a 31-kg vehicle and a small current
  (below), from the default start at rest (the cross-check sets no
  parameters);
- WrenchAllocator: a smooth wrench of REMUS 100 size (the yaw moment beyond
  what the rudder gives at times, so the saturation flags switch) at a
  measured speed through the water around 1.5 m/s.

The FMUs are built from ``fmu_sources`` into a temporary folder unless
``--fmu-dir`` names a folder that already holds them.  Regenerate only with
this script; tests/compliance/test_compliance_crosscheck.py checks the files
against the FMUs and that this script reproduces them.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _p in (ROOT, ROOT / "fmu_sources"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import numpy as np  # noqa: E402
from fmpy import read_model_description, simulate_fmu  # noqa: E402

MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
START, STOP, STEP, RELTOL = 0.0, 10.0, 0.05, 1e-6
N = int(round((STOP - START) / STEP))


def times() -> list[float]:
    return [START + k * STEP for k in range(N + 1)]


def plant_inputs() -> dict[str, list[float]]:
    """Smooth, deterministic inputs for AuvPlant (N, N.m, m/s)."""
    t = np.array(times())
    cols = {"tau.X": 150.0 + 50.0 * np.sin(0.7 * t), "tau.M": 5.0 * np.sin(0.5 * t),
            "tau.N": 8.0 * np.cos(0.3 * t)}
    for j, dof in enumerate("XYZKMN"):
        cols[f"wave.{dof}"] = 0.5 * np.sin(0.1 * t + j)
    cols.update({"current.x": 0.1 * np.sin(0.2 * t), "current.y": np.full_like(t, -2.5),
                 "current.z": np.zeros_like(t)})
    return {k: [float(x) for x in v] for k, v in cols.items()}


def remus_inputs() -> dict[str, list[float]]:
    """Smooth, deterministic inputs for Remus100Plant (rpm, rad, N, N.m, m/s)."""
    t = np.array(times())
    cols = {"cmd.n": 1000.0 + 200.0 * np.sin(0.3 * t), "cmd.delta_r": 0.1 * np.sin(0.5 * t),
            "cmd.delta_s": 0.05 * np.cos(0.4 * t)}
    for j, dof in enumerate("XYZKMN"):
        cols[f"wave.{dof}"] = 0.05 * np.sin(0.1 * t + j)
    cols.update({"current.x": 0.1 * np.sin(0.2 * t), "current.y": np.full_like(t, 0.2),
                 "current.z": np.zeros_like(t)})
    return {k: [float(x) for x in v] for k, v in cols.items()}


def allocator_inputs() -> dict[str, list[float]]:
    """Smooth, deterministic inputs for WrenchAllocator (N, N.m, m/s)."""
    t = np.array(times())
    cols = {"tau.X": 10.0 + 5.0 * np.sin(0.7 * t), "tau.M": 0.5 * np.sin(0.5 * t), "tau.N": 3.0 * np.cos(0.3 * t),
            "nu.u": 1.5 + 0.2 * np.sin(0.2 * t), "nu.v": 0.05 * np.sin(0.3 * t), "nu.w": 0.02 * np.cos(0.4 * t)}
    return {k: [float(x) for x in v] for k, v in cols.items()}


def controller_inputs(h: float = 1e-3) -> dict[str, list[float]]:
    """The paper's closed loop on the core (defaults everywhere; :func:`cosim.oracles.monolithic.run_monolithic`),
    sampled at STEP."""
    from cosim.oracles.monolithic import run_monolithic

    per = int(round(STEP / h))
    mono = run_monolithic(step=h, stop_time=N * STEP + h, record_every=per)
    if mono.violations:
        raise RuntimeError(f"the core closed loop left its funnels at t = {mono.first_exit_time} s")
    d = mono.data[:N + 1]
    cols = {f"pose.{c}": d[c] for c in "xyz"}
    cols.update({f"pose.R{i}{j}": d[f"R{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)})
    cols.update({"nu.u": d["u"], "nu.q": d["q"], "nu.r": d["r"]})
    cols.update({f"ref.{c}": d[f"{c}_d"] for c in "xyz"})
    print(f"PpcController inputs: closed loop at h = {h} s, peak |xi| = {max(mono.peak_xi):.3f}")
    return {k: [float(x) for x in v] for k, v in cols.items()}


def _literal(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def write_csv(path: Path, t: list[float], cols: dict[str, list]) -> None:
    """FMI cross-check CSV: quoted header, "time" first, comma separated."""
    names = list(cols)
    with open(path, "w", newline="\n") as f:
        f.write(",".join(f'"{n}"' for n in ["time"] + names) + "\n")
        for k, tk in enumerate(t):
            f.write(",".join([_literal(tk)] + [_literal(cols[n][k]) for n in names]) + "\n")


def write_opt(path: Path) -> None:
    with open(path, "w", newline="\n") as f:
        f.write(f"StartTime, {START!r}\nStopTime, {STOP!r}\nStepSize, {STEP!r}\nRelTol, {RELTOL!r}\n")


def make(model: str, fmu: Path, out: Path) -> list[Path]:
    md = read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    d = out / model
    d.mkdir(parents=True, exist_ok=True)
    t = times()
    sig = None
    written = []
    if inputs:
        cols = {"AuvPlant": plant_inputs, "Remus100Plant": remus_inputs,
                "WrenchAllocator": allocator_inputs}.get(model, controller_inputs)()
        assert list(cols) == inputs, (list(cols), inputs)
        write_csv(d / f"{model}_in.csv", t, cols)
        written.append(d / f"{model}_in.csv")
        sig = np.array([(tk, *(cols[n][k] for n in inputs)) for k, tk in enumerate(t)],
                       dtype=[("time", np.float64)] + [(n, np.float64) for n in inputs])
    res = simulate_fmu(str(fmu), start_time=START, stop_time=STOP, output_interval=STEP, input=sig,
                       output=outputs)
    if len(res) != N + 1 or abs(res["time"][-1] - STOP) > 1e-12:
        raise RuntimeError(f"{model}: {len(res)} rows ending at {res['time'][-1]}")
    write_csv(d / f"{model}_ref.csv", t, {n: list(res[n]) for n in outputs})
    write_opt(d / f"{model}_ref.opt")
    written += [d / f"{model}_ref.csv", d / f"{model}_ref.opt"]
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", type=Path, help="folder with the built FMUs (default: build them now)")
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "reference", help="default: %(default)s")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="auvppc_ref_") as tmp:
        fmu_dir = args.fmu_dir
        if fmu_dir is None:
            from cosim.build import build_all

            fmu_dir = Path(tmp)
            build_all(fmu_dir)
        for m in MODELS:
            for p in make(m, Path(fmu_dir) / f"{m}.fmu", args.out):
                print(f"{p}: {p.stat().st_size / 1024:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
