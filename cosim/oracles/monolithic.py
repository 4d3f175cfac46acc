"""The closed loop in one plain Python loop, on the same core functions.

This is the co-simulation's same-code oracle and the benchmark's baseline:
the plant RK4 of :mod:`auvppc.plant`, the law of :mod:`auvppc.control`, the
disturbances and the trajectory, exchanged exactly as the master exchanges
them between the FMUs:

- ``gauss-seidel``: at t_k the law sees the state and p_d at t_k, and the
  plant integrates [t_k, t_k + h] with that wrench;
- ``jacobi``: the plant integrates [t_k, t_k + h] with the wrench computed at
  t_{k-1} (one step of delay; the wrench computed at initialization is used
  for the first step).

The sources are evaluated where their FMUs evaluate them (at t_{k-1} + h),
so a co-simulation of the FMUs and this loop agree to the last bit.

Parameters are the FMU parameter names (the same dictionaries as the system
description's components); missing names take the FMUs' defaults.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from auvppc import control, disturbance, plant, trajectory
from auvppc.funnel import FunnelMonitor
from auvppc.vehicle import VehicleParams

PLANT_INIT = ("x0", "y0", "z0")
R0_NAMES = tuple(f"R0_{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
NU0_NAMES = tuple(f"{c}0" for c in "uvwpqr")
DEFAULT_INIT = {"x0": -65.0, "y0": -15.0, "z0": 5.0, "h_int": 0.001,
                **dict(zip(R0_NAMES, (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))),
                **{n: 0.0 for n in NU0_NAMES}}


def _pick(cls, params: Mapping[str, Any], extra: tuple[str, ...] = (), what: str = ""):
    names = {f.name for f in fields(cls)}
    unknown = set(params) - names - set(extra)
    if unknown:
        raise ValueError(f"monolithic loop: unknown {what} parameter(s) {sorted(unknown)}; "
                         f"known: {sorted(names | set(extra))}")
    kw = {k: v for k, v in params.items() if k in names}
    for f in fields(cls):
        if f.type in ("int", int) and f.name in kw:
            kw[f.name] = int(kw[f.name])
    return cls(**kw)


@dataclass
class MonolithicResult:
    """Recorded signals (every ``record_every`` steps, :data:`COLUMNS`: the state
    at t_k, before the step from t_k, with R row-major, the wrench, errors and
    normalized errors the law computed from it, and p_d(t_k)) and timing."""

    data: np.ndarray
    wall_time: float
    steps: int
    violations: int
    peak_xi: tuple[float, ...]
    first_exit_time: float = -1.0
    first_exit_channel: int = 0


COLUMNS = ("time", "x", "y", "z", *(f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)),
           "u", "v", "w", "p", "q", "r", "X", "M", "N",
           "e_d", "e_o", "e_t", "xi_d", "xi_o", "xi_t", "xi_u", "xi_q", "xi_r", "x_d", "y_d", "z_d")


def run_monolithic(plant_params: Mapping[str, Any] | None = None,
                   controller_params: Mapping[str, Any] | None = None,
                   disturbance_params: Mapping[str, Any] | None = None,
                   reference_params: Mapping[str, Any] | None = None,
                   step: float = 1e-3, stop_time: float = 200.0, start_time: float = 0.0,
                   algorithm: str = "gauss-seidel", record_every: int = 10) -> MonolithicResult:
    """Run the closed loop monolithically; see the module docstring."""
    pp = dict(DEFAULT_INIT, **(plant_params or {}))
    veh = _pick(VehicleParams, pp, tuple(DEFAULT_INIT), "plant")
    cp = dict(controller_params or {})
    strict = bool(cp.pop("strict", False))
    ppc = _pick(control.PpcParams, cp, (), "controller")
    dp = _pick(disturbance.DisturbanceParams, dict(disturbance_params or {}), (), "disturbance")
    tp = _pick(trajectory.TrajectoryParams, dict(reference_params or {}), (), "reference")
    problems = veh.problems() + dp.problems() + tp.problems()
    if problems:
        raise ValueError("monolithic loop: " + "; ".join(problems))
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"monolithic loop: algorithm = {algorithm!r} must be 'gauss-seidel' or 'jacobi'")
    n = int(round((stop_time - start_time) / step))
    R0 = [float(pp[k]) for k in R0_NAMES]
    x = plant.initial_state([pp[k] for k in PLANT_INIT], R0, [pp[k] for k in NU0_NAMES])
    par, h_int = veh.as_tuple(), float(pp["h_int"])
    law = control.PpcLaw(ppc)
    table = disturbance.draw_waves(dp)
    drift = disturbance.CurrentDrift(dp)
    traj = trajectory.Trajectory(tp)
    ref = traj(start_time)
    src = drift.current() + disturbance.waves(start_time, table)
    R = plant.rotation(x)
    problems = control.admissibility_problems(ppc, x[0:3], R, (x[7], x[11], x[12]), ref)
    if problems:
        raise ValueError("monolithic loop: " + "; ".join(problems))
    tau_prev = law.evaluate(0.0, x[0], x[1], x[2], R, x[7], x[11], x[12], *ref)[0]
    rows = n // record_every + 1
    data = np.zeros(rows, dtype=[(c, "f8") for c in COLUMNS])
    monitor = FunnelMonitor()  # the controller FMU's own episode and peak bookkeeping
    update = monitor.update
    jacobi = algorithm == "jacobi"
    advance, rotation, evaluate = plant.advance, plant.rotation, law.evaluate
    waves, current = disturbance.waves, drift.current
    t0 = time.perf_counter()
    row = 0
    for k in range(n):
        t = start_time + k * step
        R = rotation(x)
        tau, err, _, xi, _, viol = evaluate(t - start_time, x[0], x[1], x[2], R, x[7], x[11], x[12],
                                            ref[0], ref[1], ref[2])
        if viol and strict:
            raise RuntimeError(f"monolithic loop: funnel exit at t = {t!r}: {viol}")
        update(t, xi, viol)
        if k % record_every == 0:
            data[row] = (t, x[0], x[1], x[2], *R, *x[7:13], *tau, *err, *xi, *ref)
            row += 1
        u = tau_prev if jacobi else tau
        tau_prev = tau
        x = advance(t, x, u + src[3:9] + src[0:3], par, step, h_int)
        ts = t + step
        drift.advance(step)
        src = current() + waves(ts, table)
        ref = traj(ts)
    wall = time.perf_counter() - t0
    return MonolithicResult(data[:row], wall, n, monitor.violations, tuple(monitor.peaks),
                            monitor.first_exit_time, monitor.first_exit_channel)
