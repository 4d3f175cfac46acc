"""``cosim.engine.check`` (``python -m cosim check``): the FMI 2.0
co-simulation checklist on anyone's FMU.

- Oracles: the toy FMUs of ``tests/toyfmus/broken/``, each broken in exactly
  one documented way, must fail exactly the check that names the break, and
  the compliant toy none; our four FMUs, with their cross-check inputs and
  references (``tests/reference/``), must pass.
- The static rules are also tested on hand-made model descriptions, and the
  CLI on its exit statuses (0 pass, 1 a check failed, 2 unreadable).

Short experiments (0.5 s at 10 ms) and 10 measured lifecycles keep it near a
minute on two busy cores.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from cosim.engine.check import FAIL, NA, PASS, REGISTRY, SKIPPED, Options, check_fmus, select
from cosim.engine.check.static import legality_problems, structure_problems

HERE = Path(__file__).resolve().parent
BROKEN = HERE / "toyfmus" / "broken"
REFERENCE = HERE / "reference"
OPTS = dict(stop_time=0.5, step=0.01, lifecycles=10, warmup=3, jobs=2)

#: toy -> the one check that must fail (the break each file's docstring names)
EXPECTED = {
    "CheckToyGood": set(),
    "BrokenDependency": {"structure.feedthrough"},
    "BrokenStateRestore": {"state.get_set"},
    "BrokenReset": {"reset.rerun"},
    "BrokenEarlyStep": {"sequence.dostep_before_init"},
    "BrokenCrash": {"robust.nonfinite_inputs"},
    "BrokenNanOutput": {"run.start_values"},
    "BrokenLeak": {"memory.lifecycles"},
    "BrokenIgnoresStep": {"steps.variable"},
    "BrokenStopTime": {"run.stop_time"},
}


@pytest.fixture(scope="session")
def broken_fmus(tmp_path_factory) -> dict[str, Path]:
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("broken")
    out = {}
    for name in EXPECTED:
        opts = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": name != "BrokenStateRestore"}
        out[name] = Path(FmuBuilder.build_FMU(BROKEN / f"{name}.py", dest=dest,
                                              project_files=[BROKEN / "checktoy.py"], **opts))
    return out


@pytest.fixture(scope="module")
def broken_report(broken_fmus):
    names = list(EXPECTED)
    report = check_fmus([broken_fmus[n] for n in names], Options(**OPTS))
    return {n: f for n, f in zip(names, report.fmus)}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_each_broken_toy_fails_exactly_the_check_that_names_its_break(broken_report, name):
    f = broken_report[name]
    assert f.readable, f.error
    failed = {c.id: o.evidence for c, o in f.results if o.status == FAIL}
    assert set(failed) == EXPECTED[name], failed
    assert len(f.results) == len(REGISTRY)


def test_a_crash_is_a_failed_check_with_its_signal_and_call(broken_report):
    o = dict((c.id, o) for c, o in broken_report["BrokenCrash"].results)["robust.nonfinite_inputs"]
    assert "6 of 6 cases crashed the process" in o.evidence
    assert "SIGSEGV" in o.evidence and "fmi2DoStep" in o.evidence
    assert len(o.details["cases"]) == 6 and all("crash" in c for c in o.details["cases"])


def test_the_evidence_names_what_was_seen(broken_report):
    ev = {n: {c.id: o.evidence for c, o in f.results} for n, f in broken_report.items()}
    assert "z moved when w was set" in ev["BrokenDependency"]["structure.feedthrough"]
    assert "output x = nan at t = 0.1 s" in ev["BrokenNanOutput"]["run.start_values"]
    assert "was accepted with fmi2OK" in ev["BrokenEarlyStep"]["sequence.dostep_before_init"]
    assert "above the bound" in ev["BrokenLeak"]["memory.lifecycles"]
    good = {c.id: o for c, o in broken_report["CheckToyGood"].results}
    assert good["state.serialize"].status == PASS and good["crosscheck.reference"].status == SKIPPED
    assert broken_report["BrokenStateRestore"].status_of("state.serialize") == NA   # not claimed


# --------------------------------------------------------------------------- our four FMUs

def _our_options(model: str) -> Options:
    d = REFERENCE / model
    inp = d / f"{model}_in.csv"
    return Options(**OPTS, inputs=str(inp) if inp.exists() else None, ref=str(d / f"{model}_ref.csv"))


@pytest.fixture(scope="module")
def our_reports(fmu_dir):
    return {m: check_fmus([fmu_dir / f"{m}.fmu"], _our_options(m)).fmus[0]
            for m in ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory")}


@pytest.mark.parametrize("model", ["AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory"])
def test_our_fmus_pass_the_checklist(our_reports, model):
    f = our_reports[model]
    failed = {c.id: o.evidence for c, o in f.results if o.status == FAIL}
    assert failed == {}
    status = {c.id: o.status for c, o in f.results}
    assert status["crosscheck.reference"] == PASS                  # the cross-check ran
    assert status["state.serialize"] == PASS and status["steps.variable"] == PASS
    assert {s for s in status.values()} <= {PASS, NA}


# --------------------------------------------------------------------------- static rules, registry, CLI

def _md(variables: str, structure: str = "") -> ET.Element:
    return ET.fromstring(f"<fmiModelDescription><ModelVariables>{variables}</ModelVariables>"
                         f"<ModelStructure>{structure}</ModelStructure></fmiModelDescription>")


def test_the_table_of_causality_variability_and_initial():
    ok = '<ScalarVariable name="u" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>'
    assert legality_problems(_md(ok)) == []
    bad = ('<ScalarVariable name="u" causality="input" variability="fixed"><Real start="0"/></ScalarVariable>'
           '<ScalarVariable name="p" causality="parameter" variability="fixed"><Real/></ScalarVariable>'
           '<ScalarVariable name="n" causality="output" variability="continuous"><Integer/></ScalarVariable>')
    problems = legality_problems(_md(bad))
    assert any("u: input/fixed is not an allowed combination" in p for p in problems)
    assert any("p: parameter/fixed with initial=exact needs a start value" in p for p in problems)
    assert any("n: only Real variables can be continuous" in p for p in problems)


def test_the_model_structure_rules():
    v = ('<ScalarVariable name="k" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>'
         '<ScalarVariable name="u" causality="input"><Real start="0"/></ScalarVariable>'
         '<ScalarVariable name="y" causality="output"><Real/></ScalarVariable>')
    good = '<Outputs><Unknown index="3" dependencies="2"/></Outputs><InitialUnknowns><Unknown index="3"/></InitialUnknowns>'
    assert structure_problems(_md(v, good)) == []
    on_parameter = '<Outputs><Unknown index="3" dependencies="1"/></Outputs><InitialUnknowns><Unknown index="3"/></InitialUnknowns>'
    assert any("depends on k (parameter)" in p for p in structure_problems(_md(v, on_parameter)))
    missing = '<Outputs/><InitialUnknowns/>'
    p = structure_problems(_md(v, missing))
    assert any("output y is missing from ModelStructure/Outputs" in x for x in p)
    assert any("y (initial=calculated) is missing from InitialUnknowns" in x for x in p)


def test_the_registry_has_stable_sorted_ids_and_a_clause_each():
    checks = select()
    ids = [c.id for c in checks]
    assert ids == sorted(ids) and len(ids) == len(set(ids)) >= 25
    assert all(c.clause.startswith(("FMI 2.0.4 §", "FMI Cross-Check")) for c in checks)
    assert [c.id for c in select(["state"])] == ["state.get_set", "state.serialize"]
    with pytest.raises(ValueError, match="unknown check"):
        select(["no.such.check"])


def test_the_cli_writes_both_reports_and_returns_its_exit_status(broken_fmus, tmp_path):
    from cosim.cli import main

    out = tmp_path / "out"
    assert main(["check", str(broken_fmus["CheckToyGood"]), "--only", "static,run", "--stop-time", "0.2",
                 "--step", "0.01", "--out", str(out)]) == 0
    j = json.loads((out / "report.json").read_text())
    assert [c["id"] for c in j["fmus"][0]["checks"]] == ["run.start_values", "run.stop_time", "static.structure",
                                                         "static.units", "static.validate", "static.variables"]
    md = (out / "report.md").read_text()
    assert md.count("| `") == 6 and "FMI 2.0.4 §2.1.6" in md
    assert main(["check", str(broken_fmus["BrokenStopTime"]), "--only", "run.stop_time", "--stop-time", "0.2",
                 "--step", "0.01", "--out", str(out)]) == 1
    not_fmu = tmp_path / "x.fmu"
    not_fmu.write_text("not a zip")
    assert main(["check", str(not_fmu), "--out", str(out)]) == 2
    assert "not a zip archive" in json.loads((out / "report.json").read_text())["fmus"][0]["error"]
    assert main(["check", str(broken_fmus["CheckToyGood"]), "--only", "nothing"]) == 2
