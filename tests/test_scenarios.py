"""The built-in scenarios end to end: the paper's claim at full length, the
CLI's outputs, the FMUs against the same-core monolithic loop, and a failing
FMU mid-run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import SCENARIOS, main as cli_main
from cosim.engine.errors import CosimError
from cosim.engine.master import run
from cosim.oracles.monolithic import run_monolithic
from cosim.engine.system import apply_overrides, load_system

CHANNELS = ("d", "o", "t", "u", "q", "r")


#: the command line and bare FMU names on the session's FMUs (conftest.session_fmus)
pytestmark = pytest.mark.usefixtures("session_fmus")


def _params(system) -> dict[str, dict]:
    return {Path(str(c.fmu)).stem: dict(c.parameters) for c in system.components}


@pytest.fixture(scope="module")
def paper_cli_run(session_fmus, tmp_path_factory):
    """`python -m cosim run paper` at full length (200 s, 200,000 steps)."""
    out = tmp_path_factory.mktemp("paper_run")
    assert cli_main(["run", "paper", "--out", str(out)]) == 0
    return out


def test_paper_scenario_holds_the_funnel_full_length(paper_cli_run):
    s = json.loads((paper_cli_run / "summary.json").read_text())
    assert s["t_end"] == pytest.approx(200.0)
    assert s["macro_steps"] == 200_000
    # xi_peak.* is the controller's own running peak over every communication point
    for ch in CHANNELS:
        assert s["funnel"][ch]["peak_abs_xi"] < 1.0, ch
        assert s["funnel"][ch]["first_exit_time"] is None, ch
    assert s["violations"] == 0
    assert s["funnel_held"] is True
    ss = s["steady_state"]
    assert ss["from_time"] > 50.0  # after the transient of rho_d (l_d = 0.1 1/s)
    assert 0.05 < ss["e_d_min"] and ss["e_d_max"] < 0.1
    assert ss["abs_e_o_max"] < 0.01 and ss["abs_e_t_max"] < 0.01
    assert ss["meets_paper_specs"] is True


def test_paper_cli_writes_all_outputs(paper_cli_run):
    from fmpy.util import read_csv
    import matplotlib.image as mpimg

    res = read_csv(str(paper_cli_run / "results.csv"))
    assert res.dtype.names[0] == "time"
    assert {"plant.pose.x", "controller.err.e_d", "controller.xi.r", "reference.ref.x"} <= set(res.dtype.names)
    assert len(res) == 20_001 and res["time"][-1] == pytest.approx(200.0)
    assert np.all(np.isfinite(res["plant.pose.x"]))
    for name in ("trajectory.png", "errors.png"):
        p = paper_cli_run / name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(str(p))
        assert img.shape[0] > 300 and img.shape[1] > 300
        # a plot, not a blank canvas: many distinct colours, a real spread of values
        assert img[..., :3].std() > 0.05
        assert len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
    s = json.loads((paper_cli_run / "summary.json").read_text())
    for key in ("control_effort", "wall_time_s", "real_time_factor", "versions"):
        assert key in s
    assert s["control_effort"]["int_abs_X"] > 0


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmus_equal_the_monolithic_loop(fmu_dir, algorithm):
    """Same core, same exchange: the co-simulation of the four FMUs and the
    plain Python loop agree to round-off (they share every arithmetic op)."""
    system = load_system(SCENARIOS / "paper.toml", fmu_dir=fmu_dir)
    system = apply_overrides(system, {"system.stop_time": 5.0, "system.algorithm": algorithm})
    co = run(system)
    p = _params(system)
    mono = run_monolithic(p["AuvPlant"], p["PpcController"], p["OceanDisturbance"], p["ReferenceTrajectory"],
                          step=system.step, stop_time=system.stop_time, algorithm=algorithm,
                          record_every=1)
    every = int(round(system.output_interval / system.step))
    rows = np.arange(len(co.data) - 1)          # the last row (t = T) has no monolithic twin
    k = rows * every                             # macro-step index of each recorded row
    assert np.allclose(co.data["time"][rows], mono.data["time"][k], rtol=0, atol=1e-12)
    for col, mcol in (("plant.pose.x", "x"), ("plant.pose.y", "y"), ("plant.pose.z", "z"), ("plant.nu.u", "u"),
                      ("plant.nu.v", "v"), ("plant.nu.w", "w"), ("plant.nu.p", "p"), ("plant.nu.r", "r")):
        np.testing.assert_allclose(co.data[col][rows], mono.data[mcol][k], rtol=0, atol=1e-12, err_msg=col)
    # the controller's held output at t_k (k >= 1) is the law evaluated at t_{k-1}
    kc = np.maximum(k - 1, 0)
    for col, mcol in (("controller.tau.X", "X"), ("controller.tau.N", "N"), ("controller.err.e_d", "e_d"),
                      ("controller.xi.r", "xi_r"), ("controller.xi.o", "xi_o")):
        np.testing.assert_allclose(co.data[col][rows], mono.data[mcol][kc], rtol=1e-12, atol=1e-9, err_msg=col)
    assert co.data["controller.funnel.violations"][-1] == mono.violations == 0
    peaks = [co.data[f"controller.xi_peak.{c}"][-1] for c in CHANNELS]
    np.testing.assert_allclose(peaks, mono.peak_xi, rtol=1e-12)


def test_gauss_seidel_removes_the_jacobi_delay(fmu_dir):
    """Jacobi applies the wrench one step late: the two runs differ, and the
    difference is first order in h (it shrinks with the step)."""
    base = load_system(SCENARIOS / "paper.toml", fmu_dir=fmu_dir)
    diffs = []
    for h in (2e-3, 1e-3):
        s = apply_overrides(base, {"system.stop_time": 2.0, "system.step": h, "plant.h_int": h,
                                   "system.algorithm": "gauss-seidel"})
        gs = run(s)
        ja = run(apply_overrides(s, {"system.algorithm": "jacobi"}))
        diffs.append(np.max(np.abs(gs.data["plant.pose.y"] - ja.data["plant.pose.y"])))
    assert diffs[0] > 0 and diffs[1] > 0
    assert 1.5 < diffs[0] / diffs[1] < 2.6


def test_remus100_scenario_holds_the_funnel(fmu_dir, tmp_path):
    system = load_system(SCENARIOS / "remus100.toml", fmu_dir=fmu_dir)
    res = run(system, out_dir=tmp_path)
    d = res.data
    assert d["controller.funnel.violations"][-1] == 0
    assert max(d[f"controller.xi_peak.{c}"][-1] for c in CHANNELS) < 1.0
    assert np.max(np.abs(d["plant.nu.p"])) < 1.0  # disturbance gains scaled to the vehicle: roll stays physical
    late = d["time"] > 110.0
    assert 0.05 < d["controller.err.e_d"][late].min() and d["controller.err.e_d"][late].max() < 0.1
    assert (tmp_path / "results.csv").exists()


def test_strict_controller_pushed_out_of_its_funnel_fails_with_partial_results(fmu_dir, tmp_path):
    """A larger rho_r(0) lowers the initial yaw torque and the loop leaves the
    yaw-rate funnel within the first second (docs/facts.md §2); with
    strict = true that ends the run with CosimError, and the rows recorded so
    far are written."""
    system = load_system(SCENARIOS / "paper.toml", fmu_dir=fmu_dir)
    system = apply_overrides(system, {"controller.rho_r_0": 6.0, "controller.strict": True,
                                      "system.stop_time": 5.0})
    with pytest.raises(CosimError) as info:
        run(system, out_dir=tmp_path)
    err = info.value
    assert err.component == "controller" and "DoStep" in err.call
    assert 0.0 < err.time < 1.0
    text = str(err)
    assert "funnel exit" in text and "xi_r" in text and "strict" in text
    assert err.result is not None and 1 < len(err.result.data) < 501
    assert err.result.data["time"][-1] <= err.time + 1e-12
    from fmpy.util import read_csv
    saved = read_csv(str(tmp_path / "results.csv"))
    assert len(saved) == len(err.result.data)


def test_non_strict_controller_counts_the_exit_and_keeps_running(fmu_dir):
    system = load_system(SCENARIOS / "paper.toml", fmu_dir=fmu_dir)
    system = apply_overrides(system, {"controller.rho_r_0": 6.0, "system.stop_time": 3.0})
    res = run(system)
    d = res.data
    assert d["controller.funnel.violations"][-1] >= 1
    assert not d["controller.funnel.ok"].all()
    assert np.all(np.isfinite(d["controller.tau.N"]))
    # the FMUs escape '#' as '##' in log messages (an FMI Library host reads '#r12#' as a value reference)
    assert any("funnel exit #1" in m.message.replace("##", "#") for m in res.messages.get("controller", []))


def test_paper_literal_values_are_rejected_with_the_condition(fmu_dir):
    """The paper's own Sec. V funnels break condition b of Sec. IV-A."""
    system = load_system(SCENARIOS / "paper.toml", fmu_dir=fmu_dir)
    system = apply_overrides(system, {"controller.rho_o_0": 0.45, "controller.rho_r_0": 2.0,
                                      "system.stop_time": 1.0})
    with pytest.raises(CosimError) as info:
        run(system)
    assert info.value.component == "controller"
    assert "rho_o_0 must exceed |e_o(0)| = 0.688" in str(info.value)


def test_cli_list_and_info(capsys):
    assert cli_main(["list"]) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "remus100" in out
    assert cli_main(["info", "PpcController"]) == 0
    out = capsys.readouterr().out
    assert "tau.X" in out and "N.m" in out and "rho_o_0" in out


def test_master_runs_fmus_stored_under_spaces_and_non_ascii(fmu_dir, tmp_path):
    """FMU files under a path with spaces and non-ASCII characters: the master
    extracts them to its own temporary directory, so pythonfmu 0.7.0's
    resource-URI decoding (only %20, see tests/compliance) is not in the way."""
    import shutil

    where = tmp_path / "dir with space" / "ünïcødé"
    where.mkdir(parents=True)
    for f in [*fmu_dir.glob("*.fmu"), *fmu_dir.glob("*_OspModelDescription.xml")]:   # FMUs and their ports
        shutil.copy(f, where / f.name)
    system = load_system(SCENARIOS / "paper.toml", fmu_dir=where)
    system = apply_overrides(system, {"system.stop_time": 0.5})
    res = run(system)
    ref = run(load_system(SCENARIOS / "paper.toml", fmu_dir=fmu_dir).replace(stop_time=0.5))
    assert (res.data["plant.pose.x"] == ref.data["plant.pose.x"]).all()
    assert "ü" in str(system.resolve_fmu("plant"))


def test_cli_campaign_is_wired(capsys):
    assert cli_main(["campaign", "munk-boundary", "--show-spec"]) == 0
    out = capsys.readouterr().out
    assert "m_u" in out and "grid" in out


def test_a_funnel_exit_is_reported_as_data_by_the_fmu_and_the_monolithic_loop(fmu_dir):
    """A larger rho_r(0) lowers the initial yaw torque and the loop leaves the
    yaw-rate funnel early (docs/facts.md §2): the controller's
    ``funnel.first_exit_*`` outputs and the monolithic loop's FunnelMonitor
    give the same time and channel, and the same episode count."""
    system = load_system(SCENARIOS / "paper.toml", {"controller.rho_r_0": 6.0, "system.stop_time": 2.0},
                         fmu_dir=fmu_dir)
    co = run(system)
    p = _params(system)
    mono = run_monolithic(p["AuvPlant"], p["PpcController"], p["OceanDisturbance"], p["ReferenceTrajectory"],
                          step=system.step, stop_time=system.stop_time, record_every=100)
    assert mono.violations >= 1 and mono.first_exit_channel in range(1, 7)
    assert co.data["controller.funnel.first_exit_channel"][-1] == mono.first_exit_channel
    assert co.data["controller.funnel.first_exit_time"][-1] == pytest.approx(mono.first_exit_time, abs=1e-12)
    assert co.data["controller.funnel.violations"][-1] == mono.violations
    # before the exit the outputs hold the documented sentinels
    assert co.data["controller.funnel.first_exit_time"][0] == -1.0
    assert co.data["controller.funnel.first_exit_channel"][0] == 0
