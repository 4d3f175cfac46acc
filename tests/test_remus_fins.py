"""The ``remus100-fins`` scenario (PPC -> WrenchAllocator -> Remus100Plant) and its study.

Oracles: the fin-lift closed forms of shared/notes/remus100.md
(delta_r = N / (2.729 U_rh^2), delta_s = -M / (3.821 U_rv^2)), written here
from the notes, not from :mod:`auvppc.allocation`; hand-built recordings for
the study's reduction; the analytic rudder fraction of a helix without
current.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim import scenarios
from cosim.cli import main as cli_main
from cosim.engine.master import run
from cosim.engine.system import validate
from cosim.studies import remus_fins


#: the command line and bare FMU names on the session's FMUs (conftest.session_fmus)
pytestmark = pytest.mark.usefixtures("session_fmus")


SHORT = {"system.stop_time": 5.0, "recording.interval": 0.01}


@pytest.fixture(scope="module")
def short_run(fmu_dir):
    system = scenarios.load("remus100-fins", SHORT, fmu_dir=fmu_dir)
    return system, run(system)


def test_scenario_loads_validates_and_closes_the_loop_through_the_allocator(fmu_dir):
    system = scenarios.load("remus100-fins", fmu_dir=fmu_dir)
    assert validate(system) == []
    assert list(system.order) == ["controller", "allocator", "plant", "disturbance", "reference"]
    kinds = {c.name: str(c.fmu) for c in system.components}
    assert kinds["plant"] == "Remus100Plant" and kinds["allocator"] == "WrenchAllocator"
    wires = {(c.src, c.dst) for c in system.connections}
    assert ("controller.tau.*", "allocator.tau.*") in wires
    assert ("plant.nu_r.*", "allocator.nu.*") in wires        # through the water, not over ground
    assert ("allocator.cmd.*", "plant.cmd.*") in wires
    assert not any(t.startswith("plant.tau") for _, t in wires)  # no wrench straight into the plant


def test_short_run_is_finite_and_the_fins_obey_the_lift_closed_forms(short_run):
    _, res = short_run
    d = res.data
    assert d["time"][-1] == pytest.approx(5.0)
    for name in d.dtype.names:
        assert np.all(np.isfinite(d[name].astype(float))), name
    assert d["controller.funnel.violations"][-1] == 0
    # the vehicle starts moving (u0 = 1.5 m/s over ground, 1.9 through the 0.4 m/s head current) and keeps moving
    assert d["plant.nu_r.u"][0] == pytest.approx(1.9, abs=1e-9)
    assert d["plant.nu.u"].min() > 1.2
    # recorded row k holds the allocator's commands of t_{k-1} on the speed recorded at t_{k-1}
    N, M = d["controller.tau.N"][1:], d["controller.tau.M"][1:]
    u, v, w = (d[f"plant.nu_r.{c}"][:-1] for c in "uvw")
    ok = ~(d["allocator.sat.delta_r"][1:].astype(bool) | d["allocator.sat.delta_s"][1:].astype(bool))
    assert ok.all()
    np.testing.assert_allclose(d["allocator.cmd.delta_r"][1:], N / (2.729 * (u * u + v * v)), rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(d["allocator.cmd.delta_s"][1:], -M / (3.821 * (u * u + w * w)), rtol=2e-3,
                               atol=1e-6)
    # the rudder lag (0.1 s) follows its command: the plant's state is the command, filtered
    assert np.max(np.abs(d["plant.act.delta_r"] - d["allocator.cmd.delta_r"])) < math.radians(2.0)
    assert np.abs(d["allocator.cmd.delta_r"]).max() > 1e-4   # the rudder actually works


def test_cli_run_writes_the_actuator_figure(tmp_path):
    out = tmp_path / "fins"
    assert cli_main(["run", "remus100-fins", "--stop-time", "4", "--out", str(out)]) == 0
    for name in ("results.csv", "summary.json", "trajectory.png", "errors.png", "actuators.png"):
        assert (out / name).exists(), name
    assert (out / "actuators.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = json.loads((out / "summary.json").read_text())
    assert s["macro_steps"] == 400 and s["us_per_macro_step"] > 0


def test_cli_draws_no_actuator_figure_without_an_allocator(tmp_path):
    out = tmp_path / "paper"
    assert cli_main(["run", "paper", "--stop-time", "0.2", "--out", str(out)]) == 0
    assert (out / "errors.png").exists() and not (out / "actuators.png").exists()


def _recording(n=101, dt=0.1):
    names = ["time"] + [f"controller.xi.{c}" for c in "dotuqr"] + [f"controller.xi_peak.{c}" for c in "dotuqr"] + \
        ["controller.funnel.violations", "allocator.sat.n", "allocator.sat.delta_r", "allocator.sat.delta_s",
         "plant.nu_r.u"]
    d = np.zeros(n, dtype=[(k, "f8") for k in names])
    d["time"] = np.arange(n) * dt
    d["plant.nu_r.u"] = 1.5
    return d


def test_row_reports_the_first_exit_its_channel_and_the_saturation_before_it():
    d = _recording()
    d["allocator.sat.delta_r"][40:61] = 1.0       # 2.1 s of rudder saturation, from t = 4.0 s
    d["allocator.sat.n"][10:13] = 1.0             # 0.3 s of propeller saturation
    d["controller.xi.r"][55:] = 1.2               # yaw rate leaves its funnel at t = 5.5 s
    d["controller.xi_peak.r"][55:] = 1.2
    d["controller.funnel.violations"][55:] = 1
    d["plant.nu_r.u"][55] = 1.04
    r = remus_fins.row(d)
    assert r["held"] is False and r["violations"] == 1
    assert r["exit_t"] == pytest.approx(5.5) and r["exit_channels"] == "r"
    assert r["cause"] == "saturation: delta_r" and r["u_r_at_exit"] == pytest.approx(1.04)
    assert r["sat_delta_r_s"] == pytest.approx(2.1) and r["sat_delta_r_longest_s"] == pytest.approx(2.1)
    assert r["sat_delta_r_first"] == pytest.approx(4.0)
    assert r["sat_n_s"] == pytest.approx(0.3) and r["sat_delta_s_s"] == 0.0


def test_row_of_a_run_that_holds_has_no_exit_and_an_unsaturated_exit_has_no_cause():
    d = _recording()
    d["controller.xi_peak.o"][:] = 0.7
    r = remus_fins.row(d)
    assert r["held"] is True and r["exit_t"] is None and r["peak_o"] == 0.7
    d["controller.xi.o"][30:] = -1.01
    assert remus_fins.row(d)["cause"] == "no saturation"


def test_rudder_fraction_without_current_is_the_ratio_of_radii():
    """No current: V_r = V_h and r = V_h / R (the heading turns at the course
    rate), so the fraction is R_15(V_h) / R."""
    turns = np.array([[1.0, 0.04, 25.0], [2.0, 0.1, 20.0]])
    f = remus_fins.turn_feasibility(60.0, 1.5, 0.0, turns, descent=0.15)
    vh = math.sqrt(1.5 ** 2 - 0.15 ** 2)
    assert f["V_r"] == pytest.approx(vh, rel=1e-9)
    assert f["rudder_fraction"] == pytest.approx(np.interp(vh, [1.0, 2.0], [25.0, 20.0]) / 60.0, rel=1e-3)
    # a following current lowers the speed through the water and raises the need
    assert remus_fins.turn_feasibility(60.0, 1.5, 0.5, turns)["rudder_fraction"] > f["rudder_fraction"]


def test_study_nominal_and_mission_match_the_scenario_file():
    """The study's nominal mission is remus100-fins-limit's; its hand tuning overrides every gain and funnel."""
    system = scenarios.load(remus_fins.SCENARIO)
    p = {c.name: dict(c.parameters) for c in system.components}
    hand = {**remus_fins.HAND, **remus_fins.tuning(**remus_fins.NOMINAL)}
    assert {f"controller.{k}" for k in p["controller"] if k != "strict"} <= set(hand)
    for k, v in remus_fins.mission().items():
        comp, name = k.split(".", 1)
        assert p[comp][name] == pytest.approx(v, rel=2e-3), k
