"""The direction of imports: the generic engine (``cosim/engine``) imports
nothing of the AUV project (``cosim`` outside ``engine``, ``auvppc``,
``auvppc_fmi``), and no module outside ``cosim/cli`` imports the command line;
the pure core is checked by ``test_stdlib_only``."""

import ast
from pathlib import Path

import pytest

COSIM = Path(__file__).resolve().parent.parent / "cosim"
ENGINE = COSIM / "engine"
PROJECT = ("auvppc", "auvppc_fmi", "auvppc_models")


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, absolute module)`` of every import in ``path`` (relative ones resolved)."""
    pkg = ["cosim"] + list(path.relative_to(COSIM).parent.parts)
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


def _tracked_files() -> list[Path]:
    import subprocess

    root = ENGINE.parent.parent
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [root / p for p in out.decode().split("\0") if p]


def test_the_repository_stands_alone():
    """No tracked file points at notes kept outside the repository (facts live in docs/facts.md)."""
    needle = "../" + "shared"          # spelled in two parts so that this file does not match itself
    notes = ("findings" + ".md", "style" + ".md")
    bad = []
    for path in _tracked_files():
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if needle in line or any(n in line for n in notes):
                bad.append(f"{path.name}:{i}")
    assert not bad, f"files that point outside the repository: {bad[:20]}"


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


# __main__.py is the top: it starts the command line
BELOW_CLI = sorted(p for p in COSIM.rglob("*.py") if (COSIM / "cli") not in p.parents and p.name != "__main__.py")


def test_the_cli_is_a_package_of_subcommands():
    from cosim import cli

    for name in cli.COMMANDS:
        mod = cli.command(name)
        assert callable(mod.add_arguments) and callable(mod.main), name
    assert len(BELOW_CLI) > 50


@pytest.mark.parametrize("path", BELOW_CLI, ids=lambda p: str(p.relative_to(COSIM)))
def test_no_lower_layer_imports_the_cli(path):
    bad = [(line, mod) for line, mod in _imports(path) if mod == "cosim.cli" or mod.startswith("cosim.cli.")]
    assert not bad, f"{path}: imports the command line {bad}; shared pieces belong in cosim.usage or cosim.outputs"


#: Modules longer than this must say in their docstring why they are one module.
LONG = 650


@pytest.mark.parametrize("path", sorted(COSIM.rglob("*.py")) + sorted((COSIM.parent / "fmu_sources").rglob("*.py")),
                         ids=lambda p: str(p.relative_to(COSIM.parent)))
def test_no_long_module_without_a_stated_reason(path):
    text = path.read_text(encoding="utf-8")
    n = text.count("\n")
    if n <= LONG:
        return
    doc = ast.get_docstring(ast.parse(text)) or ""
    assert "Why one module" in doc, (f"{path}: {n} lines and no 'Why one module ...' in its docstring; split it "
                                     f"where its concerns part, or state the reason")
