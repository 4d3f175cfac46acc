"""Reading an FMU's model description robustly: the file and archive checks first, then the
fmiVersion (2.0 and 3.0 supported), co-simulation, and a ``modelIdentifier`` that is a C identifier
(it names the binary that is loaded, so a path there would load a library from outside the FMU).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Union

from .archive import FmuUnreadable, check_file, check_members, is_c_identifier

__all__ = ["read_description", "fmi_version", "SUPPORTED_VERSIONS"]

#: The FMI versions this host loads (major version).
SUPPORTED_VERSIONS = ("2.0", "3.0")
_CACHE: dict[tuple[str, int, int, bool], Any] = {}


def fmi_version(p: Path, xml: bytes) -> str:
    """``"2.0"`` or ``"3.0"`` from a model description's bytes, after the co-simulation element and
    its ``modelIdentifier`` are checked (before fmpy reads anything); else :class:`FmuUnreadable`."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise FmuUnreadable(f"{p}: modelDescription.xml is not well-formed XML ({exc})") from None
    version = _version(p, root)
    cs = root.find("CoSimulation")
    if cs is None:
        if root.find("ModelExchange") is not None:
            raise FmuUnreadable(f"{p}: ModelExchange only: co-simulation is required")
        raise FmuUnreadable(f"{p}: no <CoSimulation> element; co-simulation is required")
    ident = cs.get("modelIdentifier")
    if not is_c_identifier(ident):
        raise FmuUnreadable(f"{p}: modelIdentifier {ident!r} is not a C identifier (letters, digits, '_'); "
                            f"it names the FMU's own binary, so a path there is refused")
    return version


def _version(p: Path, root: ET.Element) -> str:
    v = root.get("fmiVersion")
    if v is None:
        raise FmuUnreadable(f"{p}: fmiVersion is missing in modelDescription.xml; only FMI 2.0 and 3.0 FMUs "
                            f"are supported")
    v = v.strip()
    if v.startswith("1."):
        raise FmuUnreadable(f"FMI 1.0 is not supported: {p} has fmiVersion {v!r}; export it as FMI 2.0 or 3.0")
    if v.startswith("2."):
        return "2.0"
    if v.startswith("3."):
        return "3.0"
    raise FmuUnreadable(f"{p}: unknown fmiVersion {v!r}; only FMI 2.0 and 3.0 FMUs are supported")


def read_description(path: Union[str, Path], validate: bool = True) -> Any:
    """fmpy's ``ModelDescription`` of the co-simulation FMU ``path``, cached by path, mtime and size.

    Parameters
    ----------
    path
        The ``.fmu`` archive.
    validate
        Validate against the FMI schema (fmpy's ``validate``).

    Raises
    ------
    FmuUnreadable
        One line naming the file: not a regular non-empty zip file, over the archive limits,
        no ``modelDescription.xml``, fmiVersion 1.0, missing or unknown, no co-simulation
        interface, or a ``modelIdentifier`` that is not a C identifier.
    """
    from fmpy import read_model_description

    p = check_file(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size, validate)
    md = _CACHE.get(key)
    if md is not None:
        return md
    try:
        with zipfile.ZipFile(p) as zf:
            check_members(p, zf)
            try:
                xml = zf.read("modelDescription.xml")
            except KeyError:
                raise FmuUnreadable(f"{p}: the archive has no modelDescription.xml at its root "
                                    f"(FMI 2.0.4 §2.3)") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, EOFError) as exc:
        raise FmuUnreadable(f"{p}: cannot read the archive ({exc}); rebuild or download it again") from None
    version = fmi_version(p, xml)
    try:
        md = read_model_description(str(p), validate=validate)
    except Exception as exc:  # fmpy raises plain Exceptions, KeyErrors and more for malformed descriptions
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        text = "; ".join(lines) if lines else type(exc).__name__  # one line: fmpy lists problems per line
        raise FmuUnreadable(f"{p}: modelDescription.xml (FMI {version}) cannot be read: {text}") from None
    if md.coSimulation is None:
        if md.modelExchange is not None:
            raise FmuUnreadable(f"{p}: ModelExchange only: co-simulation is required")
        raise FmuUnreadable(f"{p}: no <CoSimulation> element; co-simulation is required")
    ident = md.coSimulation.modelIdentifier
    if not is_c_identifier(ident):
        raise FmuUnreadable(f"{p}: modelIdentifier {ident!r} is not a C identifier (letters, digits, '_'); "
                            f"it names the FMU's own binary, so a path there is refused")
    _CACHE[key] = md
    return md
