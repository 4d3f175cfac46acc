"""Static compliance of each FMU: fmpy validation, fmu-manipulation-toolbox's
``fmutool -check``, units and descriptions, the FMI 2.0 causality /
variability / initial table, the model structure, and honest capability
flags (each flag set to true is exercised by a named test)."""

from __future__ import annotations

import importlib
import struct
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy.validation import validate_fmu

from fmi_harness import OK, SCENARIOS, Instance, grid, make_callbacks, run

FMUTOOL = Path(sys.executable).parent / "fmutool"


def _md_root(model) -> ET.Element:
    return ET.parse(model.unzip_dir / "modelDescription.xml").getroot()


# =========================================================================== validators

def test_validate_fmu_is_clean(model):
    assert validate_fmu(str(model.fmu)) == []


def _fmutool_check(fmu: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(FMUTOOL), "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)


def test_fmutool_check_is_clean(model):
    """fmu-manipulation-toolbox 2.0: XSD conformity plus semantic checks; exit 7 on any error."""
    p = _fmutool_check(model.fmu)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    assert "This FMU seems to be compliant with FMI-2.0." in out
    assert "No semantic error against the FMI-2 standard." in out
    assert "ERROR" not in out and "FATAL" not in out


def _broken_copy(model, tmp_path) -> Path:
    """The FMU with one illegal combination: an input declared variability="fixed"."""
    src = model.fmu
    dst = tmp_path / src.name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                assert 'causality="input" variability="continuous"' in text
                text = text.replace('causality="input" variability="continuous"',
                                    'causality="input" variability="fixed"', 1)
                data = text.encode("utf-8")
            zout.writestr(item, data)
    return dst


def test_the_checkers_catch_an_illegal_combination(fmu_models, tmp_path):
    """Sensitivity: fmutool -check and our own table reject a deliberately broken copy."""
    m = fmu_models["AuvPlant"]
    broken = _broken_copy(m, tmp_path)
    assert _fmutool_check(broken).returncode == 7
    with zipfile.ZipFile(broken) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert any("input/fixed" in p for p in legality_problems(root))


# =========================================================================== units and descriptions

#: SI base-unit exponents each unit must have (FMI 2.0 BaseUnit attributes).
SI = {"1": {}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1},
      "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "kg": {"kg": 1},
      "kg.m2": {"kg": 1, "m": 2}, "kg/s": {"kg": 1, "s": -1}, "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
      "s": {"s": 1}, "1/s": {"s": -1}}


def test_every_variable_has_a_description_and_every_real_a_defined_si_unit(model):
    root = _md_root(model)
    units = {}
    for u in root.iter("Unit"):
        base = u.find("BaseUnit")
        units[u.get("name")] = {k: int(v) for k, v in (base.attrib if base is not None else {}).items()
                                if k != "factor" and k != "offset"}
    for sv in root.iter("ScalarVariable"):
        name = sv.get("name")
        assert (sv.get("description") or "").strip(), f"{name} has no description"
        real = sv.find("Real")
        if real is not None:
            unit = real.get("unit")
            assert unit, f"{name} has no unit"
            assert unit in units, f"{name}: unit {unit!r} is not in UnitDefinitions"
            assert units[unit] == SI[unit], f"unit {unit!r}: BaseUnit {units[unit]} != {SI[unit]}"
    used = {sv.find("Real").get("unit") for sv in root.iter("ScalarVariable") if sv.find("Real") is not None}
    assert set(units) == used, "UnitDefinitions lists units no variable uses"


# =========================================================================== FMI 2.0 table

#: FMI 2.0.4 sec. 2.2.7: allowed variability per causality.
VARIABILITY = {"parameter": {"fixed", "tunable"}, "calculatedParameter": {"fixed", "tunable"},
               "input": {"discrete", "continuous"}, "output": {"constant", "discrete", "continuous"},
               "local": {"constant", "fixed", "tunable", "discrete", "continuous"},
               "independent": {"continuous"}}
#: allowed ``initial`` per (causality, variability); absent key: ``initial`` must not be given.
INITIAL = {("parameter", "fixed"): {"exact"}, ("parameter", "tunable"): {"exact"},
           ("calculatedParameter", "fixed"): {"calculated", "approx"},
           ("calculatedParameter", "tunable"): {"calculated", "approx"},
           ("output", "constant"): {"exact"}, ("output", "discrete"): {"calculated", "exact", "approx"},
           ("output", "continuous"): {"calculated", "exact", "approx"},
           ("local", "constant"): {"exact"}, ("local", "fixed"): {"calculated", "approx"},
           ("local", "tunable"): {"calculated", "approx"},
           ("local", "discrete"): {"calculated", "exact", "approx"},
           ("local", "continuous"): {"calculated", "exact", "approx"}}
DEFAULT_INITIAL = {("parameter", "fixed"): "exact", ("parameter", "tunable"): "exact",
                   ("output", "constant"): "exact", ("local", "constant"): "exact"}


def legality_problems(root: ET.Element) -> list[str]:
    out = []
    for sv in root.iter("ScalarVariable"):
        name = sv.get("name")
        caus = sv.get("causality", "local")
        var = sv.get("variability", "continuous")
        typ = next(iter(sv)).tag
        if var not in VARIABILITY[caus]:
            out.append(f"{name}: {caus}/{var} is not an allowed combination")
        if var == "continuous" and typ != "Real":
            out.append(f"{name}: only Real variables can be continuous ({typ}/{var})")
        initial = sv.get("initial")
        allowed = INITIAL.get((caus, var))
        if initial is not None and (allowed is None or initial not in allowed):
            out.append(f"{name}: initial={initial} not allowed for {caus}/{var}")
        eff = initial or DEFAULT_INITIAL.get((caus, var), "calculated" if allowed else None)
        has_start = next(iter(sv)).get("start") is not None
        if (caus == "input" or eff in ("exact", "approx")) and not has_start:
            out.append(f"{name}: {caus}/{var} with initial={eff} needs a start value")
        if eff == "calculated" and caus != "input" and has_start:
            out.append(f"{name}: initial=calculated must not have a start value")
    return out


def test_causality_variability_initial_and_start_are_legal(model):
    assert legality_problems(_md_root(model)) == []


def test_model_structure_lists_outputs_and_their_dependencies(model):
    """Outputs and InitialUnknowns list exactly the outputs; dependencies name
    inputs only: all of them for the direct-feedthrough controller, none for
    the others (their outputs follow from their state)."""
    root = _md_root(model)
    svs = list(root.iter("ScalarVariable"))
    index = {i + 1: sv for i, sv in enumerate(svs)}
    outputs = {i for i, sv in index.items() if sv.get("causality") == "output"}
    inputs = {i for i, sv in index.items() if sv.get("causality") == "input"}
    ms = root.find("ModelStructure")
    listed = [int(u.get("index")) for u in ms.find("Outputs")]
    assert sorted(listed) == sorted(outputs) and len(listed) == len(set(listed))
    assert {int(u.get("index")) for u in ms.find("InitialUnknowns")} == outputs
    for u in ms.find("Outputs"):
        deps = {int(d) for d in (u.get("dependencies") or "").split()}
        if model.name == "PpcController":
            assert deps == inputs, index[int(u.get("index"))].get("name")
        else:
            assert deps == set(), index[int(u.get("index"))].get("name")


# =========================================================================== capability flags

#: flag -> (module, test) that exercises it.  A flag that is true (or, for
#: canBeInstantiatedOnlyOncePerProcess, false: the claim "many instances")
#: without an entry here fails test_every_claimed_capability_is_exercised.
COVERAGE = {
    "canHandleVariableCommunicationStepSize": ("test_compliance_steps", "test_variable_step_partition_matches_fixed_steps"),
    "canGetAndSetFMUstate": ("test_compliance_state", "test_get_set_state_round_trip_is_bitwise"),
    "canSerializeFMUstate": ("test_compliance_state", "test_serialize_round_trip_is_bitwise"),
    "needsExecutionTool": ("test_compliance_static", "test_needs_execution_tool_is_honest"),
    "canNotUseMemoryManagementFunctions": ("test_compliance_static", "test_uses_no_memory_callbacks"),
    "many instances per process (canBeInstantiatedOnlyOncePerProcess=false)":
        ("test_compliance_instances", "test_two_instances_are_independent_and_equal_sequential_runs"),
}


def claimed_capabilities(cs: ET.Element) -> list[str]:
    claims = [k for k, v in cs.attrib.items() if v == "true"]
    claims += [k for k in ("maxOutputDerivativeOrder",) if int(cs.get(k, "0")) > 0]
    if cs.get("canBeInstantiatedOnlyOncePerProcess", "false") == "false":
        claims.append("many instances per process (canBeInstantiatedOnlyOncePerProcess=false)")
    return claims


def test_every_claimed_capability_is_exercised(model):
    cs = _md_root(model).find("CoSimulation")
    claims = claimed_capabilities(cs)
    unmapped = [c for c in claims if c not in COVERAGE]
    assert not unmapped, f"{model.name} claims {unmapped} but no test exercises it"
    for c in claims:
        module, test = COVERAGE[c]
        assert callable(getattr(importlib.import_module(module), test, None)), f"{c}: {module}::{test} is missing"
    # what the build options say (cosim/build.py OPTIONS) is what is claimed
    assert {"canGetAndSetFMUstate", "canSerializeFMUstate", "canHandleVariableCommunicationStepSize"} <= set(claims)
    assert cs.get("canInterpolateInputs") == "false"


def _undefined_dynamic_symbols(so: Path) -> tuple[set[str], list[str]]:
    """(undefined dynamic symbol names, DT_NEEDED libraries) of an ELF64 LE shared object."""
    b = so.read_bytes()
    assert b[:4] == b"\x7fELF" and b[4] == 2 and b[5] == 1
    shoff, = struct.unpack_from("<Q", b, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", b, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", b, shoff + i * shentsize) for i in range(shnum)]

    def strtab(idx, off):
        base = sections[idx][4]
        end = b.index(b"\0", base + off)
        return b[base + off:end].decode()

    undefined, needed = set(), []
    for _, typ, _, _, off, size, link, _, _, ent in sections:
        if typ == 11:        # SHT_DYNSYM
            for k in range(size // ent):
                st_name, _, _, st_shndx = struct.unpack_from("<IBBH", b, off + k * ent)
                if st_shndx == 0 and st_name:
                    undefined.add(strtab(link, st_name))
        elif typ == 6:       # SHT_DYNAMIC
            for k in range(size // ent):
                tag, val = struct.unpack_from("<qQ", b, off + k * ent)
                if tag == 1:
                    needed.append(strtab(link, val))
    return undefined, needed


@pytest.mark.skipif(sys.platform != "linux", reason="reads the linux64 ELF binary")
def test_needs_execution_tool_is_honest(model):
    """needsExecutionTool = true: the binary is a shim that needs a Python
    runtime from the host (the Python C API is undefined in it and no
    libpython is linked), and the model itself is Python source in resources."""
    so = model.unzip_dir / "binaries" / "linux64" / f"{model.identifier}.so"
    undefined, needed = _undefined_dynamic_symbols(so)
    assert {"Py_Initialize", "PyObject_CallMethod", "PyGILState_Ensure"} <= undefined
    assert not any("python" in n for n in needed), needed
    res = model.unzip_dir / "resources"
    assert (res / f"{model.name}.py").exists() and (res / "slavemodule.txt").read_text().strip() == model.name
    assert (res / "auvppc" / "plant.py").exists() and (res / "auvppc_fmi" / "__init__.py").exists()
    assert _md_root(model).find("CoSimulation").get("needsExecutionTool") == "true"


def test_uses_no_memory_callbacks(model):
    """canNotUseMemoryManagementFunctions = true: a whole run with counting
    allocateMemory/freeMemory callbacks never calls them."""
    from fmpy import calloc, free
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

    calls = {"alloc": 0, "free": 0}

    def alloc(n, size):
        calls["alloc"] += 1
        return calloc(n, size)

    def release(p):
        calls["free"] += 1
        free(p)

    a, f = fmi2CallbackAllocateMemoryTYPE(alloc), fmi2CallbackFreeMemoryTYPE(release)
    cb = make_callbacks(allocate=a, free_memory=f)
    sc = SCENARIOS[model.name]
    inst = Instance(model, callbacks=cb)
    try:
        assert sc.start(inst) == OK
        run(inst, grid(0.1, 0.01), model.outputs, sc.inputs)
        state = inst.fmu.getFMUstate()
        inst.fmu.serializeFMUstate(state)
        inst.fmu.freeFMUstate(state)
    finally:
        inst.terminate_and_free()
    assert calls == {"alloc": 0, "free": 0}
    del a, f, cb          # the callbacks had to outlive the instance
