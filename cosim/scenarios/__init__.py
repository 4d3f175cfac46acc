"""The built-in scenarios (``*.toml`` beside this file) and their lookup."""

from __future__ import annotations

from pathlib import Path

DIR = Path(__file__).resolve().parent


def names() -> list[str]:
    """The built-in scenario names, sorted."""
    return sorted(p.stem for p in DIR.glob("*.toml"))


def builtin(name: str) -> Path | None:
    """The file of built-in scenario ``name``, or None."""
    p = DIR / f"{name}.toml"
    return p if "/" not in name and p.exists() else None


def scenario_path(name: str | Path) -> Path:
    """A built-in scenario name (``"paper"``) or a path to a TOML file.

    Raises
    ------
    FileNotFoundError
        Naming the built-in scenarios.
    """
    p = Path(name)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise FileNotFoundError(f"no such scenario file {p}")
        return p
    found = builtin(str(name))
    if found is not None:
        return found
    raise FileNotFoundError(f"unknown scenario {str(name)!r}; built-in: {', '.join(names())}; "
                            f"or give a path to a .toml file")
