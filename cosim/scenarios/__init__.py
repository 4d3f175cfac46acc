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
    if p.suffix.lower() in (".toml", ".ssp", ".ssd", ".xml") or p.exists():
        if not p.exists():
            raise FileNotFoundError(f"no such scenario file {p}")
        return p
    found = builtin(str(name))
    if found is not None:
        return found
    raise FileNotFoundError(f"unknown scenario {str(name)!r}; built-in: {', '.join(names())}; "
                            f"or give a path to a .toml, .ssp or OspSystemStructure.xml file")


def load(name, overrides=None, *, fmu_dir=None):
    """Load a built-in scenario or a scenario file (TOML, SSP, OSP) as a :class:`cosim.engine.system.System`.

    Bare model names (``fmu = "AuvPlant"``) resolve in ``fmu_dir``, by default
    the project's FMU directory (:func:`cosim.build.paths.fmu_dir`), unless the file
    sets ``[system] fmu_dir`` itself.
    """
    from ..engine.system import load_system
    from ..build.paths import fmu_dir as default_fmu_dir

    from ..engine.system import system_file_kind

    path = scenario_path(name)
    if fmu_dir is None and system_file_kind(path) != "toml":
        fmu_dir = default_fmu_dir()  # unused: an SSP or OSP file names its FMUs by path
    if fmu_dir is None:
        from ..engine.tomlio import TomlError, read_toml

        try:
            sys_t = read_toml(path).get("system", {})
            own = isinstance(sys_t, dict) and "fmu_dir" in sys_t
        except TomlError:  # load_system reports it, with its location
            own = False
        fmu_dir = None if own else default_fmu_dir()
    return load_system(path, overrides, fmu_dir=fmu_dir)
