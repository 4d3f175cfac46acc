"""The ``remus100-fins`` question: does PPC hold prescribed performance through real fins?

Three parts, each a function:

- :func:`turn_feasibility`: an oracle independent of the controller.  For
  a helix of radius R flown at ground speed V in a horizontal current v_c,
  the heading that keeps the ground track on the helix (no sideslip) is
  ``psi = atan2(V_g - v_c)``; its rate ``r_req = dpsi/dt`` and the speed
  through the water ``V_r = |V_g - v_c|`` give the turning radius through
  the water ``R_req = V_r / r_req``.  The plant's own steady turn at full
  rudder (15 deg) has radius ``R_15(V_r)`` (measured here with the core
  :mod:`auvppc.remus100`); ``R_15 / R_req`` is then the fraction of the
  rudder the mission needs (fin lift is linear in delta).  Above 1, no
  tuning of any controller can fly the mission at that point.
- :func:`grid`: the scenario run over a small grid of tunings (funnel
  tightness, kinematic and dynamic gains) as cases of the study runner
  (:mod:`cosim.studies.runner`, 2 workers by default), each reduced to one :func:`row`: peaks, first exit (time,
  channel), saturation time per actuator and the speed through the water
  at the exit.
- :func:`main`: both, plus mission variants and a Munk check, written as
  ``fins.md``, ``grid.csv``, ``feasibility.csv`` and figures.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..analysis.records import cell, markdown_table, write_json
from .runner import Case, Outcome, execute, one_line, refused
from .runner import run_cases as run_cases_on_pool

SCENARIO = "remus100-fins-limit"
#: The hand-set tuning and start this study explored (the shipped scenarios now use cosim.compare.tuning.ppc_rule
#: and start 7.7 m behind): every run of the study starts from these, so its figures stay reproducible.
HAND = {"plant.y0": -7.0, "controller.k_d": 1.0, "controller.k_u": 20.0, "controller.rho_d_0": 8.0,
        "controller.l_d": 0.05, "controller.rho_o_0": 0.5, "controller.l_o": 0.1, "controller.rho_t_0": 0.5,
        "controller.l_t": 0.1, "controller.rho_u_0": 0.6, "controller.l_u": 0.1, "controller.rho_q_0": 0.2,
        "controller.l_q": 0.1, "controller.rho_r_0": 0.2, "controller.l_r": 0.1, "controller.rho_low": 1.0}
CHANNELS = ("d", "o", "t", "u", "q", "r")
#: Which actuator serves which channel (the cascade: distance -> surge -> propeller, ...).
ACTUATOR_OF = {"d": "n", "u": "n", "o": "delta_r", "r": "delta_r", "t": "delta_s", "q": "delta_s"}
#: Nominal tuning of the study (with :data:`HAND`: the hand-set tuning of the former remus100-fins).
NOMINAL = {"rho_scale": 1.0, "k_ot": 0.04, "k_qr": 2.0}
#: The grid of the study: funnel tightness (factor on every rho_*_inf), k_o = k_t [rad/s], k_q = k_r [N m].
GRID = {"rho_scale": (0.5, 0.75, 1.0), "k_ot": (0.02, 0.04, 0.08), "k_qr": (1.0, 2.0, 4.0)}
#: rho_*_inf of the scenario (the factor rho_scale multiplies these).
RHO_INF = {"rho_d_inf": 5.0, "rho_o_inf": 0.15, "rho_t_inf": 0.15, "rho_u_inf": 0.3, "rho_q_inf": 0.1,
           "rho_r_inf": 0.1}
#: Steady propeller speed per m/s through the water (900 rpm at 1.5 m/s, 1525 at 2.55; measured on the core).
RPM_PER_MPS = 598.0


# --------------------------------------------------------------------------- the mission

def mission(radius: float = 60.0, speed: float = 1.5, descent: float = 0.15, current: float = 0.5) -> dict:
    """Overrides of the scenario for a helix of ``radius`` [m] flown at
    ``speed`` [m/s] along the path (``descent`` [m/s] of it down) against a
    current of ``current`` [m/s] along -y (head current at the start).

    The start stays at (0, -7, 10) m heading +y, p_d(0) = (0, 0, 10) m; the
    vehicle starts moving with the water: u0 = speed over ground, n0 the
    steady rpm of speed + current through the water.
    """
    horizontal = math.sqrt(speed ** 2 - descent ** 2)
    return {"reference.radius": radius, "reference.center_x": -radius, "reference.omega": horizontal / radius,
            "reference.axial_speed": descent, "disturbance.current_y": -current, "plant.u0": speed,
            "plant.n0": min(1525.0, RPM_PER_MPS * (speed + current))}


def tuning(rho_scale: float = 1.0, k_ot: float = 0.04, k_qr: float = 2.0) -> dict:
    """Controller overrides: every rho_*_inf times ``rho_scale``, k_o = k_t = ``k_ot``, k_q = k_r = ``k_qr``."""
    out = {f"controller.{k}": v * rho_scale for k, v in RHO_INF.items()}
    out.update({"controller.k_o": k_ot, "controller.k_t": k_ot, "controller.k_q": k_qr, "controller.k_r": k_qr})
    return out


# --------------------------------------------------------------------------- feasibility oracle

def steady_turns(speeds_rpm: Sequence[float] = (500, 600, 800, 1000, 1200, 1525), rudder_deg: float = 15.0,
                 settle: float = 80.0) -> np.ndarray:
    """Steady turns of the REMUS 100 core at full rudder: rows (U_r [m/s], r [rad/s], radius [m]).

    Integrates :mod:`auvppc.remus100` (RK4, 10 ms) for ``settle`` s at each
    propeller speed with the rudder held; no controller, no allocator.
    """
    from auvppc import remus100 as core
    from auvppc.remus100 import REMUS100

    c = REMUS100.compile()
    out = []
    for rpm in speeds_rpm:
        x = core.initial_state((0, 0, 0), (1, 0, 0, 0, 1, 0, 0, 0, 1), (rpm / RPM_PER_MPS, 0, 0, 0, 0, 0),
                               (rpm, 0, 0))
        U = (rpm, math.radians(rudder_deg), 0.0) + (0.0,) * 9
        for _ in range(int(round(settle / 0.01))):
            x = core.advance(0.0, x, U, c, 0.01, 0.01)
        speed = math.hypot(x[7], x[8])
        out.append((speed, x[12], speed / x[12]))
    return np.array(out)


def turn_feasibility(radius: float, speed: float, current: float, turns: np.ndarray,
                     descent: float = 0.15, n: int = 20001) -> dict:
    """Fraction of full rudder the helix needs, at its worst point (module docstring).

    Returns ``rudder_fraction`` (max over one turn), and where: ``t`` [s],
    ``V_r`` [m/s] and ``r_req`` [rad/s]; ``V_r_min``, ``V_r_max`` over the turn.
    """
    vh = math.sqrt(speed ** 2 - descent ** 2)
    w = vh / radius
    t = np.linspace(0.0, 2 * math.pi / w, n)
    chi = w * t + math.pi / 2                       # course: +y at t = 0, turning to starboard (NED)
    vw = np.stack([vh * np.cos(chi), vh * np.sin(chi) + current])   # ground velocity minus (0, -current)
    psi = np.unwrap(np.arctan2(vw[1], vw[0]))
    vr = np.hypot(vw[0], vw[1])
    r_req = np.gradient(psi, t)
    order = np.argsort(turns[:, 0])
    r15 = np.interp(vr, turns[order, 0], turns[order, 2])
    frac = r15 * r_req / vr
    k = int(np.argmax(frac))
    return {"radius": radius, "speed": speed, "current": current, "rudder_fraction": float(frac[k]),
            "t": float(t[k]), "V_r": float(vr[k]), "r_req": float(r_req[k]), "V_r_min": float(vr.min()),
            "V_r_max": float(vr.max())}


# --------------------------------------------------------------------------- one run

def _episodes(mask: np.ndarray, dt: float) -> tuple[float, float]:
    """(total time, longest episode) [s] where ``mask`` is true on a uniform grid of step ``dt``."""
    if not mask.any():
        return 0.0, 0.0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    lengths = edges[1::2] - edges[::2]
    return float(mask.sum() * dt), float(lengths.max() * dt)


def row(data: np.ndarray, controller: str = "controller", allocator: str = "allocator",
        plant: str = "plant", window: float = 5.0) -> dict[str, Any]:
    """One run reduced to its figures (JSON-ready).

    ``peak_*``: the controller's ``xi_peak.*`` (every communication point).
    ``exit_t``, ``exit_channels``: the first recorded sample with some
    |xi| >= 1.  ``sat_<a>_s``, ``sat_<a>_longest_s``, ``sat_<a>_first``:
    the allocator's saturation flags.  ``cause``: ``"saturation: <actuator>"``
    if the actuator serving the first exiting channel was saturated within
    ``window`` s before the exit (with the speed through the water then),
    else ``"no saturation"``.
    """
    t = data["time"]
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    out: dict[str, Any] = {"t_end": float(t[-1])}
    for ch in CHANNELS:
        out[f"peak_{ch}"] = float(data[f"{controller}.xi_peak.{ch}"][-1])
    out["violations"] = int(data[f"{controller}.funnel.violations"][-1])
    out["held"] = out["violations"] == 0 and max(out[f"peak_{c}"] for c in CHANNELS) < 1.0
    xi = np.stack([data[f"{controller}.xi.{c}"] for c in CHANNELS])
    bad = np.flatnonzero((np.abs(xi) >= 1.0).any(axis=0))
    sat = {a: data[f"{allocator}.sat.{a}"].astype(bool) for a in ("n", "delta_r", "delta_s")}
    for a, m in sat.items():
        total, longest = _episodes(m, dt)
        out[f"sat_{a}_s"], out[f"sat_{a}_longest_s"] = total, longest
        out[f"sat_{a}_first"] = float(t[m][0]) if m.any() else None
    out["u_r_min"] = float(data[f"{plant}.nu_r.u"].min())
    if len(bad):
        k = int(bad[0])
        chans = [c for i, c in enumerate(CHANNELS) if abs(xi[i, k]) >= 1.0]
        out["exit_t"], out["exit_channels"] = float(t[k]), "".join(chans)
        out["u_r_at_exit"] = float(data[f"{plant}.nu_r.u"][k])
        lo = t >= t[k] - window
        hit = sorted({ACTUATOR_OF[c] for c in chans if sat[ACTUATOR_OF[c]][lo & (t <= t[k])].any()})
        out["cause"] = ("saturation: " + ", ".join(hit)) if hit else "no saturation"
    else:
        out["exit_t"], out["exit_channels"], out["u_r_at_exit"], out["cause"] = None, "", None, ""
    return out


def run_case(overrides: Mapping[str, Any], fmu_dir: str | None = None, keep_data: bool = False):
    """Run the scenario with ``overrides``; return ``(row, data or None)``.

    A run the FMUs refuse to start (Sec. IV-A) is a row with ``init_error``;
    every row has the run's ``outcome`` (:class:`cosim.studies.runner.Outcome`).
    """
    from cosim.engine.errors import CosimError

    r = execute(Case(SCENARIO, scenario=SCENARIO, overrides={**HAND, **tuning(**NOMINAL), **dict(overrides)}, fmu_dir=fmu_dir))
    if r.error is not None and not isinstance(r.error, CosimError):  # not a run of the FMUs: the caller's
        raise r.error
    if len(r.data) < 2:
        return {"init_error": str(r.error).splitlines()[0][:300], "held": False, "outcome": r.outcome.value}, None
    out = row(r.data)
    out["outcome"] = r.outcome.value
    out["wall_s"] = r.wall_time
    out["us_per_step"] = r.wall_time / max(r.steps, 1) * 1e6
    return out, (r.data if keep_data else None)


def _worker(case: Case) -> dict:
    try:
        r, _ = run_case(case.overrides, case.fmu_dir)
    except Exception as exc:  # a row, never a lost grid
        r = {"error": f"{type(exc).__name__}: {exc}", "held": False, "outcome": refused(exc).value}
    return {**case.extra, **r}


def _failed(case: Case, outcome: Outcome, message: str) -> dict:
    return {**case.extra, "error": one_line(message, 300), "held": False, "outcome": outcome.value}


def run_cases(cases: Sequence[tuple[dict, dict]], workers: int = 2, fmu_dir: str | None = None) -> list[dict]:
    """Run ``(case labels, overrides)`` pairs on the study runner's pool, in order."""
    jobs = [Case(i, scenario=SCENARIO, overrides=dict(ov), fmu_dir=fmu_dir, extra=dict(case))
            for i, (case, ov) in enumerate(cases)]
    return run_cases_on_pool(jobs, _worker, max(1, workers), _failed)


def grid(base: Mapping[str, Any] | None = None, axes: Mapping[str, Sequence[float]] = GRID,
         workers: int = 2, fmu_dir: str | None = None) -> list[dict]:
    """Every tuning of ``axes`` (first axis slowest) on the mission ``base`` (overrides)."""
    names = list(axes)
    cases = []
    for values in itertools.product(*(axes[n] for n in names)):
        case = dict(zip(names, values))
        cases.append((case, {**dict(base or {}), **tuning(**case)}))
    return run_cases(cases, workers, fmu_dir)


# --------------------------------------------------------------------------- report

def table(rows: Sequence[dict], cols: Sequence[str]) -> str:
    """A markdown table of ``rows`` with ``cols``."""
    return markdown_table(list(cols), [[cell(r.get(c)) for c in cols] for r in rows])


GRID_COLS = ("rho_scale", "k_ot", "k_qr", "held", "peak_d", "peak_o", "peak_t", "peak_u", "peak_q", "peak_r",
             "exit_t", "exit_channels", "cause", "u_r_at_exit", "sat_delta_r_s", "sat_delta_r_longest_s",
             "sat_delta_s_s", "sat_n_s")


def write_csv(rows: Sequence[dict], path: Path) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="remus100-fins: tuning grid, feasibility and mission variants")
    ap.add_argument("--out", help="output directory (default: <home>/studies/remus-fins)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stop-time", type=float, help="stop time of every run [s] (default: the scenario's)")
    ap.add_argument("--skip-grid", action="store_true", help="feasibility and variants only")
    ap.add_argument("--grid-radius", type=float, help="fly the grid on a helix of this radius [m]")
    ap.add_argument("--grid-current", type=float, help="fly the grid against this current [m/s]")
    ap.add_argument("--grid-only", action="store_true", help="the grid only (no feasibility, variants, figures)")
    args = ap.parse_args(argv)
    from cosim.build import paths
    from cosim.build import ensure_built
    from cosim.analysis.plots import actuator_figure, errors_figure, funnels_figure, trajectory_figure

    fmu_dir = str(ensure_built())
    out = Path(args.out) if args.out else paths.home() / "studies" / "remus-fins"
    out.mkdir(parents=True, exist_ok=True)
    base = {"system.stop_time": args.stop_time} if args.stop_time else {}
    grid_base = dict(base)
    if args.grid_radius is not None or args.grid_current is not None:
        grid_base.update(mission(radius=args.grid_radius or 60.0,
                                 current=0.5 if args.grid_current is None else args.grid_current))
    t0 = time.perf_counter()
    report = ["# remus100-fins: tuning grid, feasibility, mission variants", ""]
    if args.grid_only:
        rows = grid(grid_base, workers=args.workers, fmu_dir=fmu_dir)
        write_csv(rows, out / "grid.csv")
        text = f"## Tuning grid ({sum(bool(r.get('held')) for r in rows)} of {len(rows)} hold)\n\n" + \
            table(rows, GRID_COLS) + "\n"
        (out / "grid.md").write_text(text)
        print(text)
        return 0
    # 1. feasibility oracle
    turns = steady_turns()
    feas = [turn_feasibility(R, V, vc, turns) for R, V, vc in
            itertools.product((40.0, 60.0, 80.0, 100.0), (1.5, 2.0), (0.0, 0.3, 0.5))]
    write_csv(feas, out / "feasibility.csv")
    report += ["## Rudder the helix needs (oracle, no controller)", "",
               "Steady turns of the core at 15 deg rudder: " + ", ".join(
                   f"{u:.2f} m/s -> R = {R:.1f} m" for u, _, R in turns), "",
               table(feas, ("radius", "speed", "current", "rudder_fraction", "t", "V_r", "r_req", "V_r_min")), ""]
    # 2. the grid on the nominal mission
    if not args.skip_grid:
        rows = grid(grid_base, workers=args.workers, fmu_dir=fmu_dir)
        write_csv(rows, out / "grid.csv")
        held = [r for r in rows if r.get("held")]
        report += [f"## Tuning grid on the nominal mission ({len(held)} of {len(rows)} hold)", "",
                   table(rows, GRID_COLS), ""]
    # 3. mission variants at the nominal tuning, and the Munk check
    variants = [("nominal", {}), ("radius 80 m", mission(radius=80.0)), ("radius 100 m", mission(radius=100.0)),
                ("current 0.3 m/s", mission(current=0.3)), ("current 0.4 m/s", mission(current=0.4)),
                ("speed 2.0 m/s", mission(speed=2.0)), ("radius 40 m", mission(radius=40.0)),
                ("nominal, k_munk = 1", {"plant.k_munk": 1.0})]
    vrows = run_cases([({"variant": n}, {**base, **ov}) for n, ov in variants], args.workers, fmu_dir)
    write_csv(vrows, out / "variants.csv")
    report += ["## Mission variants at the nominal tuning", "",
               table(vrows, ("variant", "held") + GRID_COLS[4:]), ""]
    # 4. figures of the nominal run
    _, data = run_case(base, fmu_dir, keep_data=True)
    if data is not None:
        actuator_figure(data, out / "actuators.png", title="remus100-fins (nominal): wrench and actuators")
        funnels_figure(data, out / "funnels.png", title="remus100-fins (nominal): normalized errors")
        trajectory_figure(data, out / "trajectory.png", title="remus100-fins (nominal): trajectory")
    report += [f"Wall time of the study: {time.perf_counter() - t0:.0f} s with {args.workers} workers.", ""]
    (out / "fins.md").write_text("\n".join(report))
    write_json(out / "feasibility.json", {"turns": turns, "helices": feas}, indent=1)
    print("\n".join(report))
    print(f"written: {out}")
    return 0
