"""The direction of imports: the generic engine (``cosim/engine``) imports
nothing of the AUV project (``cosim`` outside ``engine``, ``auvppc``,
``auvppc_fmi``); the pure core is checked by ``test_stdlib_only``."""

import ast
from pathlib import Path

import pytest

ENGINE = Path(__file__).resolve().parent.parent / "cosim" / "engine"
PROJECT = ("auvppc", "auvppc_fmi", "auvppc_models")


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, absolute module)`` of every import in ``path`` (relative ones resolved)."""
    pkg = ["cosim"] + list(path.relative_to(ENGINE.parent).parent.parts)
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
    return out


ENGINE_FILES = sorted(ENGINE.rglob("*.py"))


def test_the_engine_has_modules():
    assert len(ENGINE_FILES) >= 4


@pytest.mark.parametrize("path", ENGINE_FILES, ids=lambda p: str(p.relative_to(ENGINE)))
def test_engine_imports_nothing_of_the_project(path):
    bad = [(line, mod) for line, mod in _imports(path)
           if (mod.startswith("cosim") and not (mod == "cosim.engine" or mod.startswith("cosim.engine.")))
           or mod.split(".")[0] in PROJECT]
    assert not bad, f"{path}: imports project modules {bad}; the engine must stay generic"


# --------------------------------------------------------------------------- one FMI host

COSIM = ENGINE.parent
HOST = COSIM / "engine" / "fmi"
HARNESS = Path(__file__).resolve().parent / "compliance" / "fmi_harness.py"
#: fmpy's FMI modules and the names of its FMI classes, callbacks and memory functions
FMI_MODULES = ("fmpy.fmi1", "fmpy.fmi2", "fmpy.fmi3", "fmpy.logging")
FMI_NAMES = {"FMU1Slave", "FMU1Model", "FMU2Slave", "FMU2Model", "FMU3Slave", "FMU3Model", "calloc", "free",
             "fmi1", "fmi2", "fmi3", "logging", "FMICallException"}


def _fmi_imports(path: Path) -> list[tuple[int, str]]:
    """``(line, what)`` of every import of fmpy's FMI classes in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith(FMI_MODULES)]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            if node.module.startswith(FMI_MODULES):
                out.append((node.lineno, node.module))
            elif node.module == "fmpy":
                out += [(node.lineno, f"fmpy.{a.name}") for a in node.names if a.name in FMI_NAMES]
    return out


FMI_SCANNED = sorted(COSIM.rglob("*.py")) + [HARNESS]


def test_the_fmi_scan_sees_the_host():
    assert _fmi_imports(HOST / "fmi2.py") and _fmi_imports(HOST / "fmi3.py") and _fmi_imports(HOST / "logger.py")


@pytest.mark.parametrize("path", FMI_SCANNED, ids=lambda p: str(p.relative_to(COSIM.parent)))
def test_only_the_host_layer_imports_fmpys_fmi_classes(path):
    if HOST in path.parents:
        return
    bad = _fmi_imports(path)
    assert not bad, f"{path}: imports fmpy's FMI classes {bad}; go through cosim.engine.fmi"
