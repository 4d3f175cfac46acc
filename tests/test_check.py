"""``cosim.engine.check`` (``python -m cosim check``): the FMI
co-simulation checklist on anyone's FMU.

- Oracles: the toy FMUs of ``tests/toyfmus/broken/``, each broken in exactly
  one documented way, must fail exactly the check that names the break (a
  ``fail`` where the check is required, a ``warn`` where it is advisory, so
  ``--strict`` fails it), and the compliant toys none; a compliant toy that
  integrates with an internal fixed step (h = inf never returns) only warns,
  within the probe timeout.
- The project's FMUs: this file is also where the pytest suite runs the
  checklist on all seven of them (one checklist, not two): one test per FMU
  asserts that every check passes or does not apply, with their cross-check inputs
  and references (``tests/reference/``) and, where start values would leave
  hidden state unseen, parameters set with ``--set`` (:data:`CHECK_PARAMETERS`).
  What the checklist cannot know about our FMUs (units, exact messages,
  out-of-range parameters, paths, oracles) stays in ``tests/compliance/``.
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

from cosim.engine.check import (ADVISORY, FAIL, NA, PASS, REGISTRY, REQUIRED, SKIPPED, WARN, Options, OptionsError,
                                check_fmus, select)
from cosim.engine.check.static import (legality_problems, legality_problems3, structure_problems, structure_problems3,
                                       unit_problems3)

HERE = Path(__file__).resolve().parent
BROKEN = HERE / "toyfmus" / "broken"
REFERENCE = HERE / "reference"
#: probe_timeout: the pythonfmu FMUs of these runs never hang on a probe, so the timeout only has to outlast a
#: slow fmi2Instantiate (an embedded interpreter importing the slave) on a loaded machine; the hang itself is
#: tested with its own short timeout (CheckToyFixedStep, the C corpus)
OPTS = dict(stop_time=0.5, step=0.01, lifecycles=10, warmup=3, jobs=2, probe_timeout=60.0)

#: toy -> the checks that must not pass (the break each file's docstring names): fail if required, warn if
#: advisory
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
    "BrokenFixedAdvance": {"steps.variable", "steps.convergence"},
    "BrokenStopTime": {"run.stop_time"},
    "BrokenLogOnly": {"sequence.set_output", "sequence.set_fixed_parameter"},
    "BrokenSharedState": {"instances.two", "state.serialize", "reset.rerun"},
}
#: compliant toys beyond the control: built with these options, they may warn on these advisory checks only
COMPLIANT = {"CheckToyFixedStep": ({"canHandleVariableCommunicationStepSize": False},
                                   {"sequence.dostep_h_zero", "sequence.dostep_h_negative",
                                    "sequence.dostep_h_nonfinite", "sequence.dostep_h_huge", "run.stop_time"}),
             "CheckToyRelay": ({}, {"steps.convergence"})}


@pytest.fixture(scope="session")
def broken_fmus(tmp_path_factory) -> dict[str, Path]:
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("broken")
    out = {}
    for name in [*EXPECTED, *COMPLIANT]:
        opts = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": name != "BrokenStateRestore",
                **COMPLIANT.get(name, ({}, ()))[0]}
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
    bad = {c.id: (o.status, o.evidence) for c, o in f.results if o.status in (FAIL, WARN)}
    assert set(bad) == EXPECTED[name], bad
    for c, o in f.results:
        if c.id in bad:   # a required check fails, an advisory one only warns
            assert o.status == (FAIL if c.klass == REQUIRED else WARN), (c.id, o.status)
    assert len(f.results) == len(REGISTRY)


def test_advisory_breaks_exit_0_and_fail_only_with_strict(broken_fmus):
    """BrokenStopTime breaks an advisory check only: exit 0, and 1 with --strict; BrokenReset a required one."""
    only = ["run.stop_time", "reset.rerun"]
    lax = check_fmus([broken_fmus["BrokenStopTime"]], Options(**OPTS), only)
    assert lax.fmus[0].status_of("run.stop_time") == WARN and lax.exit_status == 0
    strict = check_fmus([broken_fmus["BrokenStopTime"]], Options(**OPTS, strict=True), only)
    assert strict.exit_status == 1 and strict.fmus[0].failed() == ["run.stop_time"]
    assert check_fmus([broken_fmus["BrokenReset"]], Options(**OPTS), only).exit_status == 1


@pytest.fixture(scope="module")
def fixed_step_report(broken_fmus):
    return check_fmus([broken_fmus["CheckToyFixedStep"]], Options(**{**OPTS, "probe_timeout": 2.0}))


def test_a_compliant_fixed_step_fmu_only_warns_and_a_hang_costs_the_probe_timeout(fixed_step_report):
    f = fixed_step_report.fmus[0]
    assert fixed_step_report.exit_status == 0, f.failed()
    warned = set(f.warned())
    assert warned <= COMPLIANT["CheckToyFixedStep"][1], warned
    o = dict((c.id, o) for c, o in f.results)
    for c in ("sequence.dostep_h_nonfinite", "sequence.dostep_h_huge"):
        assert o[c].status == WARN and "did not return within 2 s (--probe-timeout" in o[c].evidence, o[c].evidence
        assert "fmi2DoStep" in o[c].call
    assert o["steps.variable"].status == NA            # canHandleVariableCommunicationStepSize = false
    assert o["run.start_values"].status == PASS


def test_a_switched_law_warns_on_convergence_and_passes_the_required_step_check(broken_fmus):
    """A relay chatters at its switching level: its output at the stop time does not settle as the step halves.
    That is the model's property, not non-compliance (the standard says nothing of accuracy): an advisory warn,
    exit 0; BrokenFixedAdvance, whose outputs depend on the number of calls, fails the required check."""
    only = ["steps.variable", "steps.convergence"]
    relay = check_fmus([broken_fmus["CheckToyRelay"]], Options(**OPTS), only)
    o = dict((c.id, o) for c, o in relay.fmus[0].results)
    assert relay.exit_status == 0 and o["steps.variable"].status == PASS, o["steps.variable"].evidence
    assert o["steps.convergence"].status == WARN and "does not converge" in o["steps.convergence"].evidence
    fixed = check_fmus([broken_fmus["BrokenFixedAdvance"]], Options(**OPTS), only)
    o = dict((c.id, o) for c, o in fixed.fmus[0].results)
    assert fixed.exit_status == 1 and o["steps.variable"].status == FAIL
    assert "depends on the number of calls" in o["steps.variable"].evidence, o["steps.variable"].evidence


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


# --------------------------------------------------------------------------- our seven FMUs: the checklist

#: the project's FMUs (cosim.build.MODELS), each checked alone
OURS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
        "LosPidController")
#: ``--set`` parameters of the checklist runs where start values would leave hidden state unseen (our choice)
CHECK_PARAMETERS = {
    # the Gauss-Markov drift on, so that the RNG state matters (state.*, instances.two, reset.rerun)
    "OceanDisturbance": {"gm_speed_sigma": 0.1, "gm_dir_sigma": 0.1, "gm_tau": 5.0},
    # a faster surge funnel: on its cross-check inputs the controller leaves it at t = 0.27 s, after the
    # checker saves the state (t = 0.16 s), so the funnel-exit counter and flag must come back with it
    "PpcController": {"l_u": 4.0},
    # under way, as in remus100-fins (u0 = 1.5 m/s, 1195 rpm): the fins act only with speed through the water
    "Remus100Plant": {"u0": 1.5, "n0": 1195.0},
}
#: checks run with start values only, also for the models above: the cross-check is defined by the
#: _in.csv and _ref.opt alone; with the drift on, the disturbance's sample path depends on the partition
#: by design (one draw per step, exact in distribution, not pathwise)
START_VALUES_ONLY = {"crosscheck.reference"}
START_VALUES_ONLY_FOR = {"OceanDisturbance": {"steps.variable", "steps.convergence"}}
#: the models whose outputs follow their inputs within a step (FEEDTHROUGH in the slave)
FEEDTHROUGH = {"PpcController", "WrenchAllocator", "LosPidController"}


def _plan(model: str) -> list[tuple[Options, list[str] | None]]:
    """``(options, check ids)`` of the checker runs that together cover every check once."""
    d = REFERENCE / model
    inp = d / f"{model}_in.csv"
    base = dict(OPTS, inputs=str(inp) if inp.exists() else None, ref=str(d / f"{model}_ref.csv"))
    params = CHECK_PARAMETERS.get(model)
    if not params:
        return [(Options(**base), None)]
    plain = sorted(START_VALUES_ONLY | START_VALUES_ONLY_FOR.get(model, set()))
    return [(Options(**base, parameters=params), [c for c in sorted(REGISTRY) if c not in plain]),
            (Options(**base), plain)]


@pytest.fixture(scope="session")
def checklist(fmu_dir) -> dict:
    """model -> check id -> Outcome, for every check of the registry."""
    out = {}
    for m in OURS:
        outcomes = {}
        for opts, only in _plan(m):
            f = check_fmus([fmu_dir / f"{m}.fmu"], opts, only).fmus[0]
            assert f.readable, f.error
            outcomes.update({c.id: o for c, o in f.results})
        out[m] = outcomes
    return out


@pytest.mark.parametrize("model", OURS)
def test_our_fmus_pass_the_checklist(checklist, model):
    """Every required check, and every advisory one too: our FMUs' stronger guarantees (they refuse every
    call out of order, every non-finite step and input) stay visible as advisory passes.  One test per FMU
    over the session's one checklist run, naming every check that does not pass."""
    bad = [f"{c} ({REGISTRY[c].klass}): {o.status}: {o.evidence} [{o.call}]"
           for c, o in sorted(checklist[model].items()) if o.status not in (PASS, NA)]
    assert set(checklist[model]) == set(REGISTRY)
    assert not bad, "\n".join(bad)


def test_the_checklist_ran_what_our_fmus_claim(checklist, fmu_models):
    """Project expectations on the checker's own data: every claimed capability
    was exercised (not n/a), the cross-check ran, hidden state was visible to
    the state checks, and feedthrough is where the slaves declare it."""
    assert set(OURS) == set(fmu_models)
    for m, outcomes in checklist.items():
        assert len(outcomes) == len(REGISTRY)
        for c in ("crosscheck.reference", "state.get_set", "state.serialize", "steps.variable", "instances.two",
                  "reset.rerun", "memory.lifecycles", "run.stop_time"):
            assert outcomes[c].status == PASS, (m, c, outcomes[c].evidence)
        for c in ("state.get_set", "state.serialize", "instances.two", "reset.rerun"):
            assert "cannot see hidden state" not in outcomes[c].note, (m, c)
        has_inputs = bool(fmu_models[m].inputs)
        assert (outcomes["robust.nonfinite_inputs"].status == PASS) == has_inputs
        if has_inputs:
            # the template's policy, the same for every FMU: each non-finite input is accepted by the
            # setter and the step is discarded (never fmi2OK with NaN outputs, never fatal)
            cases = outcomes["robust.nonfinite_inputs"].details["cases"]
            assert len(cases) == 3 * len(fmu_models[m].inputs)
            assert {(c["set"], c["step"]) for c in cases} == {(0, 2)}, (m, cases[:3])
            assert all(f"input {c['input']} = " in c["log"][0] and "is not finite" in c["log"][0] for c in cases)
            moved = outcomes["structure.feedthrough"].details["moved"]
            assert set(moved) == set(fmu_models[m].inputs)
            assert any(moved.values()) == (m in FEEDTHROUGH), (m, moved)
    # a call out of order that pythonfmu cannot refuse by status is refused in the log, stickily
    seq = checklist["PpcController"]["sequence.set_output"]
    assert "refused by the fmi2Error message logged during the call" in seq.evidence
    assert "cannot set [" in seq.evidence and "fmi2Discard" in seq.evidence


def test_the_checker_sets_parameters_and_refuses_unknown_ones(fmu_dir, tmp_path):
    """``--set``: a parameter reaches the FMU (the reference moves with its radius), a name that is no
    parameter, or a value not of its type, is an options error (exit 2 from the CLI)."""
    from cosim.cli import main

    fmu = fmu_dir / "ReferenceTrajectory.fmu"
    ref = REFERENCE / "ReferenceTrajectory" / "ReferenceTrajectory_ref.csv"
    only = ["crosscheck.reference"]
    assert check_fmus([fmu], Options(ref=str(ref)), only).fmus[0].status_of(only[0]) == PASS
    moved = check_fmus([fmu], Options(ref=str(ref), parameters={"radius": 49.0}), only).fmus[0]
    assert moved.status_of(only[0]) == WARN             # the cross-check rules are not the standard: advisory
    assert "ref.x" in dict((c.id, o) for c, o in moved.results)[only[0]].evidence
    with pytest.raises(OptionsError, match="'pose.x' is not a parameter of"):
        check_fmus([fmu_dir / "PpcController.fmu"], Options(parameters={"pose.x": 1.0}), ["static.units"])
    with pytest.raises(OptionsError, match=r"radius = 'wide': not a Real value"):
        check_fmus([fmu], Options(parameters=[("radius", "wide")]), ["static.units"])
    assert main(["check", str(fmu), "--only", "run.start_values", "--stop-time", "0.1", "--step", "0.01",
                 "--set", "radius=30", "--out", str(tmp_path)]) == 0
    assert json.loads((tmp_path / "report.json").read_text())["options"]["parameters"] == [["radius", "30"]]
    assert main(["check", str(fmu), "--set", "radius", "--out", str(tmp_path)]) == 2
    assert main(["check", str(fmu), "--set", "no_such=1", "--out", str(tmp_path)]) == 2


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


def _md3(variables: str, structure: str = "", units: str = "") -> ET.Element:
    return ET.fromstring(f'<fmiModelDescription fmiVersion="3.0"><UnitDefinitions>{units}</UnitDefinitions>'
                         f"<ModelVariables>{variables}</ModelVariables>"
                         f"<ModelStructure>{structure}</ModelStructure></fmiModelDescription>")


def test_the_fmi3_rules_are_checked_not_passed_vacuously():
    v = ('<Float64 name="k" valueReference="1" causality="parameter" variability="fixed" start="1"/>'
         '<Int32 name="u" valueReference="2" causality="input" start="0"/>'
         '<Float64 name="y" valueReference="3" causality="output" unit="m"><Dimension start="2"/></Float64>')
    good = '<Output valueReference="3" dependencies="2"/><InitialUnknown valueReference="3" dependencies="2 1"/>'
    assert legality_problems3(_md3(v)) == [] and structure_problems3(_md3(v, good)) == []
    assert unit_problems3(_md3(v, units='<Unit name="m"/>'))[0] == []
    assert any("unit 'm' is not defined" in p for p in unit_problems3(_md3(v))[0])
    bad = v.replace('causality="input" start="0"', 'causality="input" variability="continuous"')
    problems = legality_problems3(_md3(bad))
    assert any("u: only Float32/Float64 variables can be continuous" in p for p in problems)
    assert any("u: input/continuous with initial=None needs a start value" in p or "needs a start value" in p
               for p in problems)
    p = structure_problems3(_md3(v, '<Output valueReference="3" dependencies="1"/>'))
    assert any("depends on k (parameter)" in x for x in p)
    assert any("y (initial=calculated) is missing from <InitialUnknown>" in x for x in p)
    assert any("output y is missing" in x for x in structure_problems3(_md3(v, "")))


def test_docs_check_md_holds_the_checklist_table_of_the_code():
    from cosim.engine.check.report import checklist_markdown

    docs = (HERE.parent / "docs" / "check.md").read_text(encoding="utf-8")
    assert checklist_markdown() in docs, "regenerate the table: python -c 'from cosim.engine.check.report " \
                                         "import checklist_markdown; print(checklist_markdown())'"


def test_the_registry_has_stable_sorted_ids_and_a_clause_each():
    checks = select()
    ids = [c.id for c in checks]
    assert ids == sorted(ids) and len(ids) == len(set(ids)) >= 25
    assert all(c.clause.startswith(("FMI 2.0.4 §", "FMI Cross-Check")) for c in checks)
    assert all(c.klass in (REQUIRED, ADVISORY) and c.quote for c in checks)
    assert all(c.quote3 or c.na3 for c in checks), [c.id for c in checks if not (c.quote3 or c.na3)]
    assert all(c.warn for c in checks if c.klass == ADVISORY)
    # the reclassification of issue 19: what the standard leaves to the importer is advisory
    for c in ("sequence.set_output", "sequence.set_fixed_parameter", "sequence.dostep_h_nonfinite", "run.stop_time",
              "sequence.dostep_before_init", "sequence.enter_init_twice", "robust.nonfinite_inputs"):
        assert REGISTRY[c].klass == ADVISORY, c
    for c in ("run.start_values", "reset.rerun", "state.get_set", "static.structure", "structure.feedthrough"):
        assert REGISTRY[c].klass == REQUIRED, c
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
    stop = [str(broken_fmus["BrokenStopTime"]), "--only", "run.stop_time", "--stop-time", "0.2", "--step", "0.01",
            "--out", str(out)]
    assert main(["check", *stop]) == 0                        # an advisory warn
    assert main(["check", *stop, "--strict"]) == 1
    assert main(["check", str(broken_fmus["BrokenReset"]), "--only", "reset.rerun", "--stop-time", "0.2",
                 "--step", "0.01", "--out", str(out)]) == 1
    not_fmu = tmp_path / "x.fmu"
    not_fmu.write_text("not a zip")
    assert main(["check", str(not_fmu), "--out", str(out)]) == 2
    assert "not a zip archive" in json.loads((out / "report.json").read_text())["fmus"][0]["error"]
    fresh = tmp_path / "untouched"
    assert main(["check", str(broken_fmus["CheckToyGood"]), "--only", "nothing", "--out", str(fresh)]) == 2
    assert not fresh.exists()  # a usage error leaves no folder (nor a lock) behind


@pytest.mark.parametrize("args", [["--timeout", "0"], ["--timeout", "-1"], ["--timeout", "nan"],
                                  ["--probe-timeout", "0"], ["--lifecycles", "-1"], ["--lifecycles", "0"],
                                  ["--jobs", "0"]])
def test_the_cli_refuses_options_that_measure_nothing(broken_fmus, tmp_path, capsys, args):
    from cosim.cli import main

    assert main(["check", str(broken_fmus["CheckToyGood"]), "--only", "run", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and args[0].lstrip("-").split("-")[0] in err[0], err


def test_out_that_is_a_file_is_refused(broken_fmus, tmp_path, capsys):
    from cosim.cli import main

    f = tmp_path / "report"
    f.write_text("mine")
    assert main(["check", str(broken_fmus["CheckToyGood"]), "--only", "static", "--out", str(f)]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err and f.read_text() == "mine"


def test_inputs_with_nan_are_refused_naming_the_file_and_row(broken_fmus, tmp_path, capsys):
    from cosim.cli import main

    csv = tmp_path / "in.csv"
    csv.write_text("time,u,w\n0,1,0\n0.1,nan,0\n0.2,1,0\n")
    assert main(["check", str(broken_fmus["CheckToyGood"]), "--only", "run", "--inputs", str(csv),
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(csv) in err and "row 3" in err and "u = nan" in err


def test_crosscheck_files_beside_the_fmu_are_used_without_flags(broken_fmus, tmp_path):
    """The FMI cross-check layout: <Model>.fmu with <Model>_ref.csv, _in.csv and _ref.opt beside it."""
    import shutil

    fmu = tmp_path / "CheckToyGood.fmu"
    shutil.copy(broken_fmus["CheckToyGood"], fmu)
    (tmp_path / "CheckToyGood_in.csv").write_text("time,u,w\n0,2,0\n1,2,0\n")
    # x' = u = 2 by explicit Euler: x(t) = 2 t exactly on the grid; z = k u + w = 4
    rows = "\n".join(f"{k / 10:.1f},{2 * k / 10:.1f},4" for k in range(11))
    (tmp_path / "CheckToyGood_ref.csv").write_text("time,x,z\n" + rows + "\n")
    (tmp_path / "CheckToyGood_ref.opt").write_text("StartTime,0\nStopTime,1\nStepSize,0.1\nRelTol,1e-6\n")
    rep = check_fmus([fmu], Options(**OPTS), ["crosscheck.reference", "run.start_values"])
    f = rep.fmus[0]
    assert f.files["ref"].endswith("CheckToyGood_ref.csv") and f.files["inputs"].endswith("CheckToyGood_in.csv")
    o = dict((c.id, o) for c, o in f.results)
    assert o["crosscheck.reference"].status == PASS, o["crosscheck.reference"].evidence
    assert "settings from CheckToyGood_ref.opt" in o["crosscheck.reference"].evidence
    (tmp_path / "CheckToyGood_ref.csv").write_text("time,x,z\n" + rows.replace(",4", ",5") + "\n")
    o = dict((c.id, o) for c, o in check_fmus([fmu], Options(**OPTS), ["crosscheck.reference"]).fmus[0].results)
    assert o["crosscheck.reference"].status == WARN and "z:" in o["crosscheck.reference"].evidence


def test_report_json_gives_each_check_its_class_clause_and_time(broken_fmus, tmp_path):
    from cosim.engine.check import write_reports

    rep = check_fmus([broken_fmus["CheckToyGood"]], Options(**OPTS), ["run.start_values", "sequence.set_output"])
    pj, pm = write_reports(rep, tmp_path)
    checks = json.loads(pj.read_text())["fmus"][0]["checks"]
    assert {c["id"]: c["class"] for c in checks} == {"run.start_values": REQUIRED, "sequence.set_output": ADVISORY}
    assert all(c["quote"] and c["seconds"] > 0 for c in checks)
    md = pm.read_text()
    assert md.index("### Required") < md.index("`run.start_values`") < md.index("### Advisory") \
        < md.index("`sequence.set_output`")
    assert "“fmi2OK – all well" in md


# --------------------------------------------------------------------------- a corpus that is not ours

#: the C FMUs of tests/cfmus written from the standard's text to behave as a compliant FMU may (they accept what
#: the importer must not do, integrate with an internal fixed step, end the simulation themselves, refuse steps
#: past stopTime or do not, declare canHandleVariableCommunicationStepSize false), in FMI 2.0 and 3.0
COMPLIANT_CORPUS = ("Gain2", "Gain3", "Integrator2", "Integrator3", "SelfStop2", "SelfStop3", "StopStrict2",
                    "StopStrict3", "StopLax2", "StopLax3", "Types3", "Events3", "Structural3", "Intermediate3", "EarlyReturn3")
#: corpus FMUs broken on purpose in an FMI 3.0 mode -> (the check that must catch it, its compliant twin)
BROKEN_CORPUS = {"EventLate3": ("event.next_time", "Events3"), "Unstructured3": ("config.structural", "Structural3"),
                 "BadUpdate3": ("intermediate.update", "Intermediate3")}
#: the FMI 3.0 mode checks and the compliant corpus FMU that declares each mode
MODE_CHECKS = {"event.mode": "Events3", "event.next_time": "Events3", "config.structural": "Structural3",
               "intermediate.update": "Intermediate3"}
#: corpus FMUs that misbehave in fmi2DoStep from t = 0.5 s: the legal run must fail, naming what happened
MISBEHAVING = {"Segv2": "SIGSEGV", "Abort2": "SIGABRT", "ExitStep2": "exited with status 3",
               "Spin2": "did not return within 5 s (--timeout"}


@pytest.fixture(scope="module")
def corpus_outcomes(cfmu_fmus) -> dict[str, dict]:
    """FMU -> check id -> Outcome: the whole checklist once on the compliant and the broken C corpus, in one
    ``check_fmus`` call (one pair of fork servers for all), shared by every test of the corpus below."""
    names = [*COMPLIANT_CORPUS, *BROKEN_CORPUS]
    report = check_fmus([cfmu_fmus[n] for n in names], Options(lifecycles=10, warmup=3, jobs=2))
    out = {}
    for n, f in zip(names, report.fmus):
        assert f.readable, (n, f.error)
        assert len(f.results) == len(REGISTRY)
        out[n] = {c.id: o for c, o in f.results}
    return out


def test_the_checker_fails_none_of_the_compliant_corpus(corpus_outcomes):
    for name in COMPLIANT_CORPUS:
        fails = {c: o.evidence for c, o in corpus_outcomes[name].items() if o.status == FAIL}
        assert not fails, (name, fails)


@pytest.mark.parametrize("name", sorted(BROKEN_CORPUS))
def test_each_broken_corpus_fmu_fails_exactly_its_fmi3_mode_check(corpus_outcomes, name):
    """Beyond what its compliant twin may do (advisory warns), exactly the check of its defect does not pass:
    a fail where the check is required, a warn where it is advisory."""
    check_id, twin = BROKEN_CORPUS[name]
    o, ok = corpus_outcomes[name], corpus_outcomes[twin]
    assert o[check_id].status == (FAIL if REGISTRY[check_id].klass == REQUIRED else WARN), o[check_id].evidence
    assert ok[check_id].status == PASS, ok[check_id].evidence
    extra = {c for c, x in o.items() if x.status in (FAIL, WARN) and ok[c].status not in (FAIL, WARN)}
    assert extra == {check_id}, {c: o[c].evidence for c in extra}


def test_the_fmi3_modes_are_exercised_where_declared_and_na_with_a_reason_elsewhere(corpus_outcomes):
    for check_id, owner in MODE_CHECKS.items():
        assert corpus_outcomes[owner][check_id].status == PASS, (check_id, corpus_outcomes[owner][check_id].evidence)
        for name in COMPLIANT_CORPUS:
            if name != owner:
                o = corpus_outcomes[name][check_id]
                assert o.status == NA and o.evidence, (name, check_id, o.status)
                assert ("FMI 2.0" in o.evidence) == name.endswith("2"), (name, check_id, o.evidence)
    ev = corpus_outcomes["Events3"]
    assert ev["event.mode"].details["events"] == pytest.approx([0.0, 0.3, 0.5, 0.8, 1.0])  # samples at k * 0.25 s
    assert "each of the 4 declared nextEventTimes" in ev["event.next_time"].evidence
    late = corpus_outcomes["EventLate3"]["event.next_time"].evidence
    assert "nextEventTime = 0.25 s" in late and "[0.2, 0.3]" in late, late
    st = corpus_outcomes["Structural3"]["config.structural"]
    assert st.details == {"parameter": "n", "value": 5, "sizes": {"y": 5}}
    un = corpus_outcomes["Unstructured3"]["config.structural"].evidence
    assert "nValues=5" in un and "the array kept its old size" in un, un
    assert "40 intermediate updates during 10 steps" in corpus_outcomes["Intermediate3"]["intermediate.update"].evidence
    bad = corpus_outcomes["BadUpdate3"]["intermediate.update"].evidence
    assert "intermediateUpdateTime = 0.125 during fmi3DoStep(0, 0.1), outside [0, 0.1]" in bad, bad


def test_no_exception_of_the_importers_intermediate_update_leaves_the_callback(cfmu_fmus):
    """The host layer's callback catches what the importer's Python callable raises (it would unwind through the
    FMU's C frames), keeps it, and the FMU steps on; every update is recorded with its step."""
    from cosim.engine.fmi import LogSink, load

    def importer(u):
        raise RuntimeError(f"importer bug at {u.time}")

    inst = load(cfmu_fmus["Intermediate3"]).instantiate("i", LogSink(), on_update=importer)
    inst.setup(0.0)
    assert (inst.enter_initialization(), inst.exit_initialization()) == (0, 0)
    assert inst.do_step(0.0, 0.1).status == 0 and inst.do_step(0.1, 0.05).status == 0
    assert [u.time for u in inst.updates] == pytest.approx([0.025, 0.05, 0.075, 0.1, 0.125, 0.15])
    assert all(u.in_step and u.step_finished for u in inst.updates)
    assert inst.updates[-1].step == (0.1, 0.05)
    assert inst.update_errors == [f"RuntimeError: importer bug at {u.time}" for u in inst.updates]
    assert inst.terminate() == 0
    inst.free()


def test_the_corpus_behaviours_the_standard_allows_are_advisory_warns(corpus_outcomes):
    o = corpus_outcomes
    for v in ("2", "3"):
        # the importer's errors accepted: warns, not fails
        for c in ("sequence.set_output", "sequence.set_fixed_parameter", "run.stop_time"):
            assert o[f"Gain{v}"][c].status == WARN, (v, c, o[f"Gain{v}"][c].evidence)
        # an internal fixed step: h = inf never returns, and costs the probe timeout only
        for c in ("sequence.dostep_h_nonfinite", "sequence.dostep_h_huge"):
            ev = o[f"Integrator{v}"][c]
            assert ev.status == WARN and "did not return within 5 s (--probe-timeout" in ev.evidence, ev.evidence
        assert o[f"Integrator{v}"]["steps.variable"].status == NA
        # the FMU ends the simulation itself at t = 0.55 s: the run passes up to there, longer runs are skipped
        run = o[f"SelfStop{v}"]["run.start_values"]
        assert run.status == PASS and run.details["ended_at"] == pytest.approx(0.55), run.evidence
        for c in ("steps.variable", "steps.convergence", "run.stop_time"):
            assert o[f"SelfStop{v}"][c].status == SKIPPED and "ended the simulation itself" in \
                o[f"SelfStop{v}"][c].evidence, (c, o[f"SelfStop{v}"][c].evidence)
        for c in ("reset.rerun", "state.get_set", "state.serialize", "instances.two", "memory.lifecycles"):
            assert o[f"SelfStop{v}"][c].status == PASS, (v, c, o[f"SelfStop{v}"][c].evidence)
        assert o[f"StopStrict{v}"]["run.stop_time"].status == PASS
        assert o[f"StopLax{v}"]["run.stop_time"].status == WARN
    # FMI 3.0: every numeric type, Boolean and a Float64 array go through the runs and the feedthrough probe
    types = o["Types3"]
    assert types["structure.feedthrough"].status == PASS
    moved = types["structure.feedthrough"].details["moved"]
    assert moved["u"] == ["y"] and moved["u64_in"] == ["u64_out"] and moved["b_in"] == ["b_out"]
    assert types["sequence.setup_after_init"].status == NA and "no fmi3SetupExperiment" in \
        types["sequence.setup_after_init"].evidence


@pytest.fixture(scope="module")
def misbehaving_outcomes(cfmu_fmus) -> dict:
    """FMU -> the outcome of ``run.start_values``, the misbehaving corpus in one ``check_fmus`` call."""
    names = sorted(MISBEHAVING)
    rep = check_fmus([cfmu_fmus[n] for n in names], Options(timeout=5.0), ["run.start_values"])
    assert rep.exit_status == 1
    return {n: f.results[0][1] for n, f in zip(names, rep.fmus)}


@pytest.mark.parametrize("name", sorted(MISBEHAVING))
def test_corpus_fmus_that_misbehave_in_a_legal_run_fail_it(misbehaving_outcomes, name):
    o = misbehaving_outcomes[name]
    assert o.status == FAIL
    assert MISBEHAVING[name] in o.evidence and "fmi2DoStep(0.5" in o.evidence, o.evidence


def test_fmi_1_and_model_exchange_only_get_one_clear_line(tmp_path, cfmu_fmus):
    import zipfile

    src = zipfile.ZipFile(cfmu_fmus["Gain2"])
    xml = src.read("modelDescription.xml").decode()
    for label, text, expected in (
            ("me", xml.replace("<CoSimulation", "<ModelExchange"), "ModelExchange only"),
            ("fmi1", xml.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'), "FMI 1.0 is not supported")):
        fmu = tmp_path / f"{label}.fmu"
        with zipfile.ZipFile(fmu, "w") as z:
            for item in src.namelist():
                z.writestr(item, text if item == "modelDescription.xml" else src.read(item))
        f = check_fmus([fmu], Options(), ["static.validate"]).fmus[0]
        assert not f.readable and expected in f.error and "\n" not in f.error, f.error


@pytest.fixture(scope="module")
def tiny3(tmp_path_factory) -> Path:
    """The host layer's tiny FMI 3.0 FMU (tests/fmihost), built as tests/test_fmihost.py builds it; its parameter
    ``mode`` selects a misbehaviour (1: ends the simulation at 0.5 s, 3: returns early without being allowed to)."""
    import re
    import subprocess
    import zipfile

    import fmpy

    src = HERE / "fmihost"
    out = tmp_path_factory.mktemp("tiny3")
    obj = out / "tiny3.o"
    subprocess.run(["cc", "-c", "-fPIC", "-O1", "-I", str(Path(fmpy.__file__).parent / "c-code"),
                    str(src / "tiny3.c"), "-o", str(obj)], check=True)
    defined = set(re.findall(r"\bT (fmi3\w+)", subprocess.run(["nm", "-g", "--defined-only", str(obj)],
                                                               capture_output=True, text=True, check=True).stdout))
    stubs = out / "stubs3.c"
    stubs.write_text("".join(f"void *{n}(void) {{ return 0; }}\n" if n.startswith("fmi3Instantiate") else
                             f"int {n}(void) {{ return 3; }}\n"
                             for n in sorted({n for n in dir(fmpy.fmi3.FMU3Slave) if n.startswith("fmi3")} - defined)))
    so = out / "Fmi3Tiny.so"
    subprocess.run(["cc", "-shared", "-fPIC", str(obj), str(stubs), "-o", str(so)], check=True)
    fmu = out / "Fmi3Tiny.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(src / "modelDescription.xml", "modelDescription.xml")
        z.write(so, f"binaries/{fmpy.platform_tuple}/Fmi3Tiny.so")
    return fmu


def test_fmi3_early_return_without_permission_fails_and_terminate_simulation_ends_the_run(tiny3):
    only = ["run.start_values", "steps.variable"]
    early = check_fmus([tiny3], Options(parameters={"mode": 3}), only)
    o = dict((c.id, o) for c, o in early.fmus[0].results)
    assert early.exit_status == 1 and o["run.start_values"].status == FAIL
    assert "earlyReturn = true" in o["run.start_values"].evidence and "fmi3DoStep" in o["run.start_values"].call
    assert o["steps.variable"].status == SKIPPED                       # the same defect fails one check
    stop = check_fmus([tiny3], Options(parameters={"mode": 1}), only)
    o = dict((c.id, o) for c, o in stop.fmus[0].results)
    assert stop.exit_status == 0 and o["run.start_values"].status == PASS
    assert o["run.start_values"].details["ended_at"] == pytest.approx(0.5)
    assert o["steps.variable"].status == SKIPPED and "terminateSimulation" in o["steps.variable"].evidence
