"""Robustness, each FMU, beyond the checklist: out-of-range parameters give
the documented messages (never NaN outputs, never a crash), and FMU paths
with spaces and non-ASCII characters.

Status policy (fmu_sources/auvppc_fmi/__init__.py): a bad parameter is found
at ``exitInitializationMode``, which logs the message as ``fmi2Error`` during
that call, returns ``fmi2OK`` (all pythonfmu 0.7.0 can return there without
crashing the host) and leaves the instance in the error state: the next
``doStep`` is ``fmi2Discard`` with the message, and terminate and free work.
These cases run in child processes (a crash would be a failed test, not a
dead pytest).  Non-finite inputs are ``robust.nonfinite_inputs`` of the
checklist (tests/test_check.py); the template's exact message for them is
tested in tests/test_fmus.py.

Paths: pythonfmu 0.7.0 turns the resource URI into a path by replacing only
``%20``; fmpy passes ``Path.as_uri()``, which percent-encodes non-ASCII
characters as UTF-8 bytes.  So in a folder like ``ünï`` the slave module
cannot be imported and fmi2Instantiate segfaults (SIGSEGV in its error
path).  That case is an expected failure (strict: it is reported the day it
is fixed); a host that passes the file URI unencoded works, and spaces work.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmi_harness import DISCARD, MODELS, OK, PAPER_INPUTS, grid, run_children, scenario_run

NAN, INF = float("nan"), float("inf")


# =========================================================================== parameters

#: model -> [(parameters, init inputs, fragment of the documented message)]
PARAMETERS = {
    "AuvPlant": [({"m_v": -1.0}, None, "m_v = -1.0 must be > 0 (a mass or inertia)"),
                 ({"Y_v": 1.0}, None, "Y_v = 1.0 must be < 0 (linear damping is dissipative)"),
                 ({"h_int": -0.001}, None, "h_int = -0.001 s must be > 0"),
                 ({"R0_11": NAN}, None, "R0_11 = nan must be finite"),
                 ({"u0": INF}, None, "u0 = inf must be finite"),
                 ({"R0_13": 0.5}, None, "R0 (R0_11..R0_33) is not orthonormal")],
    "PpcController": [({"rho_t_0": 1.5}, "paper", "condition c of Sec. IV-A fails: rho_t_0 = 1.5 must be < 1"),
                      ({"k_u": NAN}, "paper", "k_u = nan must be finite"),
                      ({"l_t": -1.0}, "paper", "l_t = -1.0 must be >= 0"),
                      ({"rho_low": 0.2}, "paper", "rho_d_inf = 0.1 must exceed rho_low = 0.2"),
                      ({}, {"pose.x": NAN}, "pose.x = nan must be finite")],
    "OceanDisturbance": [({"freq_min": 0.2}, None, "freq_min = 0.2 must be <= freq_max = 0.1"),
                         ({"n_sines": -1}, None, "n_sines = -1 must be >= 0"),
                         ({"gm_speed_sigma": -0.1}, None, "gm_speed_sigma = -0.1 must be >= 0 (0 turns the drift off)"),
                         ({"gain_K": NAN}, None, "gain_K = nan must be finite"),
                         ({"freq_min": -0.01}, None, "freq_min = -0.01 must be >= 0 rad/s")],
    "ReferenceTrajectory": [({"axis_y": 0.0}, None, "axis_x, axis_y, axis_z must not all be 0"),
                            ({"start_x": 0.0, "start_y": 1.0}, None, "must not be parallel to the axis"),
                            ({"omega": INF}, None, "omega = inf must be finite"),
                            ({"shape": 5}, None, "shape = 5 must be 0 (helix) or 1 (line)")],
    "Remus100Plant": [({"m": -1.0}, None, "m = -1.0 kg must be > 0"),
                      ({"h_int": -0.001}, None, "h_int = -0.001 s must be > 0 (the largest RK4 substep)"),
                      ({"R0_13": 0.5}, None, "R0 (R0_11..R0_33) is not orthonormal"),
                      ({"n0": 1e6}, None, "n0 = 1000000.0 rpm must be within +-n_max = 1525.0 rpm"),
                      ({"delta_max_r": 2.0}, None, "delta_max_r = 2.0 rad must be < pi/2"),
                      ({"u0": INF}, None, "u0 = inf must be finite")],
    "WrenchAllocator": [({"U_min": 0.0}, None, "U_min = 0.0 m/s must be a finite number > 0"),
                        ({"n_max": -1.0}, None, "n_max = -1.0 rpm must be > 0"),
                        ({"delta_max_s": 2.0}, None, "delta_max_s = 2.0 rad must be < pi/2"),
                        ({"U_min": NAN}, None, "U_min = nan must be finite")],
    "LosPidController": [({"u_max": 0.0}, None, "u_min = 0.0 and u_max = 0.0 m/s must satisfy 0 <= u_min < u_max"),
                         ({"theta_max": 2.0}, None, "theta_max = 2.0 rad must be in (0, pi/2)"),
                         ({"T_f": -1.0}, None, "T_f = -1.0 s must be >= 0"),
                         ({"X_max": NAN}, None, "X_max = nan must be finite"),
                         ({}, {"pose.R11": 2.0}, "initial pose.R11..pose.R33 is not orthonormal")],
}

#: one child per FMU runs its cases one after the other, each in a fresh instance (the template never
#: raises, so no case can leave the process unusable for the next; a crash fails that FMU's cases)
_PARAM_CHILD = """
m = Model(ARGS["fmu"], ARGS["unzip"])
RESULT["cases"] = []
for params, inputs in ARGS["cases"]:
    i = Instance(m)
    r = {"status": i.init(params, PAPER_INPUTS if inputs == "paper" else inputs), "name": i.name}
    r["step"] = i.step(0.0, 0.001)
    r["errors"] = i.errors
    r["terminate"] = i.call("terminate")
    i.free()
    r["freed"] = True
    RESULT["cases"].append(r)
"""


@pytest.fixture(scope="module")
def parameter_children(fmu_models):
    jobs = {}
    for m, cases in PARAMETERS.items():
        args = []
        for params, inputs, _ in cases:
            if isinstance(inputs, dict) and m == "PpcController":
                inputs = {**PAPER_INPUTS, **inputs}
            args.append((params, inputs))
        jobs[m] = (_PARAM_CHILD, {"fmu": str(fmu_models[m].fmu), "unzip": str(fmu_models[m].unzip_dir),
                                  "cases": args})
    return run_children(jobs)


@pytest.mark.parametrize("name,k", [(m, k) for m, cases in PARAMETERS.items() for k in range(len(cases))],
                         ids=[f"{m}-{c[2][:40]}" for m, cases in PARAMETERS.items() for c in cases])
def test_out_of_range_parameter_fails_initialization_with_its_message(parameter_children, name, k):
    child = parameter_children[name]
    assert child.result is not None, child.describe()
    r = child.result["cases"][k]
    assert r["status"] == OK and r["step"] == DISCARD and r["terminate"] == OK and r["freed"]
    assert len(r["errors"]) == 2
    assert r["errors"][0].startswith(f"{name} '{r['name']}': cannot initialize: ")
    assert PARAMETERS[name][k][2] in r["errors"][0], r["errors"][0]
    assert r["errors"][1].startswith(f"{name} '{r['name']}': fmi2DoStep refused: the instance is in the error "
                                     f"state since: cannot initialize: ")


# =========================================================================== paths

_PATH_CHILD = """
import shutil
from pathlib import Path
base = Path(ARGS["base"])
base.mkdir(parents=True, exist_ok=True)
fmu = base / Path(ARGS["fmu"]).name
shutil.copy(ARGS["fmu"], fmu)
m = Model(fmu, base / "unzipped here")
# the raw path (the host layer's rule for pythonfmu FMUs) or fmpy's percent-encoded Path.as_uri()
uri = "file://" + str(m.unzip_dir / "resources") if ARGS["raw_uri"] else (m.unzip_dir / "resources").as_uri()
i = Instance(m, resource_uri=uri)
RESULT["instantiated"] = True
sys.stdout.write("@@INSTANTIATED@@\\n"); sys.stdout.flush()
sc = SCENARIOS[m.name]
RESULT["status"] = sc.start(i)
RESULT["rows"] = run(i, grid(0.2, 0.01), m.outputs, sc.inputs).tolist()
RESULT["errors"] = i.errors
i.terminate_and_free()
"""

PATHS = {"spaces": ("dir with space/sub dir", False),
         "non-ASCII, host passes a raw UTF-8 file URI": ("dir with space/ünï", True),
         "non-ASCII, fmpy's percent-encoded URI": ("dir with space/ünï", False)}
#: the known failure (percent-encoded non-ASCII URI) is in pythonfmu's C++ wrapper, the same binary in
#: every FMU, before any of our Python runs: shown on one FMU
KNOWN_FAILURE = "non-ASCII, fmpy's percent-encoded URI"
KNOWN_FAILURE_MODEL = "ReferenceTrajectory"


@pytest.fixture(scope="module")
def path_children(fmu_models, tmp_path_factory):
    root = tmp_path_factory.mktemp("paths")
    jobs = {(m, p): (_PATH_CHILD, {"fmu": str(fmu_models[m].fmu), "base": str(root / m / str(j) / sub),
                                   "raw_uri": raw})
            for m in MODELS for j, (p, (sub, raw)) in enumerate(PATHS.items())
            if p != KNOWN_FAILURE or m == KNOWN_FAILURE_MODEL}
    return run_children(jobs)


def _check_path_run(model, child):
    assert child.result is not None, child.describe()
    r = child.result
    assert r["status"] == OK and r["errors"] == []
    expect = scenario_run(model, grid(0.2, 0.01))
    got = np.array(r["rows"], dtype=float)
    assert got.shape == expect.shape and (got.view(np.uint64) == expect.view(np.uint64)).all()


@pytest.mark.parametrize("path", ["spaces", "non-ASCII, host passes a raw UTF-8 file URI"])
def test_fmu_in_a_path_with_spaces_and_non_ascii_runs(path_children, model, path):
    _check_path_run(model, path_children[(model.name, path)])


@pytest.mark.xfail(strict=True, reason="pythonfmu 0.7.0 decodes only %20 in the resource URI; fmpy "
                                       "percent-encodes non-ASCII, so the slave module is not found and "
                                       "fmi2Instantiate segfaults")
def test_fmu_in_a_non_ascii_path_runs_with_fmpys_uri(path_children, fmu_models):
    model = fmu_models[KNOWN_FAILURE_MODEL]
    _check_path_run(model, path_children[(model.name, KNOWN_FAILURE)])


def test_non_ascii_path_with_fmpys_uri_fails_inside_fmi2instantiate(path_children):
    """Where the known failure above happens today: a signal inside
    fmi2Instantiate, before any Python of ours runs (so nothing in fmu_sources
    can catch it)."""
    child = path_children[(KNOWN_FAILURE_MODEL, KNOWN_FAILURE)]
    if child.result is not None:
        pytest.skip("instantiation works now; the strict xfail above reports it")
    assert "@@INSTANTIATED@@" not in child.stdout
    assert child.returncode < 0, child.describe()
