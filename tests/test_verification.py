"""Verification: the co-simulation against the continuous-time reference.

Oracle: :mod:`cosim.oracles.reference`, a separate numpy/scipy writing of the
closed loop (DOP853, rtol = atol = 1e-10, controller evaluated
continuously).  The co-simulation samples the controller and holds its
sources over each step, so its error is O(h) (docs/verification.md).  The
bounds below come from the convergence study of ``python -m cosim verify``
(paper scenario, 200 s), with a margin of about 1.2 to 1.5.

Also: the study's own logic (step-limit search, observed orders, the
handling of a strict funnel exit) and a smoke test of ``verify --quick``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.master import run
from cosim.oracles.reference import ReferenceConfig, simulate
from cosim.engine.system import load_system
from cosim.verify import (GRID, RunSpec, StepLimitSearch, execute, observed_order, pairwise_orders,
                          reference_parameters, scenario_file)

REPO = Path(__file__).resolve().parents[1]
PAPER = scenario_file("paper")
STATE = ["plant.pose.x", "plant.pose.y", "plant.pose.z",
         *(f"plant.pose.R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)),
         *(f"plant.nu.{c}" for c in "uvwpqr")]
#: State groups of the reference's 18-vector (p, R row-major, nu) and units.
GROUPS = {"position [m]": slice(0, 3), "R [1]": slice(3, 12), "u, v, w [m/s]": slice(12, 15),
          "p, q, r [rad/s]": slice(15, 18)}
#: Max error of any state of each group at h = 1 ms (Gauss-Seidel) over the
#: first 5 s, where the whole run's error peaks (docs/verification.md):
#: measured 7.2e-4 m, 4.7e-4, 1.24e-3 m/s, 3.3e-3 rad/s; bounds 1.25 times that.
BOUND_1MS_5S = {"position [m]": 9e-4, "R [1]": 6e-4, "u, v, w [m/s]": 1.6e-3, "p, q, r [rad/s]": 4.2e-3}
SHORT = 5.0      # s, horizon of the order tests
STEPS = (0.25e-3, 0.5e-3, 1e-3, 2e-3)


def _cosim(fmu_dir: Path, h: float, stop: float, algorithm: str = "gauss-seidel",
           every_step: bool = True) -> np.ndarray:
    """The paper scenario at step h, h_int = min(h, 1 ms), recording the plant state."""
    system = load_system(PAPER, {"system.step": h, "system.stop_time": stop, "system.algorithm": algorithm,
                                 "plant.h_int": min(h, 1e-3),
                                 "recording.variables": STATE + ["controller.funnel.violations"],
                                 "recording.interval": h if every_step else 0.01}, fmu_dir=fmu_dir)
    data = run(system).data
    assert data["controller.funnel.violations"][-1] == 0, "the funnel must hold in these runs"
    return data


def _state(data: np.ndarray) -> np.ndarray:
    return np.stack([data[n] for n in STATE], axis=-1)


@pytest.fixture(scope="module")
def paper_config() -> ReferenceConfig:
    return ReferenceConfig.from_overrides(**reference_parameters(load_system(PAPER)))


@pytest.fixture(scope="module")
def reference_short(paper_config):
    return simulate(paper_config, SHORT)


@pytest.fixture(scope="module")
def short_runs(fmu_dir) -> dict[float, np.ndarray]:
    """Gauss-Seidel runs over 5 s, every communication point recorded."""
    return {h: _cosim(fmu_dir, h, SHORT) for h in STEPS}


def _group_errors(data: np.ndarray, ref) -> dict[str, float]:
    err = np.abs(_state(data) - ref.state(data["time"]))
    return {g: float(err[:, s].max()) for g, s in GROUPS.items()}


# --------------------------------------------------------------------------- against the reference


def test_gauss_seidel_1ms_position_within_1mm_of_reference_over_50s(fmu_dir, paper_config):
    ref = simulate(paper_config, 50.0)
    data = _cosim(fmu_dir, 1e-3, 50.0)
    p = _state(data)[:, 0:3]
    dp = np.linalg.norm(p - ref.position(data["time"]), axis=-1)
    assert len(dp) == 50_001                       # every communication point
    assert dp.max() <= 1e-3, f"max |p_cosim - p_ref| = {dp.max():.3e} m at t = {data['time'][dp.argmax()]:.3f} s"
    # the error is a sampling error, not noise: it is not orders of magnitude smaller either
    assert dp.max() > 1e-5


def test_state_at_every_communication_point_converges_at_first_order(short_runs, reference_short):
    e1 = _group_errors(short_runs[1e-3], reference_short)
    e05 = _group_errors(short_runs[0.5e-3], reference_short)
    for g in GROUPS:
        assert e1[g] <= BOUND_1MS_5S[g], f"{g}: max error {e1[g]:.3e} at h = 1 ms exceeds {BOUND_1MS_5S[g]:.1e}"
        ratio = e1[g] / e05[g]
        assert 1.7 <= ratio <= 2.3, f"{g}: error ratio 1 ms / 0.5 ms = {ratio:.3f}, expected about 2 (O(h))"


def test_gauss_seidel_observed_order_is_one(short_runs, reference_short):
    hs = sorted(short_runs)
    err = []
    for h in hs:
        d = short_runs[h]
        dp = np.linalg.norm(_state(d)[:, 0:3] - reference_short.position(d["time"]), axis=-1)
        err.append(float(dp.max()))
    assert len(hs) >= 3
    slope = observed_order(hs, err)
    assert 0.8 <= slope <= 1.3, f"least-squares order {slope:.3f} from h = {hs}, errors {err}"
    for p in pairwise_orders(hs[::-1], err[::-1]):
        assert 0.8 <= p <= 1.3, f"pairwise orders {pairwise_orders(hs[::-1], err[::-1])}"


def test_jacobi_is_less_accurate_than_gauss_seidel_by_its_extra_delay(fmu_dir, short_runs, reference_short):
    # Jacobi applies the wrench one step late: about three times the error at the same h
    # (study: 2.6e-3 m vs 8.7e-4 m at 1 ms), still first order.
    gs = _group_errors(short_runs[1e-3], reference_short)["position [m]"]
    jac = _group_errors(_cosim(fmu_dir, 1e-3, SHORT, "jacobi"), reference_short)["position [m]"]
    assert 2.0 <= jac / gs <= 4.0, f"Jacobi {jac:.3e} m vs Gauss-Seidel {gs:.3e} m"


# --------------------------------------------------------------------------- the study's logic


@pytest.mark.parametrize("limit", [1, 2, 3, 4, 5, 7, 16, 17, 40, 63])
def test_step_limit_search_finds_the_largest_passing_grid_point(limit):
    s = StepLimitSearch(start=4, maximum=64)
    probes = 0
    while (n := s.next_probe()) is not None:
        s.record(n, n <= limit)
        probes += 1
    assert (s.lo, s.hi) == (limit, limit + 1)
    assert s.monotone
    assert probes <= 12


def test_step_limit_search_limits():
    s = StepLimitSearch(start=4, maximum=16)
    while (n := s.next_probe()) is not None:
        s.record(n, True)
    assert (s.lo, s.hi) == (16, None)          # "at least the cap"
    s = StepLimitSearch(start=4, maximum=16)
    while (n := s.next_probe()) is not None:
        s.record(n, False)
    assert (s.lo, s.hi) == (None, 1)           # below the grid
    s = StepLimitSearch(start=4, maximum=16)
    s.record(4, True)
    s.record(8, False)
    s.record(6, True)
    s.record(2, False)                          # a failing probe below a passing one
    assert not s.monotone


def test_observed_orders_of_synthetic_errors():
    h = [1e-3, 2e-3, 4e-3]
    assert observed_order(h, [3 * x for x in h]) == pytest.approx(1.0)
    assert observed_order(h, [x ** 4 for x in h]) == pytest.approx(4.0)
    assert pairwise_orders([4e-3, 2e-3], [8.0, 2.0]) == [pytest.approx(2.0)]
    assert math.isnan(pairwise_orders([2e-3, 1e-3], [0.0, 1.0])[0])


def test_strict_funnel_exit_is_returned_not_raised(fmu_dir):
    # Jacobi at 4 ms leaves the yaw-rate funnel in the first tenth of a second
    # (the initial transient peaks at |xi_r| = 0.998 even at 1 ms).
    spec = RunSpec("paper", "jacobi", 16 * GRID, 1e-3, 1.0, strict=True, mode="funnel")
    o = execute(spec, str(fmu_dir))
    assert not o.completed and not o.holds and o.error is None
    # from data, not log text: the channel nearest its bound at the last recorded point before the exit
    assert o.exit_channel == "r" and 0.9 < o.exit_xi < 1.0
    assert 0.0 < o.exit_time < 0.5 and o.t_reached <= o.exit_time
    assert o.margin is None and "LEFT THE FUNNEL" in o.status()
    ok = execute(RunSpec("paper", "gauss-seidel", 1e-3, 1e-3, 1.0, strict=True, mode="funnel"), str(fmu_dir))
    assert ok.holds and ok.completed and ok.steps == 1000
    assert 0.99 < max(ok.peak_xi.values()) < 1.0 and ok.margin == pytest.approx(1 - max(ok.peak_xi.values()))


# --------------------------------------------------------------------------- smoke test of the CLI


def test_verify_quick_writes_tables_and_figures(fmu_dir, tmp_path):
    out = tmp_path / "verification"
    env = dict(os.environ, COSIM_FMU_DIR=str(fmu_dir), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "cosim", "verify", "--quick", "--out", str(out)],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("convergence", "orders", "substeps", "step_limit", "margins"):
        assert (out / f"{name}.csv").stat().st_size > 0
        md = (out / f"{name}.md").read_text()
        assert md.startswith("| ") and "|---|" in md
    for name in ("convergence", "substeps", "step_limit", "errors_1ms", "errors_1ms_difference"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "convergence.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {(r["algorithm"], float(r["h_ms"])) for r in rows} == {
        (a, h) for a in ("gauss-seidel", "jacobi") for h in (0.5, 1.0, 2.0)}
    gs1 = next(r for r in rows if r["algorithm"] == "gauss-seidel" and float(r["h_ms"]) == 1.0)
    assert 1e-5 < float(gs1["max_pos_m"]) < 1.1e-3 and gs1["funnel"] == "held"
    summary = json.loads((out / "summary.json").read_text())
    assert 0.8 <= summary["verdict"]["order_gauss-seidel"]["max_pos_m"] <= 1.3
    assert summary["verdict"]["dominant"]["source"].startswith("coupling hold")
    assert set(summary["verdict"]["step_limits"]) == {"paper/gauss-seidel", "paper/jacobi"}
    assert "## Verdict" in (out / "summary.md").read_text()
