"""The study runner (cosim.studies.runner): the outcome of every kind of run, cases on the pool,
and what every study writes (cosim.analysis.records).

Oracles: hand-built recordings and errors whose outcome follows from the
definitions in :class:`cosim.studies.outcome.Outcome`; the paper scenario
run as a case, against its known start (it holds its funnels over 0.2 s,
docs/facts.md §2) and against an inadmissible initial heading (Assumption 1b).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.records import cell, json_ready, markdown_table, versions
from cosim.engine.errors import CosimError
from cosim.studies.outcome import CAMPAIGN_WORDS, Outcome
from cosim.studies.runner import Case, classify, execute, run_cases

CHANNELS = ("d", "o", "t", "u", "q", "r")


def _recording(peak: float, violations: int) -> np.ndarray:
    names = [f"controller.xi_peak.{c}" for c in CHANNELS] + ["controller.funnel.violations"]
    d = np.zeros(3, dtype=[("time", "f8")] + [(n, "f8") for n in names])
    d["time"] = [0.0, 0.1, 0.2]
    for c in CHANNELS:
        d[f"controller.xi_peak.{c}"] = 0.3
    d["controller.xi_peak.q"][-1] = peak
    d["controller.funnel.violations"][-1] = violations
    return d


def test_every_outcome_has_one_campaign_word_and_the_campaign_reports_them_all():
    from cosim.campaign.spec import OUTCOMES

    assert set(CAMPAIGN_WORDS) == set(Outcome)
    assert len(set(CAMPAIGN_WORDS.values())) == len(Outcome)
    assert OUTCOMES == tuple(CAMPAIGN_WORDS.values())
    assert Outcome.COMPLETED.campaign_word == "pass" and Outcome.FMU_FAILURE.campaign_word == "sim-failed"


def test_classify_follows_the_definitions():
    assert classify(None, 200, _recording(0.9, 0), "controller") is Outcome.COMPLETED
    assert classify(None, 200, _recording(1.2, 0), "controller") is Outcome.FUNNEL_EXIT
    assert classify(None, 200, _recording(0.9, 1), "controller") is Outcome.FUNNEL_EXIT
    assert classify(None, 200, _recording(math.nan, 0), "controller") is Outcome.COMPLETED  # nan is not >= 1
    init = CosimError("controller", "fmi2ExitInitializationMode", 0.0, 4)
    assert classify(init, 0, _recording(0.0, 0)[:0], "controller") is Outcome.INIT_FAILURE
    strict = CosimError("controller", "fmi2DoStep", 1.0, 2)
    assert classify(strict, 1000, _recording(0.99, 0), "controller") is Outcome.FUNNEL_EXIT
    assert classify(strict, 1000, _recording(0.99, 0), "other") is Outcome.FMU_FAILURE   # not the controller's
    assert classify(CosimError("plant", "fmi2DoStep", 1.0, 3), 1000, _recording(0.5, 0), "controller") \
        is Outcome.FMU_FAILURE
    assert classify(ValueError("a bug"), 0, _recording(0.5, 0), "controller") is Outcome.ERROR


def test_records_write_strict_json_and_uniform_cells(tmp_path):
    obj = {"a": math.nan, "b": np.float64(1.5), "c": [math.inf, np.int64(2)], 3: Path("x/y"),
           "d": np.array([1.0, -math.inf])}
    ready = json_ready(obj)
    assert ready == {"a": None, "b": 1.5, "c": [None, 2], "3": "x/y", "d": [1.0, None]}
    json.dumps(ready, allow_nan=False)
    assert set(versions()) >= {"python", "fmpy", "pythonfmu", "numpy", "scipy", "auv-ppc-cosim"}
    assert [cell(None), cell(math.nan), cell(True), cell(np.bool_(False))] == ["-", "-", "yes", "no"]
    assert cell(1.23456, ".2f") == "1.23" and cell(0.000123456) == "0.000123" and cell("a|b") == "a\\|b"
    assert cell(12, "s") == "12" and cell(123456) == "123456" and cell(np.int64(7), ".2f") == "7.00"
    assert markdown_table(["x", "y"], [["1", "2"]]) == "| x | y |\n|---|---|\n| 1 | 2 |"


# --------------------------------------------------------------------------- on the pool


def _work(case: Case) -> dict:
    what = case.extra["do"]
    if what == "die":
        os._exit(5)
    if what == "raise":
        raise ValueError("negative")
    return {"id": case.id, "outcome": Outcome.COMPLETED.value, "pid": os.getpid()}


def _failed(case: Case, outcome: Outcome, message: str) -> dict:
    return {"id": case.id, "outcome": outcome.value, "message": message}


def test_run_cases_keeps_case_order_and_turns_crashes_and_exceptions_into_rows():
    cases = [Case(i, scenario="unused", extra={"do": d}, priority=-i)
             for i, d in enumerate(["ok", "raise", "die", "ok"])]
    seen = []
    rows = run_cases(cases, _work, 2, _failed, on_row=seen.append)
    assert [r["id"] for r in rows] == [0, 1, 2, 3] and len(seen) == 4
    assert [r["outcome"] for r in rows] == ["completed", "error", "crashed", "completed"]
    assert "ValueError: negative" in rows[1]["message"] and "Traceback" in rows[1]["message"]
    assert "died 2 time(s)" in rows[2]["message"] and "exit code 5" in rows[2]["message"]
    assert all(r["pid"] != os.getpid() for r in (rows[0], rows[3]))   # in workers, not here
    with pytest.raises(ValueError, match="unique"):
        run_cases([Case(1, scenario="a"), Case(1, scenario="b")], _work, 1, _failed)


def test_a_case_needs_exactly_one_of_scenario_and_system():
    r = execute(Case("neither"))
    assert r.outcome is Outcome.ERROR and "exactly one of scenario and system" in r.message


# --------------------------------------------------------------------------- with the FMUs


def test_paper_cases_completed_init_failure_and_invalid(fmu_dir):
    from cosim import scenarios
    from cosim.campaign.targets import run_overrides

    short = {"system.stop_time": 0.2}
    ok = execute(Case("ok", scenario="paper", overrides=short, fmu_dir=fmu_dir,
                      record=("controller.xi_peak.*", "controller.funnel.*"), record_interval=0.1))
    assert ok.outcome is Outcome.COMPLETED and ok.reached_stop and ok.error is None
    assert ok.steps == 200 and len(ok.data) == 3 and ok.data["time"][-1] == pytest.approx(0.2)
    names = set(ok.data.dtype.names)
    assert names >= {"time", "controller.funnel.violations", *(f"controller.xi_peak.{c}" for c in CHANNELS)}
    assert all(n == "time" or n.startswith(("controller.xi_peak.", "controller.funnel.")) for n in names)
    assert ok.roles.plant == "plant" and ok.roles.controller == "controller"
    base = scenarios.load("paper", fmu_dir=fmu_dir)
    bad = execute(Case("yaw", system=base, overrides={**short, **run_overrides(base, {"initial.yaw": -90.0})}))
    assert bad.outcome is Outcome.INIT_FAILURE and bad.steps == 0 and "Assumption 1b" in bad.message
    inv = execute(Case("step", system=base, overrides={"system.step": 0.0007}))
    assert inv.outcome is Outcome.INVALID and inv.steps == 0 and not inv.reached_stop
