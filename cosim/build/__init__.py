"""Build the project's FMUs from ``fmu_sources/`` with pythonfmu.

Each FMU bundles its slave script, the pure core :mod:`auvppc` and the
shared template :mod:`auvppc_fmi` (pythonfmu project files), and is checked
with :func:`fmpy.validation.validate_fmu`.  A rebuild is skipped when the
FMU already carries the SHA-256 of its sources (content, not timestamps),
the pythonfmu version and the build options in
``resources/auvppc_build.json``.

Beside each FMU the build writes its typed ports,
``<modelIdentifier>_OspModelDescription.xml`` (OSP-IS, OspModelDescription
1.0.1; :mod:`cosim.engine.ospis`), from the port table
:data:`auvppc_fmi.ports.PORTS`, with each member's unit taken from the built
FMU's model description.  It is rewritten whenever its content would change,
even when the FMU itself is up to date.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

log = logging.getLogger(__name__)


def _sources() -> Path:
    """The directory of the slave scripts and the two packages: ``fmu_sources/``
    in a checkout, the installed package ``auvppc_models`` otherwise."""
    import auvppc_models

    return Path(auvppc_models.__file__).resolve().parent


SOURCES = _sources()
MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
PACKAGES = ("auvppc", "auvppc_fmi")
STAMP = "resources/auvppc_build.json"
#: pythonfmu capability flags: FMU state get/set and serialization are
#: implemented (all hidden state is saved) and exercised by the compliance tests.
OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}


def _dest(dest: Path | str | None) -> Path:
    from .paths import fmu_dir

    return Path(dest) if dest is not None else fmu_dir()


class BuildError(RuntimeError):
    """An FMU failed to build or to validate."""


@dataclass(frozen=True)
class BuildReport:
    model: str
    path: Path
    built: bool          # False if skipped as up to date
    seconds: float


def package_dir(pkg: str) -> Path:
    """Directory of the bundled package ``pkg`` (``auvppc`` or ``auvppc_fmi``)."""
    import importlib

    return Path(importlib.import_module(pkg).__file__).resolve().parent


def _source_files(model: str) -> list[tuple[str, Path]]:
    """``(name inside the FMU, file)`` of every bundled source."""
    files = [(f"{model}.py", SOURCES / f"{model}.py")]
    for pkg in PACKAGES:
        d = package_dir(pkg)
        files += [(f"{pkg}/{p.relative_to(d).as_posix()}", p)
                  for p in sorted(d.rglob("*.py")) if "__pycache__" not in p.parts]
    return files


def source_hash(model: str) -> str:
    """SHA-256 over the model's sources, the pythonfmu version and the options."""
    import pythonfmu

    h = hashlib.sha256()
    h.update(f"pythonfmu={pythonfmu.__version__};options={sorted(OPTIONS.items())}".encode())
    for name, f in _source_files(model):
        h.update(name.encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def stamp_of(fmu: Path) -> dict | None:
    """The build stamp inside an FMU, or None if absent or unreadable."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return json.loads(z.read(STAMP))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def is_up_to_date(model: str, dest: Path | None = None, digest: str | None = None) -> bool:
    """Whether ``dest``'s FMU of ``model`` carries the stamp of the current sources
    (``digest``: their :func:`source_hash`, if already computed)."""
    stamp = stamp_of(_dest(dest) / f"{model}.fmu")
    return stamp is not None and stamp.get("sha256") == (digest or source_hash(model))


def build_one(model: str, dest: Path | None = None, force: bool = False, digest: str | None = None) -> BuildReport:
    """Build ``model`` into ``dest`` unless it is up to date; validate it (``digest``: the
    sources' :func:`source_hash`, if already computed)."""
    dest = _dest(dest)
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{model}.fmu"
    digest = digest or source_hash(model)
    if not force and is_up_to_date(model, dest, digest):
        write_ports(model, target)
        return BuildReport(model, target, False, 0.0)
    # the builder and the validator only when building (an up-to-date check is every run's start)
    from fmpy.validation import validate_fmu
    from pythonfmu.builder import FmuBuilder

    import auvppc

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="auvppc_build_") as tmp:
        tmp = Path(tmp)
        # Copy the packages without __pycache__ so the FMU holds sources only.
        for pkg in PACKAGES:
            shutil.copytree(package_dir(pkg), tmp / pkg, ignore=shutil.ignore_patterns("__pycache__"))
        out = FmuBuilder.build_FMU(SOURCES / f"{model}.py", dest=tmp / "out",
                                   project_files=[tmp / p for p in PACKAGES], **OPTIONS)
        with zipfile.ZipFile(out, "a") as z:
            z.writestr(STAMP, json.dumps({"model": model, "sha256": digest,
                                          "version": auvppc.__version__}, indent=1))
        problems = validate_fmu(str(out))
        if problems:
            raise BuildError(f"{model}.fmu fails fmpy validation:\n  " + "\n  ".join(problems))
        shutil.move(str(out), target)
    write_ports(model, target)
    return BuildReport(model, target, True, time.perf_counter() - t0)


def osp_model_description(model: str, fmu: Path):
    """The OSP model description of a built FMU, from the port table.

    Each member's unit is the FMU variable's unit; ``UnitDefinitions`` holds
    the SI definition of every unit used, as the FMU's own ``UnitDefinitions``
    give it (written by the template from :data:`auvppc_fmi.UNITS`).

    Raises
    ------
    BuildError
        If a port names a variable the FMU does not have, mixes inputs and
        outputs, or breaks the OSP-IS rules (:func:`cosim.engine.ospis.to_xml`).
    """
    from auvppc_fmi.ports import Member, ports_of

    from ..engine import ospis
    from ..engine.system import model_description

    md = model_description(fmu)
    variables = {v.name: v for v in md.modelVariables}
    units: dict[str, tuple | None] = {}

    def group(port) -> "ospis.VariableGroup":
        vs, gs = [], []
        for m in port.members:
            if isinstance(m, Member):
                v = variables.get(m.ref)
                if v is None:
                    raise BuildError(f"{model}: port {port.name!r} names {m.ref!r}, which is no variable of "
                                     f"{fmu.name}; fix PORTS[{model!r}] in auvppc_fmi/ports.py")
                if v.unit:
                    units[v.unit] = ospis.unit_signature(md.unitDefinitions, v.unit)
                vs.append(ospis.GroupVariable(m.ref, v.unit or None, m.axis))
            else:
                gs.append(group(m))
        return ospis.VariableGroup(port.kind, port.name, tuple(vs), tuple(gs))

    groups = tuple(group(p) for p in ports_of(model))
    problems = [p for g in groups for p in ospis.check_against(g, variables, f"{model}.{g.name}")]
    if problems:
        raise BuildError(f"{model}: bad port table (auvppc_fmi/ports.py):\n  " + "\n  ".join(problems))
    omd = ospis.OspModelDescription(groups, {k: v for k, v in units.items() if v is not None})
    try:
        ospis.to_xml(omd)
    except ospis.OspError as exc:
        raise BuildError(f"{model}: bad port table (auvppc_fmi/ports.py): {exc}") from None
    return omd


def write_ports(model: str, fmu: Path) -> Path | None:
    """Write (or refresh) ``<modelIdentifier>_OspModelDescription.xml`` beside ``fmu``.

    Returns the file, or None if the model has no ports.
    """
    from auvppc_fmi.ports import ports_of

    from ..engine import ospis

    if not ports_of(model):
        return None
    data = ospis.to_xml(osp_model_description(model, fmu))
    path = fmu.parent / ospis.sidecar_name(model)
    if not path.is_file() or path.read_bytes() != data:
        tmp = path.with_name(path.name + ".part")
        tmp.write_bytes(data)
        tmp.replace(path)
    return path


def build_all(dest: Path | None = None, force: bool = False, models=MODELS,
              digests: Mapping[str, str] | None = None) -> list[BuildReport]:
    """Build (or skip, if up to date) every FMU; raise BuildError listing failures
    (``digests``: the models' :func:`source_hash` by name, if already computed)."""
    dest = _dest(dest)
    reports, errors = [], []
    for m in models:
        try:
            reports.append(build_one(m, dest, force, (digests or {}).get(m)))
        except BuildError as exc:
            errors.append(str(exc))
    if errors:
        raise BuildError("\n".join(errors))
    return reports


def ensure_built(dest: Path | None = None) -> Path:
    """Build missing or outdated FMUs; return the FMU directory.

    Raises
    ------
    cosim.engine.io.OutputDirError
        Naming the directory and the variables that move it, if FMUs must be
        built and the directory cannot take them (read-only, a file in its place).
    """
    from ..engine.io import OutputDirError, check_writable

    dest = _dest(dest)
    digests = {m: source_hash(m) for m in MODELS}  # each model's sources read once per call
    if not all(is_up_to_date(m, dest, digests[m]) for m in MODELS):
        try:
            check_writable(dest, [f"{m}.fmu" for m in MODELS])
        except OutputDirError as exc:
            raise OutputDirError(f"cannot build the FMUs: {str(exc).split('; choose')[0]}; set AUV_COSIM_HOME "
                                 f"(or --home) or COSIM_FMU_DIR to a writable directory") from None
    for r in build_all(dest, digests=digests):
        if r.built:
            log.info("built %s in %.1f s", r.path, r.seconds)
    return dest
