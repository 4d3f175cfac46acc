"""Static compliance of each FMU, beyond the checklist: fmu-manipulation-toolbox's
``fmutool -check``, SI units and descriptions, and honest capability flags
(each flag set to true is exercised by a named check of the checklist or a
named test here).

fmpy's validation, the causality / variability / initial table and the model
structure are checks of the checklist (``static.validate``,
``static.variables``, ``static.structure``, ``structure.feedthrough``), run on
every FMU by ``tests/test_check.py``."""

from __future__ import annotations

import importlib
import struct
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from cosim.engine.check import REGISTRY
from cosim.engine.check.static import legality_problems
from fmi_harness import OK, SCENARIOS, Instance, grid, make_callbacks, run

FMUTOOL = Path(sys.executable).parent / "fmutool"


def _md_root(model) -> ET.Element:
    return ET.parse(model.unzip_dir / "modelDescription.xml").getroot()


# =========================================================================== validators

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
    """Sensitivity: fmutool -check and the checklist's table (static.variables) reject a deliberately broken copy."""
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
      "s": {"s": 1}, "1/s": {"s": -1}, "rpm": {"rad": 1, "s": -1}, "s/m": {"s": 1, "m": -1}}
#: BaseUnit factors other than 1 (rpm: 2 pi / 60 rad/s, the FMI 2.0 standard's own example)
FACTOR = {"rpm": 0.10471975511965977}


def test_every_variable_has_a_description_and_every_real_a_defined_si_unit(model):
    root = _md_root(model)
    units = {}
    for u in root.iter("Unit"):
        base = u.find("BaseUnit")
        attrib = base.attrib if base is not None else {}
        units[u.get("name")] = {k: int(v) for k, v in attrib.items() if k != "factor" and k != "offset"}
        assert float(attrib.get("factor", 1.0)) == FACTOR.get(u.get("name"), 1.0), u.get("name")
        assert float(attrib.get("offset", 0.0)) == 0.0, u.get("name")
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


# =========================================================================== capability flags

#: flag -> the check of the checklist (tests/test_check.py runs it on every FMU) or the (module, test)
#: here that exercises it.  A flag that is true (or, for canBeInstantiatedOnlyOncePerProcess, false: the
#: claim "many instances") without an entry here fails test_every_claimed_capability_is_exercised.
COVERAGE = {
    "canHandleVariableCommunicationStepSize": "steps.variable",
    "canGetAndSetFMUstate": "state.get_set",
    "canSerializeFMUstate": "state.serialize",
    "needsExecutionTool": ("test_compliance_static", "test_needs_execution_tool_is_honest"),
    "canNotUseMemoryManagementFunctions": ("test_compliance_static", "test_uses_no_memory_callbacks"),
    "many instances per process (canBeInstantiatedOnlyOncePerProcess=false)": "instances.two",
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
        if isinstance(COVERAGE[c], str):
            assert COVERAGE[c] in REGISTRY, f"{c}: the checklist has no check {COVERAGE[c]!r}"
            continue
        module, test = COVERAGE[c]
        assert callable(getattr(importlib.import_module(module), test, None)), f"{c}: {module}::{test} is missing"
    # what the build options say (cosim/build/__init__.py OPTIONS) is what is claimed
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
