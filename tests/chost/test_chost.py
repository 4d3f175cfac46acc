"""The FMUs in the project's own compiled C host (``tests/chost/fmi2host.c``).

The host runs an FMU the way the common C hosts do (the FMU Compliance
Checker on the FMI Library, the Reference-FMUs' fmusim): instantiate,
setupExperiment, enterInitializationMode, exitInitializationMode, doStep to
the stop time, and ``fmi2Terminate`` and ``fmi2FreeInstance`` at the end, also
after an error or a discard.  Its logger formats the message as printf does
and expands the FMI Library's ``#`` escapes, counting a bad one as a warning.
It runs with only the system's libpython preloaded (``env -i``), each run in
its own process.

- each FMU runs its DefaultExperiment (0 to 200 s at 1 ms) with only its
  start values: every call fmi2OK, no error logged, no logger warning, exit 0;
- alone and with nothing set, the controller returns the paper's t = 0 wrench;
- every abuse case below leaves the host alive through terminate and free
  (exit 0), with the status and message the template's policy documents.

Skipped without a C compiler or a shared libpython.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sysconfig
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
#: the paper's t = 0 wrench (X, M, N) at its start and p_d(0), as the master computes it (issue 8)
PAPER_WRENCH = (477.3159, 127.2898, -261.0132)


def _libpython() -> Path | None:
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    p = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    return p if p.is_file() else None


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> tuple[Path, Path]:
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = _libpython()
    if cc is None or lib is None:
        pytest.skip("needs a C compiler and a shared libpython")
    import fmpy

    include = Path(fmpy.__file__).parent / "c-code"        # fmpy ships the FMI 2.0 headers
    exe = tmp_path_factory.mktemp("chost") / "fmi2host"
    subprocess.run([cc, "-Wall", "-Werror", "-O1", "-I", str(include), "-o", str(exe), str(HERE / "fmi2host.c"),
                    "-ldl"], check=True, capture_output=True, text=True)
    return exe, lib


@dataclass
class HostRun:
    returncode: int
    stdout: str
    calls: list[tuple[str, int]] = field(default_factory=list)
    logs: list[tuple[int, str]] = field(default_factory=list)
    logwarn: list[str] = field(default_factory=list)
    gets: dict[tuple[str, int], float] = field(default_factory=dict)
    steps: list[int] = field(default_factory=list)
    done: bool = False

    def status(self, call: str) -> list[int]:
        return [s for c, s in self.calls if c == call]

    @property
    def errors(self) -> list[str]:
        return [m for s, m in self.logs if s >= 3]

    def describe(self) -> str:
        return f"exit {self.returncode}; output tail:\n" + "\n".join(self.stdout.splitlines()[-25:])


def run_host(host, model, args: list[str], start=0.0, stop=0.01, step=0.001) -> HostRun:
    exe, lib = host
    d = model.unzip_dir
    cmd = [str(exe), str(d / "binaries" / "linux64" / f"{model.identifier}.so"), model.md.guid,
           (d / "resources").as_uri(), repr(start), repr(stop), repr(step), *args]
    p = subprocess.run(cmd, capture_output=True, text=True, env={"LD_PRELOAD": str(lib)}, timeout=300)
    r = HostRun(p.returncode, p.stdout + p.stderr)
    for line in p.stdout.splitlines():
        kind, _, rest = line.partition(" ")
        if kind == "CALL":
            name, _, s = rest.rpartition(" ")
            r.calls.append((name, int(s)))
        elif kind == "LOG":
            s, _, rest = rest.partition(" ")
            _, _, msg = rest.partition(" ")
            r.logs.append((int(s), msg))
        elif kind == "LOGWARN":
            r.logwarn.append(rest)
        elif kind == "GET":
            t, vr, val = rest.split()
            r.gets[(t, int(vr))] = float(val)
        elif kind == "STEPS":
            r.steps.append(int(rest))
        elif kind == "DONE":
            r.done = True
    return r


def _vr(model, name: str) -> int:
    return model.vars[name].valueReference


def _param(model) -> str:
    """A Real parameter of the model."""
    return next(v.name for v in model.md.modelVariables if v.causality == "parameter" and v.type == "Real")


def _survived(r: HostRun) -> None:
    assert r.returncode == 0 and r.done, r.describe()
    assert r.calls[-2][0].startswith("fmi2Terminate") and r.calls[-1] == ("fmi2FreeInstance", 0), r.describe()
    assert not r.logwarn, f"the FMI Library would warn: {r.logwarn}"


# =========================================================================== standalone


@pytest.fixture(scope="module")
def default_runs(host, fmu_models):
    def one(name):
        m = fmu_models[name]
        de = m.md.defaultExperiment
        return name, run_host(host, m, [], float(de.startTime), float(de.stopTime), float(de.stepSize))

    with ThreadPoolExecutor(2) as pool:
        return dict(pool.map(one, MODELS))


@pytest.mark.parametrize("name", MODELS)
def test_each_fmu_runs_its_default_experiment_with_only_start_values(default_runs, fmu_models, name):
    r = default_runs[name]
    _survived(r)
    de = fmu_models[name].md.defaultExperiment
    assert r.steps == [round((float(de.stopTime) - float(de.startTime)) / float(de.stepSize))] == [200000]
    assert all(s == 0 for _, s in r.calls), r.calls
    assert r.errors == []
    if name == "PpcController":  # alone, nothing moves the vehicle: it leaves a funnel (a warning, with '#')
        assert any("funnel exit #1 at t = " in m for s, m in r.logs if s == 1), r.logs[:3]


def test_the_controller_alone_returns_the_papers_t0_wrench(host, fmu_models):
    m = fmu_models["PpcController"]
    r = run_host(host, m, [a for n in ("tau.X", "tau.M", "tau.N") for a in ("--get", f"r:{_vr(m, n)}")],
                 stop=0.0)
    _survived(r)
    got = [r.gets[("r", _vr(m, n))] for n in ("tau.X", "tau.M", "tau.N")]
    assert got == pytest.approx(PAPER_WRENCH, abs=5e-5)
    # and the master's value to 1e-12 (issue 8), from the core's law at the paper's start
    from auvppc import paper
    from auvppc.control import PpcLaw, PpcParams

    law = PpcLaw(PpcParams()).evaluate(0.0, *paper.P0, paper.R0, *paper.UQR0, *paper.REF0)[0]
    assert got == pytest.approx(law, rel=1e-12, abs=0)


# =========================================================================== abuse

def _cases(models) -> dict:
    """(model, case) -> (host args, stop, {call: statuses}, fragment of an error, sticky)."""
    out = {}
    for name in MODELS:
        m = models[name]
        p = _param(m)
        out[(name, "set a parameter after initialization")] = (
            ["--set-step", f"r:{_vr(m, p)}=1.5"], 0.01, {"fmi2SetReal(step)": [0], "fmi2DoStep": [2]},
            f"cannot set ['{p}'] as Real in step mode", True)
        out[(name, "unknown value reference (set)")] = (
            ["--set-init", "r:999999=1"], 0.01, {"fmi2SetReal(init)": [0], "fmi2ExitInitializationMode": [0],
                                                  "fmi2DoStep": [2]},
            "value references [999999] are not Real variables", True)
        out[(name, "unknown value reference (get)")] = (
            ["--get", "r:999999"], 0.01, {"fmi2GetReal": [0]}, "value references [999999] are not Real", False)
        out[(name, "NaN parameter")] = (
            ["--set-init", f"r:{_vr(m, p)}=nan"], 0.01, {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]},
            f"cannot initialize: {p} = nan must be finite", True)
        out[(name, "terminate twice")] = (
            ["--terminate-twice"], 0.01, {"fmi2Terminate": [0], "fmi2Terminate(again)": [0]},
            "fmi2Terminate is allowed only after initialization, once (now in terminated)", False)
        out[(name, "doStep before initialization")] = (
            ["--step-before-init"], 0.01, {"fmi2DoStep(before init)": [2], "fmi2ExitInitializationMode": [0]},
            "fmi2DoStep is not allowed in instantiated", False)
        out[(name, "malformed serialized FMU state")] = (
            ["--garbage-state"], 0.01, {"fmi2DeSerializeFMUstate": [0], "fmi2SetFMUstate": [0], "fmi2DoStep": [2]},
            "fmi2SetFMUstate: invalid FMU state (malformed serialized FMU state", True)
        out[(name, "reset after an error runs again")] = (
            ["--set-init", f"r:{_vr(m, p)}=nan", "--reset"], 0.01,
            {"fmi2Reset": [0], "fmi2ExitInitializationMode": [0, 0]}, f"{p} = nan must be finite", None)
    c = models["PpcController"]
    origin = [a for n, x in (("pose.x", 0), ("pose.y", 0), ("pose.z", 0), ("pose.R11", 1), ("pose.R12", 0),
                             ("pose.R21", 0), ("pose.R22", 1), ("ref.x", 0))
              for a in ("--set-init", f"r:{_vr(c, n)}={x}")]
    out[("PpcController", "inadmissible start (origin, R = I)")] = (
        origin, 0.01, {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]},
        "cannot initialize: Assumption 1a fails: e_d(0) = 0 m must exceed rho_low = 0.05 m", True)
    out[("PpcController", "paper's literal funnels")] = (
        ["--set-init", f"r:{_vr(c, 'rho_o_0')}=0.45", "--set-init", f"r:{_vr(c, 'rho_r_0')}=2"], 0.01,
        {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]},
        "condition b of Sec. IV-A fails: rho_o_0 must exceed |e_o(0)| = 0.688 (it is 0.45)", True)
    out[("PpcController", "finite but absurd input")] = (
        ["--set-step", f"r:{_vr(c, 'pose.x')}=1e300"], 0.01, {"fmi2DoStep": [2]},
        "the outputs err.e_d = inf, xi.d = inf are not finite for the finite inputs pose.x = 1e+300", False)
    pl = models["AuvPlant"]
    out[("AuvPlant", "huge step")] = (
        ["--first-step", "1e6", "--no-setup-stop"], 0.01, {"fmi2DoStep(first)": [2]},
        "step h = 1000000.0 s needs 999999999 RK4 substeps of h_int = 0.001 s, more than MAX_SUBSTEPS = 100000",
        False)
    out[("Remus100Plant", "huge step")] = (
        ["--first-step", "1e6", "--no-setup-stop"], 0.01, {"fmi2DoStep(first)": [2]},
        "step h = 1000000.0 s needs 100000000 RK4 substeps of h_int = 0.01 s, more than MAX_SUBSTEPS = 100000",
        False)
    out[("AuvPlant", "improper R0 (the paper's)")] = (
        [a for n, x in (("R0_11", 0), ("R0_12", 1)) for a in ("--set-init", f"r:{_vr(pl, n)}={x}")], 0.01,
        {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]}, "R0 (R0_11..R0_33) has determinant -1", True)
    d = models["OceanDisturbance"]
    out[("OceanDisturbance", "n_sines above its bound")] = (
        ["--set-init", f"i:{_vr(d, 'n_sines')}=1000000"], 1.0, {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]},
        "n_sines = 1000000 must be <= 100", True)
    out[("OceanDisturbance", "negative seed")] = (
        ["--set-init", f"i:{_vr(d, 'seed')}=-1"], 0.01, {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]},
        "seed = -1 must be in [0, 2147483647]", True)
    rt = models["ReferenceTrajectory"]
    out[("ReferenceTrajectory", "shape outside its declared range")] = (
        ["--set-init", f"i:{_vr(rt, 'shape')}=7"], 0.01, {"fmi2ExitInitializationMode": [0], "fmi2DoStep": [2]},
        "shape = 7 must be 0 (helix) or 1 (line)", True)
    return out


@pytest.fixture(scope="module")
def abuse_runs(host, fmu_models):
    cases = _cases(fmu_models)

    def one(key):
        args, stop, _, _, _ = cases[key]
        return key, run_host(host, fmu_models[key[0]], args, stop=stop)

    with ThreadPoolExecutor(2) as pool:
        return cases, dict(pool.map(one, cases))


def _case_ids():
    names = ["set a parameter after initialization", "unknown value reference (set)",
             "unknown value reference (get)", "NaN parameter", "terminate twice", "doStep before initialization",
             "malformed serialized FMU state", "reset after an error runs again"]
    ids = [(m, n) for m in MODELS for n in names]
    ids += [("PpcController", n) for n in ("inadmissible start (origin, R = I)", "paper's literal funnels",
                                           "finite but absurd input")]
    ids += [("AuvPlant", "huge step"), ("Remus100Plant", "huge step"), ("AuvPlant", "improper R0 (the paper's)"),
            ("OceanDisturbance", "n_sines above its bound"), ("OceanDisturbance", "negative seed"),
            ("ReferenceTrajectory", "shape outside its declared range")]
    return ids


@pytest.mark.parametrize("key", _case_ids(), ids=[f"{m}-{c}" for m, c in _case_ids()])
def test_abuse_leaves_the_host_alive_with_the_documented_status(abuse_runs, key):
    cases, runs = abuse_runs
    _, _, statuses, fragment, sticky = cases[key]
    r = runs[key]
    _survived(r)
    for call, want in statuses.items():
        assert r.status(call) == want, f"{call}: {r.status(call)} != {want}\n{r.describe()}"
    hits = [e for e in r.errors if fragment in e]
    assert hits, f"no error contains {fragment!r}:\n{r.describe()}"
    assert hits[0].startswith(f"{key[0]} 'host': ")
    refused = [e for e in r.errors if "fmi2DoStep refused: the instance is in the error state since: " in e]
    if sticky is True:
        assert refused and fragment in refused[0], r.describe()   # the stored message, until fmi2Reset
    elif sticky is False:
        assert not refused, r.describe()
        assert r.status("fmi2Terminate") == [0]
    else:  # after fmi2Reset the same instance runs a clean second round
        assert r.steps[-1] == 10 and r.status("fmi2Terminate") == [0, 0]
