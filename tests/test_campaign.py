"""Robustness campaigns (cosim.campaign): spec parsing and validation, reproducible
sampling, rotations, the row of one run for every outcome, and tiny campaigns
through the process pool (CSV, JSON and Markdown written; failures are rows)."""

from __future__ import annotations

import argparse
import csv
import json
import math

import numpy as np
import pytest

from cosim import campaign as C
from cosim.campaign import CampaignSpecError, parse_spec

PAPER_R0 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def _spec(body: str, head: str = 'scenario = "paper"\nsampling = "lhs"\nruns = 8\nseed = 3\n') -> str:
    return "[campaign]\n" + head + body


@pytest.fixture(autouse=True)
def _fmus(fmu_dir, monkeypatch):
    """Bare FMU names resolve to the session's freshly built FMUs (never artifacts/)."""
    monkeypatch.setenv("COSIM_FMU_DIR", str(fmu_dir))


@pytest.fixture(scope="module")
def paper_system(fmu_dir):
    spec = parse_spec(_spec('[parameters."plant.m_u"]\nscale = [0.5, 2.0]\n'))
    return C.base_system(spec, fmu_dir=fmu_dir)


# --------------------------------------------------------------------------- spec


def test_builtin_specs_parse_and_have_the_documented_shape():
    mu = C.load_spec("model-uncertainty")
    assert mu.sampling == "lhs" and mu.stop_time == 60.0 and mu.workers == 2
    targets = [t for p in mu.parameters for t in p.targets]
    assert sorted(targets) == sorted([f"plant.{n}" for n in ("m_u", "m_v", "m_w", "m_p", "m_q", "m_r", "X_u",
                                                             "Y_v", "Z_w", "K_p", "M_q", "N_r")]
                                     + ["disturbance.seed"])
    assert all(p.bounds == (0.5, 2.0) and p.log for p in mu.parameters if p.kind == "scale")
    mb = C.load_spec("munk-boundary")
    assert mb.sampling == "grid" and mb.n_runs == 24
    assert mb.set["reference.shape"] == 1


def test_syntax_problems_are_collected_and_located():
    text = _spec('''
[parameters."plant.m_u"]
scale = [2.0, 0.5]

[parameters."plant.m_v"]
scale = [0.5, 2.0]
uniform = [1.0, 2.0]

[parameters."plant.m_w"]
scale = [0.5, 2.0]
points = 3

[parameters."disturbance.seed"]
integers = [1.5, 9]
''', head='scenario = "paper"\nsampling = "lhs"\nruns = 8\nsed = 3\n')
    with pytest.raises(CampaignSpecError) as exc:
        parse_spec(text, source="bad.toml")
    msg = str(exc.value)
    assert len(exc.value.problems) == 5, msg
    assert "bad.toml: [campaign] unknown key 'sed'; did you mean 'seed'?" in msg
    assert 'scale = [2.0, 0.5]: low must be <= high' in msg
    assert "needs exactly one distribution" in msg and "has scale, uniform" in msg
    assert 'points applies to sampling = "grid" only' in msg
    assert "integers = [1.5, 9] must be two integers" in msg


def test_grid_needs_points_and_rejects_runs():
    with pytest.raises(CampaignSpecError) as exc:
        parse_spec(_spec('[parameters."plant.m_u"]\nscale = [0.5, 2.0]\n',
                         head='scenario = "paper"\nsampling = "grid"\nruns = 4\n'))
    assert "runs does not apply" in str(exc.value)
    assert "needs points = N" in str(exc.value)


def test_unknown_names_are_caught_before_any_run_with_close_matches(tmp_path):
    spec = parse_spec(_spec('''
[parameters."plant.m_uu"]
scale = [0.5, 2.0]

[parameters."plnt.m_v"]
scale = [0.5, 2.0]

[parameters."initial.yw"]
uniform = [60.0, 120.0]

[parameters."disturbance.n_sines"]
scale = [0.5, 2.0]
'''))
    out = tmp_path / "never"
    with pytest.raises(CampaignSpecError) as exc:
        C.run_campaign(spec, out)
    msg = str(exc.value)
    assert "plant has no parameter 'm_uu'" in msg and "did you mean 'm_u'" in msg
    assert "no component 'plnt'" in msg and "did you mean 'plant'" in msg
    assert "unknown virtual name 'initial.yw'" in msg and "'initial.yaw'" in msg
    assert "'disturbance.n_sines' is Integer; use integers or choice" in msg
    assert len(exc.value.problems) == 4
    assert not out.exists()  # nothing ran, nothing written


def test_set_keys_are_checked_too(fmu_dir):
    spec = parse_spec('[campaign]\nscenario = "paper"\nsampling = "grid"\n[set]\n"reference.shap" = 1\n')
    with pytest.raises(CampaignSpecError, match=r"has no parameter 'shap'.*did you mean 'shape'"):
        C.base_system(spec, fmu_dir=fmu_dir)


# --------------------------------------------------------------------------- sampling


def test_sampling_is_reproducible_and_a_latin_hypercube(paper_system):
    text = _spec('''
[parameters."plant.m_u"]
scale = [0.5, 2.0]

[parameters.damping]
targets = ["plant.Y_v", "plant.N_r"]
scale = [0.5, 2.0]
log = true

[parameters."disturbance.seed"]
integers = [1, 1000]

[parameters."controller.k_r"]
choice = [50.0, 100.0]
''', head='scenario = "paper"\nsampling = "lhs"\nruns = 10\nseed = 7\n')
    spec = parse_spec(text)
    a, b = C.sample(spec, paper_system), C.sample(spec, paper_system)
    assert a == b and len(a) == 10
    assert C.sample(spec.replace(seed=8), paper_system) != a
    f = np.array([r["draws"]["plant.m_u"] for r in a])
    # one draw per stratum of [0.5, 2.0]
    assert sorted(np.floor((f - 0.5) / 1.5 * 10).astype(int)) == list(range(10))
    g = np.log([r["draws"]["damping"] for r in a])
    assert sorted(np.floor((g - math.log(0.5)) / math.log(4.0) * 10).astype(int)) == list(range(10))
    for r in a:
        v, d = r["values"], r["draws"]
        assert v["plant.m_u"] == pytest.approx(215.0 * d["plant.m_u"])
        assert v["plant.Y_v"] == pytest.approx(-100.0 * d["damping"])
        assert v["plant.N_r"] == pytest.approx(-50.0 * d["damping"])
        assert isinstance(v["disturbance.seed"], int) and 1 <= v["disturbance.seed"] <= 1000
    assert sorted(r["values"]["controller.k_r"] for r in a) == [50.0] * 5 + [100.0] * 5
    rnd = C.sample(spec.replace(sampling="random"), paper_system)
    assert rnd == C.sample(spec.replace(sampling="random"), paper_system) and rnd != a


def test_grid_is_the_cartesian_product_first_parameter_slowest(paper_system):
    spec = parse_spec('''
[campaign]
scenario = "paper"
sampling = "grid"
[parameters."plant.m_u"]
scale = [0.5, 2.0]
log = true
points = 3
[parameters."controller.k_r"]
choice = [50.0, 100.0]
''')
    runs = C.sample(spec, paper_system)
    assert spec.n_runs == 6
    assert [(round(r["draws"]["plant.m_u"], 12), r["draws"]["controller.k_r"]) for r in runs] == \
        [(0.5, 50.0), (0.5, 100.0), (1.0, 50.0), (1.0, 100.0), (2.0, 50.0), (2.0, 100.0)]


# --------------------------------------------------------------------------- rotations and virtual names


def test_rotation_zyx_is_proper_and_inverts(paper_system):
    assert C.rotation_zyx(90.0, 0.0) == pytest.approx(PAPER_R0)
    rng = np.random.default_rng(0)
    for yaw, pitch, roll in rng.uniform([-180, -89, -180], [180, 89, 180], size=(20, 3)):
        R = np.array(C.rotation_zyx(yaw, pitch, roll)).reshape(3, 3)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-14) and np.linalg.det(R) == pytest.approx(1.0)
        assert C.zyx_angles(R.ravel()) == pytest.approx((yaw, pitch, roll))
        n = R[:, 0]  # the surge axis, as documented
        assert n == pytest.approx([math.cos(math.radians(yaw)) * math.cos(math.radians(pitch)),
                                   math.sin(math.radians(yaw)) * math.cos(math.radians(pitch)),
                                   -math.sin(math.radians(pitch))])
    over = C.run_overrides(paper_system, {"initial.pitch": -30.0, "current.direction": 0.0})
    R = np.array([over[f"plant.R0_{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)]).reshape(3, 3)
    assert C.zyx_angles(R.ravel()) == pytest.approx((90.0, -30.0, 0.0))  # yaw kept from the base R0
    assert (over["disturbance.current_x"], over["disturbance.current_y"]) == pytest.approx((2.5, 0.0))


# --------------------------------------------------------------------------- one run, every outcome (in-process)


def _task(system, overrides, stop=0.3, **extra):
    from cosim.engine.system import apply_overrides

    system = apply_overrides(system, {"system.stop_time": stop})
    return {"run": 0, "system": system, "overrides": overrides, "controller": "controller", "plant": "plant",
            "record_interval": 0.01, "steady_from": None, **extra}


def test_worker_rows_for_pass_funnel_exit_init_failure_and_invalid(paper_system):
    row = C._worker(_task(paper_system, {}))
    assert row["outcome"] == "pass" and row["violations"] == 0 and row["steps"] == 300
    assert 0.9 < row["peak_r"] < 1.0 and row["worst_channel"] == "r"  # the paper's thin yaw-rate margin
    assert row["ss_from"] == pytest.approx(0.225) and row["e_d_min"] <= row["e_d_max"]
    # rho_r(0) = 4 lowers the first yaw torque and the loop leaves the yaw-rate funnel (README)
    row = C._worker(_task(paper_system, {"controller.rho_r_0": 4.0}))
    assert row["outcome"] == "funnel-exit" and row["violations"] >= 1
    # read from the recorded xi.* (data, not the log text), to the recording interval of 10 ms
    assert row["first_exit_source"] == "recording" and "r" in row["first_exit_channels"].split("+")
    assert 0.05 < row["first_exit_t"] < 0.3 and row["peak_r"] >= 1.0
    strict = C._worker(_task(paper_system, {"controller.rho_r_0": 4.0, "controller.strict": True}))
    assert strict["outcome"] == "funnel-exit" and "strict = true" in strict["error"]
    assert strict["first_exit_source"] == "strict" and strict["first_exit_channels"] == "r"
    # the strict stop is the exact communication point; the recording sees it within one interval
    assert 0.0 <= row["first_exit_t"] - strict["first_exit_t"] < 0.01 + 1e-9
    # an inadmissible start: the surge axis points away from the reference (Assumption 1b)
    bad = C._worker(_task(paper_system, C.run_overrides(paper_system, {"initial.yaw": -90.0})))
    assert bad["outcome"] == "init-failed" and "Assumption 1b" in bad["error"] and bad["steps"] == 0
    inv = C._worker(_task(paper_system, {"system.step": 0.0007}))
    assert inv["outcome"] == "invalid" and "not start_time + an integer multiple" in inv["error"]


# --------------------------------------------------------------------------- through the pool


def test_tiny_campaign_writes_csv_json_md_and_keeps_failures_as_rows(tmp_path, fmu_dir):
    spec = parse_spec('''
[campaign]
name = "tiny"
scenario = "paper"
sampling = "grid"
stop_time = 1.0
workers = 2
[parameters."initial.yaw"]
choice = [90.0, -90.0, 80.0]
''')
    seen = []
    res = C.run_campaign(spec, tmp_path / "tiny", fmu_dir=fmu_dir, progress=lambda r, d, n: seen.append((d, n)))
    assert sorted(seen) == [(1, 3), (2, 3), (3, 3)]
    with open(tmp_path / "tiny" / "campaign.csv", newline="") as f:
        rows = {int(r["run"]): r for r in csv.DictReader(f)}
    assert set(rows) == {0, 1, 2}
    assert rows[0]["outcome"] == "pass" and float(rows[0]["initial.yaw"]) == 90.0
    assert float(rows[0]["peak_r"]) < 1.0 and rows[0]["error"] == ""
    assert rows[1]["outcome"] == "init-failed" and "Assumption 1b" in rows[1]["error"]
    assert rows[2]["outcome"] == "pass" and float(rows[2]["peak_r"]) < float(rows[0]["peak_r"])
    s = json.loads((tmp_path / "tiny" / "summary.json").read_text())
    assert s["runs"] == 3 and sum(s["outcomes"].values()) == 3 and s["outcomes"]["init-failed"] == 1
    assert s["failures"][0]["run"] == 1 and s["spec"]["name"] == "tiny"
    md = (tmp_path / "tiny" / "campaign.md").read_text()
    assert "# Campaign `tiny`" in md and "| init-failed | 1 |" in md and "Pass rate:" in md
    assert [r["run"] for r in res.rows] == [0, 1, 2]


def test_a_worker_that_dies_is_a_crashed_row_and_the_campaign_goes_on(paper_system):
    rows = []
    ok = _task(paper_system, {"system.step": 0.0007})  # fast: rejected before any FMU is loaded
    tasks = [dict(ok, run=0), dict(ok, run=1, _test_exit=3), dict(ok, run=2)]
    C._execute(tasks, 2, rows.append)
    by = {r["run"]: r for r in rows}
    assert sorted(by) == [0, 1, 2]
    assert by[1]["outcome"] == "crashed" and "died 2 time(s)" in by[1]["error"] and "exit code 3" in by[1]["error"]
    assert by[0]["outcome"] == by[2]["outcome"] == "invalid"


def test_cli_arguments_and_spec_errors(tmp_path, capsys):
    ap = argparse.ArgumentParser()
    C.add_arguments(ap)
    args = ap.parse_args(["munk-boundary", "--stop-time", "30", "--workers", "1"])
    spec = C._spec_from_args(args)
    assert (spec.name, spec.stop_time, spec.workers, spec.scenario) == ("munk-boundary", 30.0, 1, "paper")
    args = ap.parse_args(["remus100", "--spec", "model-uncertainty", "--runs", "4", "--seed", "9"])
    spec = C._spec_from_args(args)
    assert (spec.scenario, spec.runs, spec.seed) == ("remus100", 4, 9)
    with pytest.raises(CampaignSpecError, match="is a grid of 24 points"):
        C._spec_from_args(ap.parse_args(["--spec", "munk-boundary", "--runs", "3"]))
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nscenario = "paper"\nsampling = "random"\nruns = 2\n'
                   '[parameters."plant.N_rr"]\nscale = [0.5, 2.0]\n')
    assert C.main(ap.parse_args(["--spec", str(bad), "--out", str(tmp_path / "o")])) == 2
    err = capsys.readouterr().err
    assert "plant has no parameter 'N_rr'" in err and "did you mean 'N_r'" in err
