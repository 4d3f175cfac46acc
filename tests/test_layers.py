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
