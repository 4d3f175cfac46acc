"""The FMUs need nothing on the host but a CPython 3 shared library.

Three independent checks on each of the built FMUs:

- **static**: every ``import`` in every bundled source (the slave script,
  ``auvppc``, ``auvppc_fmi`` and pythonfmu's own bundled copy), found with
  :mod:`ast`, names a module of :data:`sys.stdlib_module_names` or one of the
  bundled packages;
- **dynamic**: a bare interpreter (``python -I -S``: no site, no
  site-packages, no user site, no environment variables, no current
  directory on ``sys.path``) with only the FMU's ``resources`` directory added
  to ``sys.path`` loads the slave as pythonfmu 0.7.0's C++ loader does
  (``resources/slavemodule.txt`` names the module; the class is the first
  ``class X(Fmi2Slave):`` of the script; ``cls(instance_name=...,
  resources=..., logger=..., visible=...)``), runs setup, initialization and
  a few steps, and then every module in ``sys.modules`` is either built in,
  from the standard library directory, or from that ``resources`` directory
  (pythonfmu included: the bundled copy, not the venv's);
- **C host**: a 60-line C program (compiled here with the system's C compiler,
  skipped without one) dlopens an FMU's binary, which fails without a libpython
  in the process (``undefined symbol``) and runs with
  ``LD_PRELOAD=<libpython3.x.so>`` in an empty environment (``env -i``), the
  way fmusim or the FMU Compliance Checker would run it (docs/c_importers.md).
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
BUNDLED = {"pythonfmu", "auvppc", "auvppc_fmi"}


@pytest.fixture(scope="module")
def extracted(fmu_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("stdlib_only")
    out = {}
    for m in MODELS:
        d = root / m
        with zipfile.ZipFile(fmu_dir / f"{m}.fmu") as z:
            z.extractall(d)
        out[m] = d
    return out


def _variables(unzipped: Path) -> dict[str, tuple[int, str]]:
    """{name: (value reference, causality)} from the model description."""
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    return {sv.get("name"): (int(sv.get("valueReference")), sv.get("causality"))
            for sv in root.iter("ScalarVariable")}


def _reals(unzipped: Path) -> set[str]:
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    return {sv.get("name") for sv in root.iter("ScalarVariable") if sv.find("Real") is not None}


# --------------------------------------------------------------------------- static


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level module) of every absolute import in a source file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


@pytest.mark.parametrize("model", MODELS)
def test_bundled_sources_import_only_the_stdlib_and_each_other(extracted, model):
    res = extracted[model] / "resources"
    sources = sorted(res.rglob("*.py"))
    top_scripts = {p.stem for p in res.glob("*.py")}
    assert model in top_scripts and {"pythonfmu", "auvppc", "auvppc_fmi"} <= {p.name for p in res.iterdir()}
    allowed = set(sys.stdlib_module_names) | BUNDLED | top_scripts
    bad = [f"{p.relative_to(res)}:{line}: import {mod}" for p in sources for line, mod in _imports(p)
           if mod not in allowed]
    assert not bad, "imports outside the standard library:\n" + "\n".join(bad)
    # the scan sees what it should: e.g. the template's pythonfmu import and the core's math
    found = {mod for p in sources for _, mod in _imports(p)}
    assert {"pythonfmu", "auvppc", "math"} <= found


def test_the_scan_would_see_numpy(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("import os\nfrom numpy.linalg import norm\nfrom . import sibling\nimport xml.etree.ElementTree\n")
    assert _imports(p) == [(1, "os"), (2, "numpy"), (4, "xml")]


# --------------------------------------------------------------------------- dynamic

BARE = r"""
import importlib, json, os, re, sys, sysconfig
res = sys.argv[1]
spec = json.loads(sys.argv[2])
report = {"site_in_path": [p for p in sys.path if "site-packages" in p or "dist-packages" in p]}
sys.path.insert(0, res)                                     # what pythonfmu's loader does
with open(os.path.join(res, "slavemodule.txt")) as f:
    module_name = f.readline().rstrip("\n")
module = importlib.import_module(module_name)
with open(os.path.join(res, module_name + ".py")) as f:
    class_name = next(m.group(1) for line in f
                      for m in [re.search(r"^class (\w+)\(\s*Fmi2Slave\s*\)\s*:", line)] if m)
slave = getattr(module, class_name)(instance_name="bare", resources=res, logger=0, visible=False)
slave.setup_experiment(0.0)                                 # pythonfmu passes the start time only
slave.enter_initialization_mode()
if spec["inputs"]:
    slave.set_real(spec["input_vrs"], spec["inputs"])
slave.exit_initialization_mode()
h = 0.001
for k in range(spec["steps"]):
    assert slave.do_step(k * h, h), f"do_step({k * h}) failed: {slave.log_queue}"
report["outputs"] = slave.get_real(spec["output_vrs"])
slave.terminate()
stdlib = [os.path.realpath(sysconfig.get_paths()[k]) for k in ("stdlib", "platstdlib")]
rres = os.path.realpath(res)
where = {}
for name, mod in list(sys.modules.items()):
    if name == "__main__":                                  # this script
        continue
    f = getattr(mod, "__file__", None)
    if f is None:
        where[name] = "builtin" if (name in sys.builtin_module_names or name.split(".")[0] in
                                    sys.stdlib_module_names) else "other (no file)"
        continue
    f = os.path.realpath(f)
    if f.startswith(rres + os.sep):
        where[name] = "resources"
    elif any(f.startswith(d + os.sep) for d in stdlib) and "site-packages" not in f:
        where[name] = "stdlib"
    else:
        where[name] = "other: " + f
report["modules"] = where
report["pythonfmu"] = sys.modules["pythonfmu"].__file__
print(json.dumps(report))
"""


def _bare(unzipped: Path, inputs: dict[str, float], outputs: list[str], steps: int = 5) -> dict:
    vars_ = _variables(unzipped)
    spec = {"input_vrs": [vars_[n][0] for n in inputs], "inputs": list(inputs.values()),
            "output_vrs": [vars_[n][0] for n in outputs], "steps": steps}
    cp = subprocess.run([sys.executable, "-I", "-S", "-c", BARE, str(unzipped / "resources"), json.dumps(spec)],
                        capture_output=True, text=True, timeout=120, cwd=unzipped, env={})
    assert cp.returncode == 0, cp.stderr[-3000:]
    report = json.loads(cp.stdout.strip().splitlines()[-1])
    report["outputs"] = dict(zip(outputs, report["outputs"]))
    return report


def _check_modules(report: dict, unzipped: Path) -> None:
    assert report["site_in_path"] == []
    assert Path(report["pythonfmu"]).resolve().is_relative_to((unzipped / "resources").resolve())
    other = {k: v for k, v in report["modules"].items() if v not in ("builtin", "stdlib", "resources")}
    assert not other, f"modules from outside the stdlib and the FMU: {other}"
    from_res = {k.split(".")[0] for k, v in report["modules"].items() if v == "resources"}
    assert from_res <= BUNDLED | set(MODELS) and {"pythonfmu", "auvppc", "auvppc_fmi"} <= from_res


@pytest.fixture(scope="module")
def sources_at_t0(extracted):
    """The plant's and the reference's outputs after initialization, from bare runs."""
    pose = [f"pose.{c}" for c in ("x", "y", "z", "R11", "R12", "R13", "R21", "R22", "R23", "R31", "R32", "R33")]
    plant = _bare(extracted["AuvPlant"], {}, pose + ["nu.u", "nu.q", "nu.r"], steps=0)
    ref = _bare(extracted["ReferenceTrajectory"], {}, ["ref.x", "ref.y", "ref.z"], steps=0)
    return {**plant["outputs"], **ref["outputs"]}


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_runs_in_a_bare_interpreter(extracted, sources_at_t0, model):
    unzipped = extracted[model]
    vars_ = _variables(unzipped)
    inputs = [n for n, (_, c) in vars_.items() if c == "input"]
    reals = _reals(unzipped)
    outputs = [n for n, (_, c) in vars_.items() if c == "output" and n in reals]   # the Real outputs
    given = {n: sources_at_t0.get(n, 0.0) for n in inputs}   # the controllers: the plant's real pose
    if model in ("PpcController", "LosPidController"):
        assert set(given) - set(sources_at_t0) == set()
    report = _bare(unzipped, given, outputs)
    _check_modules(report, unzipped)
    values = report["outputs"]
    assert all(isinstance(v, float) and v == v for v in values.values())
    if model == "AuvPlant":        # five 1-ms steps from rest: it has hardly moved
        assert abs(values["pose.x"] + 65.0) < 1e-3 and abs(values["pose.y"] + 15.0) < 1e-2
    if model == "PpcController":
        assert values["rho.o"] < 0.8 and values["xi_peak.r"] < 1.0


# --------------------------------------------------------------------------- a C host

HOST_C = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
typedef void* fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void*, const char*, fmi2Status, const char*, const char*, ...);
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(void*, fmi2Status);
    void* componentEnvironment;
} fmi2CallbackFunctions;
typedef fmi2Component (*instantiate_t)(const char*, int, const char*, const char*, const fmi2CallbackFunctions*,
                                       int, int);
typedef fmi2Status (*setup_t)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*comp_t)(fmi2Component);
typedef fmi2Status (*dostep_t)(fmi2Component, double, double, int);
typedef fmi2Status (*getreal_t)(fmi2Component, const fmi2ValueReference*, size_t, double*);
typedef void (*free_t)(fmi2Component);
static void logger(void* env, const char* name, fmi2Status status, const char* cat, const char* msg, ...) {
    va_list ap; va_start(ap, msg); fprintf(stderr, "[%d] %s: ", status, name); vfprintf(stderr, msg, ap);
    fprintf(stderr, "\n"); va_end(ap);
}
#define LOAD(T, f) T f = (T)dlsym(lib, #f); if (!f) { printf("missing %s\n", #f); return 3; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ > 1) { printf("FAILED %s: %d\n", #call, s_); return 4; } } while (0)
int main(int argc, char** argv) {   /* library guid resourcesURI nSteps h vr... */
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("DLOPEN FAILED: %s\n", dlerror()); return 1; }
    LOAD(instantiate_t, fmi2Instantiate) LOAD(setup_t, fmi2SetupExperiment)
    LOAD(comp_t, fmi2EnterInitializationMode) LOAD(comp_t, fmi2ExitInitializationMode)
    LOAD(dostep_t, fmi2DoStep) LOAD(getreal_t, fmi2GetReal) LOAD(comp_t, fmi2Terminate)
    LOAD(free_t, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("c_host", 1, argv[2], argv[3], &cb, 0, 0);
    if (!c) { printf("INSTANTIATE FAILED\n"); return 5; }
    long n = atol(argv[4]); double h = atof(argv[5]);
    CHECK(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    for (long k = 0; k < n; k++) CHECK(fmi2DoStep(c, k * h, h, 1));
    for (int i = 6; i < argc; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[i]); double v;
        CHECK(fmi2GetReal(c, &vr, 1, &v)); printf("%u %.17g\n", vr, v);
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
"""


def _libpython() -> Path | None:
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    p = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    return p if p.is_file() else None


def test_a_c_host_runs_an_fmu_with_only_libpython_preloaded(extracted, tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = _libpython()
    if cc is None or lib is None:
        pytest.skip("needs a C compiler and a shared libpython")
    host = tmp_path / "host"
    (tmp_path / "host.c").write_text(HOST_C)
    subprocess.run([cc, "-O1", "-o", str(host), str(tmp_path / "host.c"), "-ldl"], check=True, capture_output=True)
    unzipped = extracted["ReferenceTrajectory"]
    guid = ET.parse(unzipped / "modelDescription.xml").getroot().get("guid")
    vars_ = _variables(unzipped)
    args = [str(host), str(unzipped / "binaries" / "linux64" / "ReferenceTrajectory.so"), guid,
            (unzipped / "resources").as_uri(), "1000", "0.001"] + [str(vars_[f"ref.{c}"][0]) for c in "xyz"]
    bare = subprocess.run(args, capture_output=True, text=True, env={}, timeout=60)
    assert bare.returncode == 1 and re.search(r"undefined symbol: _?Py", bare.stdout), bare.stdout + bare.stderr
    run = subprocess.run(args, capture_output=True, text=True, env={"LD_PRELOAD": str(lib)}, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    got = [float(line.split()[1]) for line in run.stdout.split("\n") if line]
    # oracle: the same FMU in fmpy (in this process), 1000 steps of 1 ms
    from fmpy import simulate_fmu

    r = simulate_fmu(str(unzipped), stop_time=1.0, output_interval=0.001, output=["ref.x", "ref.y", "ref.z"])
    assert got == [float(r[f"ref.{c}"][-1]) for c in "xyz"]
