"""Robustness campaigns (cosim.campaign): spec parsing and validation, reproducible
sampling, rotations, the row of one run for every outcome, and tiny campaigns
through the process pool (CSV, JSON and Markdown written; failures are rows)."""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim import campaign as C
from cosim.campaign import cli as campaign_cli
from cosim.campaign import run as campaign_run
from cosim.campaign import CampaignSpecError, parse_spec

PAPER_R0 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
REPO = Path(__file__).resolve().parents[1]


def _square(x: int) -> int:
    if x < 0:
        raise ValueError("negative")
    return x * x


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


def test_set_gives_components_their_own_rate(fmu_dir):
    """[set] "components.NAME.step" is a campaign's per-component rate; wrong names and values are refused."""
    spec = parse_spec('[campaign]\nscenario = "paper"\nsampling = "grid"\n[set]\n'
                      '"components.disturbance.step" = 0.01\n"components.reference.step" = 0.01\n')
    system = C.base_system(spec, fmu_dir=fmu_dir)
    steps = {c.name: c.step for c in system.components}
    assert steps == {"plant": None, "controller": None, "disturbance": 0.01, "reference": 0.01}
    for body, msg in (('"components.disturbanc.step" = 0.01', r"no component 'disturbanc'.*did you mean 'disturbance'"),
                      ('"components.disturbance.seed" = 3', r"only components.disturbance.step can be set"),
                      ('"components.disturbance.step" = -1.0', r"takes a step > 0")):
        bad = parse_spec('[campaign]\nscenario = "paper"\nsampling = "grid"\n[set]\n' + body + "\n")
        with pytest.raises(CampaignSpecError, match=msg):
            C.base_system(bad, fmu_dir=fmu_dir)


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
    row = campaign_run._worker(_task(paper_system, {}))
    assert row["outcome"] == "pass" and row["violations"] == 0 and row["steps"] == 300
    assert 0.9 < row["peak_r"] < 1.0 and row["worst_channel"] == "r"  # the paper's thin yaw-rate margin
    assert row["ss_from"] == pytest.approx(0.225) and row["e_d_min"] <= row["e_d_max"]
    # rho_r(0) = 4 lowers the first yaw torque and the loop leaves the yaw-rate funnel (README)
    row = campaign_run._worker(_task(paper_system, {"controller.rho_r_0": 4.0}))
    assert row["outcome"] == "funnel-exit" and row["violations"] >= 1
    # read from the controller's funnel.first_exit_* outputs (data, not the log text), exactly
    assert row["first_exit_source"] == "outputs" and "r" in row["first_exit_channels"].split("+")
    assert 0.05 < row["first_exit_t"] < 0.3 and row["peak_r"] >= 1.0
    strict = campaign_run._worker(_task(paper_system, {"controller.rho_r_0": 4.0, "controller.strict": True}))
    assert strict["outcome"] == "funnel-exit" and "strict = true" in strict["error"]
    assert strict["first_exit_source"] == "strict" and strict["first_exit_channels"] == "r"
    # the strict stop is the exact communication point, and so is the outputs' first exit
    assert row["first_exit_t"] == pytest.approx(strict["first_exit_t"], abs=1e-12)
    # an inadmissible start: the surge axis points away from the reference (Assumption 1b)
    bad = campaign_run._worker(_task(paper_system, C.run_overrides(paper_system, {"initial.yaw": -90.0})))
    assert bad["outcome"] == "init-failed" and "Assumption 1b" in bad["error"] and bad["steps"] == 0
    inv = campaign_run._worker(_task(paper_system, {"system.step": 0.0007}))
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
    campaign_run._execute(tasks, 2, rows.append)
    by = {r["run"]: r for r in rows}
    assert sorted(by) == [0, 1, 2]
    assert by[1]["outcome"] == "crashed" and "died 2 time(s)" in by[1]["error"] and "exit code 3" in by[1]["error"]
    assert by[0]["outcome"] == by[2]["outcome"] == "invalid"


def test_cli_arguments_and_spec_errors(tmp_path, capsys):
    ap = argparse.ArgumentParser()
    C.add_arguments(ap)
    args = ap.parse_args(["munk-boundary", "--stop-time", "30", "--workers", "1"])
    spec = campaign_cli._spec_from_args(args)
    assert (spec.name, spec.stop_time, spec.workers, spec.scenario) == ("munk-boundary", 30.0, 1, "paper")
    args = ap.parse_args(["remus100", "--spec", "model-uncertainty", "--runs", "4", "--seed", "9"])
    spec = campaign_cli._spec_from_args(args)
    assert (spec.scenario, spec.runs, spec.seed) == ("remus100", 4, 9)
    with pytest.raises(CampaignSpecError, match="is a grid of 24 points"):
        campaign_cli._spec_from_args(ap.parse_args(["--spec", "munk-boundary", "--runs", "3"]))
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nscenario = "paper"\nsampling = "random"\nruns = 2\n'
                   '[parameters."plant.N_rr"]\nscale = [0.5, 2.0]\n')
    assert C.main(ap.parse_args(["--spec", str(bad), "--out", str(tmp_path / "o")])) == 2
    err = capsys.readouterr().err
    assert "plant has no parameter 'N_rr'" in err and "did you mean 'N_r'" in err


# --------------------------------------------------------------------------- statistics and sampling


def test_wilson_interval_matches_the_roots_of_its_defining_quadratic():
    # Oracle: the interval is {p : (k/n - p)^2 <= z^2 p (1 - p) / n}, whose ends are the roots of
    # (1 + z^2/n) p^2 - (2 k/n + z^2/n) p + (k/n)^2 = 0.
    z = 1.959963984540054
    for k, n in [(0, 10), (3, 48), (18, 20), (10, 10), (512, 1000), (1, 1)]:
        ph = k / n
        roots = np.sort(np.roots([1 + z * z / n, -(2 * ph + z * z / n), ph * ph]).real)
        assert C.wilson(k, n) == pytest.approx(tuple(roots), abs=1e-12)
    assert C.wilson(0, 0) is None
    assert C.wilson(48, 48)[1] == 1.0 and C.wilson(0, 48)[0] == 0.0


def test_random_draws_depend_on_seed_and_index_alone_and_redraws_are_counted(fmu_dir):
    spec = C.load_spec("robustness").replace(runs=12)
    system = C.base_system(spec, fmu_dir=fmu_dir)
    every = C.sample(spec, system)
    assert [r["run"] for r in every] == list(range(12))
    alone = C.sample(spec, system, [7, 3])
    assert alone == [every[7], every[3]]
    assert C.sample(spec.replace(runs=500), system, [7])[0] == every[7]  # not on how many runs there are
    assert sum(r["redraws"]["slender"] for r in every) > 0  # 12 free masses often break slenderness
    plant = "plant"
    for r in every:
        v = r["values"]
        assert v[f"{plant}.m_v"] >= v[f"{plant}.m_u"] and v[f"{plant}.m_w"] >= v[f"{plant}.m_u"]
        assert C.plausibility(system, v) == C.SLENDER and C.admissibility_problems(system, v) == []
        assert abs(v["initial.yaw"] - 90.0) <= 30.0 and 0.0 <= v["current.speed"] <= 2.5
        off = np.array([v["plant.x0"] - 0.0, v["plant.y0"] + 16.0, v["plant.z0"] + 12.0])
        assert np.linalg.norm(off) <= 10.0
    # the admissibility check is the controller's own: yaw -90 from the paper's start breaks Assumption 1b
    paper = C.base_system(parse_spec(_spec('[parameters."plant.m_u"]\nscale = [0.5, 2.0]\n')), fmu_dir=fmu_dir)
    assert any("Assumption 1b" in p for p in C.admissibility_problems(paper, {"initial.yaw": -90.0}))


def test_munk_columns_only_when_the_spec_asks(fmu_dir):
    spec = C.load_spec("robustness")
    names = C.columns_of(spec, C.base_system(spec, fmu_dir=fmu_dir)).names
    assert "munk_ratio" not in names and "class" in names and "redraws_slender" in names
    mu = C.load_spec("model-uncertainty")
    assert "munk_ratio" in C.columns_of(mu, C.base_system(mu, fmu_dir=fmu_dir)).names


# --------------------------------------------------------------------------- resume, Parquet, replay, Dask

TINY = dict(runs=4, stop_time=0.3, workers=2)


def _table(out) -> list[dict]:
    rows = C.read_parquet_rows(out / "campaign.parquet")
    return [{k: v for k, v in r.items() if k not in C.TIMING_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def tiny_run(fmu_dir, tmp_path_factory):
    """The robustness spec, 4 runs of 0.3 s, uninterrupted."""
    spec = C.load_spec("robustness").replace(**TINY)
    out = tmp_path_factory.mktemp("camp") / "full"
    C.run_campaign(spec, out, fmu_dir=fmu_dir)
    return spec, out


def test_parquet_has_types_units_and_a_manifest(tiny_run):
    import pyarrow.parquet as pq

    spec, out = tiny_run
    t = pq.read_table(out / "campaign.parquet")
    assert t.num_rows == 4 and t.column("run").to_pylist() == [0, 1, 2, 3]
    f = t.schema.field("first_exit_t")
    assert str(f.type) == "double" and f.metadata[b"unit"] == b"s"
    assert t.schema.field("plant.m_u").metadata[b"unit"] == b"kg"
    assert t.schema.field("current.speed").metadata[b"unit"] == b"m/s"
    assert str(t.schema.field("violations").type) == "int64"
    units = json.loads(t.schema.metadata[b"cosim.units"])
    assert units["max_abs_u"] == "m/s"
    man = json.loads((out / "manifest.json").read_text())
    assert man["seed"] == 2026 and man["runs"] == 4 and set(man["fmu_sha256"]) == {
        "AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory"}
    assert man["versions"]["fmpy"] and man["spec"]["stop_time"] == 0.3
    # the CSV export holds the same rows
    with open(out / "campaign.csv", newline="") as fh:
        assert [int(r["run"]) for r in csv.DictReader(fh)] == [0, 1, 2, 3]


def test_resume_runs_exactly_the_missing_runs_and_gives_the_same_table(tiny_run, fmu_dir, tmp_path):
    import shutil

    spec, full = tiny_run
    out = tmp_path / "resumed"
    shutil.copytree(full, out)
    for i in (1, 3):  # as if interrupted: two rows never finished, the CSV's last line torn
        (out / "rows" / f"run-{i:06d}.parquet").unlink()
    (out / "campaign.parquet").unlink()
    text = (out / "campaign.csv").read_text()
    (out / "campaign.csv").write_text(text[:-25])
    with pytest.raises(C.CampaignStateError, match="is not empty"):
        C.run_campaign(spec, out, fmu_dir=fmu_dir)
    with pytest.raises(C.CampaignStateError, match=r"stop_time: was 0\.3, now 0\.4"):
        C.run_campaign(spec.replace(stop_time=0.4), out, fmu_dir=fmu_dir, resume=True)
    seen = []
    C.run_campaign(spec, out, fmu_dir=fmu_dir, resume=True, progress=lambda r, d, n: seen.append(r["run"]))
    assert sorted(seen) == [1, 3]
    assert _table(out) == _table(full)
    with open(out / "campaign.csv", newline="") as fh:
        assert [int(r["run"]) for r in csv.DictReader(fh)] == [0, 1, 2, 3]
    C.run_campaign(spec, out, fmu_dir=fmu_dir, overwrite=True)
    assert _table(out) == _table(full)


def test_report_on_a_partial_campaign_names_the_missing_runs(tiny_run, fmu_dir, tmp_path):
    import shutil

    spec, full = tiny_run
    out = tmp_path / "partial"
    shutil.copytree(full, out)
    (out / "rows" / "run-000002.parquet").unlink()
    C.rebuild_reports(spec, out, fmu_dir=fmu_dir)
    md = (out / "campaign.md").read_text()
    assert "INCOMPLETE: 3 of 4 runs; 1 missing** (indices 2)" in md
    s = json.loads((out / "summary.json").read_text())
    assert s["missing_runs"] == [2] and s["fractions"]["all"]["pass"]["n"] == 3


def test_replay_figures_are_bitwise_the_campaign_row(tiny_run, fmu_dir):
    spec, out = tiny_run
    rep = C.replay(spec, out, 1, fmu_dir=fmu_dir)
    assert rep.campaign_row is not None and rep.differences == []
    assert rep.row["peak_r"] == rep.campaign_row["peak_r"] and rep.row["max_abs_v"] == rep.campaign_row["max_abs_v"]
    assert (rep.out_dir / "results.csv").stat().st_size > 0
    assert (rep.out_dir / "trajectory.png").read_bytes()[:4] == b"\x89PNG"


def test_dask_local_cluster_gives_the_process_pool_table_row_for_row(tiny_run, fmu_dir, tmp_path):
    pytest.importorskip("distributed")
    spec, full = tiny_run
    out = tmp_path / "dask"
    C.run_campaign(spec, out, fmu_dir=fmu_dir, dask="local")
    assert _table(out) == _table(full)
    assert json.loads((out / "summary.json").read_text())["backend"] == "local"


# --------------------------------------------------------------------------- signals and orphans (the CLI)


def _children(pid: int) -> set[int]:
    out = set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = open(f"/proc/{d}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(d))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start_cli(tmp_path, fmu_dir, out, runs=40, stop=2.0):
    env = dict(os.environ, COSIM_FMU_DIR=str(fmu_dir), MPLBACKEND="Agg", TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir(exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "cosim", "campaign", "robustness", "--runs", str(runs),
                             "--stop-time", str(stop), "--out", str(out)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_rows(out, n, timeout=240.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if (out / "rows").is_dir() and len(list((out / "rows").glob("run-*.parquet"))) >= n:
            return
        time.sleep(0.2)
    raise AssertionError(f"no {n} rows in {out} after {timeout} s")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_keeps_every_finished_row_stops_the_workers_and_cleans_up(tmp_path, fmu_dir, sig):
    out = tmp_path / "camp"
    proc = _start_cli(tmp_path, fmu_dir, out)
    _wait_rows(out, 2)
    kids = _children(proc.pid)
    assert kids, "the campaign has worker processes"
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, stderr[-2000:]
    assert "rows kept" in stderr and "--resume" in stderr
    assert "corrupted" not in stderr and "core dumped" not in stderr
    t0 = time.monotonic()
    while any(_alive(k) for k in kids) and time.monotonic() - t0 < 20:
        time.sleep(0.2)
    assert not any(_alive(k) for k in kids), "workers outlived the campaign"
    assert list((tmp_path / "tmp").iterdir()) == [], "temporary folders left behind"
    kept = C.read_parquet_rows(out / "campaign.parquet")
    assert len(kept) >= 2 and len(kept) == len(list((out / "rows").glob("run-*.parquet")))
    assert "INCOMPLETE" in (out / "campaign.md").read_text()


@pytest.mark.slow
def test_a_killed_parent_leaves_no_orphaned_worker(tmp_path, fmu_dir):
    out = tmp_path / "camp"
    proc = _start_cli(tmp_path, fmu_dir, out)
    _wait_rows(out, 1)
    kids = _children(proc.pid)
    grandkids = set().union(*(_children(k) for k in kids)) if kids else set()
    assert kids
    proc.kill()
    proc.wait(timeout=30)
    t0 = time.monotonic()
    while any(_alive(k) for k in kids | grandkids) and time.monotonic() - t0 < 30:
        time.sleep(0.2)
    left = [k for k in kids | grandkids if _alive(k)]
    assert not left, f"orphans after SIGKILL of the parent: {left}"
    assert not any(p.name.startswith("cosim_pool_") for p in (tmp_path / "tmp").iterdir())


def test_pool_priorities_failures_crashes_and_clean_worker_exits():
    from cosim.studies.pool import Crash, Failure, Pool

    order = []
    with Pool(1) as pool:
        for i, pr in enumerate([3, 1, 2]):
            pool.submit(i, _square, (i,), priority=pr)
        pool.submit("boom", _square, (-1,), priority=0)
        pool.submit("die", os._exit, (7,), priority=0.5)
        for key, value in pool.results():
            order.append(key)
            if key == "boom":
                assert isinstance(value, Failure) and value.type == "ValueError" and "negative" in value.message
            elif key == "die":
                assert isinstance(value, Crash) and value.attempts == 2 and value.exitcode == 7
            else:
                assert value == key * key
        procs = [w.proc for w in pool._pool]
    assert order == ["boom", "die", 1, 2, 0]
    assert procs and all(p.exitcode == 0 for p in procs), [p.exitcode for p in procs]  # no abort at exit
