"""Typed ports: OSP Interface Specification (OSP-IS) model descriptions.

An FMU's ports are the variable groups of the file
``<modelName>_OspModelDescription.xml`` (OspModelDescription 1.0.1) beside
the FMU, the file libcosim reads (``osp_config_parser.cpp``: beside the FMU,
else beside the system structure file).  The engine learns ports from that
file only, so it works for anyone's FMUs.

A group has a type (Force, Torque, LinearVelocity, ..., Generic), a name that
is unique in its file, variables (``ref`` = an FMU variable name, optional
``unit`` and ``axis``) and, in a Generic group, nested groups.  libcosim
connects two groups *by position*, the variables of each level in order and
the nested groups in order, and checks neither types nor units nor axes
(only the schema limits a typed group to 3 variables).  :func:`compare`
checks what libcosim does not: the same group type at every level, the same
number of members, and member by member the same unit and axis.  A
variable's unit is its ``unit`` attribute, else the unit its FMU declares;
two units agree when their names agree and, where both are defined
(``UnitDefinitions`` here or in the FMU), their SI base units agree too.

Nesting: libcosim resolves nested groups of a top-level group, but the groups
nested inside *those* only by name lookup at the top level, so a group
connection is safe for libcosim only if it is at most two levels deep
(:func:`libcosim_safe`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence, Union

__all__ = [
    "NS", "SUFFIX", "GROUP_TYPES", "TYPED_GROUPS", "GroupVariable", "VariableGroup", "OspModelDescription",
    "parse", "read", "sidecar_name", "find", "to_xml", "write", "validate", "effective", "compare",
    "member_pairs", "check_against", "libcosim_safe", "unit_signature", "OspError",
]

NS = "https://open-simulation-platform.com/OspModelDescription/1.0.1"
SUFFIX = "_OspModelDescription.xml"

#: Group types in the order of the schema's ``GenericType`` sequence (children
#: of a Generic group must be written in this order, after its Variables).
GROUP_TYPES = (
    "Generic", "Force", "Torque", "Voltage", "Pressure", "LinearVelocity", "AngularVelocity", "Current",
    "VolumeFlowRate", "LinearDisplacement", "AngularDisplacement", "Charge", "Volume", "LinearAcceleration",
    "AngularAcceleration", "LinearMechanicalPort", "AngularMechanicalPort", "ElectromagneticPort",
    "HydraulicPort", "LinearMechanicalQuasiPort", "AngularMechanicalQuasiPort", "ElectromagneticQuasiPort",
    "HydraulicQuasiPort", "ElectricPower", "Frequency", "NmeaTime", "NmeaStatus", "NmeaGgaLatitudeLongitude",
    "NmeaGgaFix", "NmeaGga", "NmeaGstRms", "NmeaGstEllipse", "NmeaGstPositionError", "NmeaGst",
    "NmeaWindDirection", "NmeaWindSpeed", "NmeaMwv", "NmeaTrueHeading", "NmeaThs", "NmeaSxn", "BatteryFeedback",
    "GeneratorFeedback", "BusFeedback", "ShaftSpeed", "AzimuthAngle", "BladePitch", "FixedThrusterSetpoint",
    "FixedThrusterFeedback", "AzimuthThrusterSetpoint", "AzimuthThrusterFeedback",
)
#: Physical types that hold only Variables, at most 3 (``maxOccurs="3"`` in the schema).
TYPED_GROUPS = frozenset({
    "Force", "Torque", "Voltage", "Pressure", "LinearVelocity", "AngularVelocity", "Current", "VolumeFlowRate",
    "LinearDisplacement", "AngularDisplacement", "Charge", "Volume", "LinearAcceleration", "AngularAcceleration",
})
_BASE_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "percent")


class OspError(ValueError):
    """An OSP model description that cannot be read or written (the message names the file)."""


@dataclass(frozen=True)
class GroupVariable:
    """One ``<Variable>`` of a group: FMU variable name, unit name, axis (x, y, z)."""

    ref: str
    unit: str | None = None
    axis: str | None = None


@dataclass(frozen=True)
class VariableGroup:
    """One variable group: its OSP-IS type, its name, its variables and nested groups."""

    type: str
    name: str
    variables: tuple[GroupVariable, ...] = ()
    groups: tuple["VariableGroup", ...] = ()

    def flat(self) -> list[GroupVariable]:
        """Every variable, this level's first, then each nested group's (document order)."""
        out = list(self.variables)
        for g in self.groups:
            out += g.flat()
        return out

    def walk(self) -> Iterator["VariableGroup"]:
        """This group and every group nested in it, depth first."""
        yield self
        for g in self.groups:
            yield from g.walk()

    @property
    def depth(self) -> int:
        """1 for a group without nested groups."""
        return 1 + max((g.depth for g in self.groups), default=0)

    def signature(self) -> str:
        """``Generic[Force(1), Torque(2)]``: the structure, for messages."""
        inner = [f"{len(self.variables)}"] if self.variables else []
        inner += [g.signature() for g in self.groups]
        if not self.groups:
            return f"{self.type}({len(self.variables)})"
        return f"{self.type}[{', '.join(inner)}]"


@dataclass(frozen=True)
class OspModelDescription:
    """The content of an ``OspModelDescription.xml``.

    Attributes
    ----------
    groups
        Top-level variable groups, in document order.
    units
        ``UnitDefinitions``: unit name -> :func:`unit_signature`-style tuple.
    source
        The file read (for messages), or None.
    """

    groups: tuple[VariableGroup, ...] = ()
    units: Mapping[str, tuple] = field(default_factory=dict)
    source: str | None = None

    def all_groups(self) -> Iterator[VariableGroup]:
        for g in self.groups:
            yield from g.walk()

    def group(self, name: str) -> VariableGroup | None:
        """The group called ``name`` at any level, or None."""
        for g in self.all_groups():
            if g.name == name:
                return g
        return None

    @property
    def names(self) -> list[str]:
        return [g.name for g in self.all_groups()]

    def is_top_level(self, name: str) -> bool:
        return any(g.name == name for g in self.groups)


# --------------------------------------------------------------------------- reading


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _signature_of_base_unit(attrs: Mapping[str, str]) -> tuple:
    exps = tuple(int(attrs.get(k, 0) or 0) for k in _BASE_KEYS)
    return exps + (float(attrs.get("factor", 1.0)), float(attrs.get("offset", 0.0)))


def parse(data: Union[bytes, str], source: str | None = None) -> OspModelDescription:
    """Read an OSP model description from its XML text.

    Raises
    ------
    OspError
        Naming ``source`` and the problem: not XML, a wrong root element, a
        group without a name, names used twice, a Variable without ``ref``.
    """
    where = source or "OspModelDescription"
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise OspError(f"{where}: not well-formed XML: {exc}") from None
    if _local(root.tag) != "OspModelDescription":
        raise OspError(f"{where}: root element is <{_local(root.tag)}>, expected <OspModelDescription>")
    units: dict[str, tuple] = {}
    seen: set[str] = set()

    def group(el) -> VariableGroup:
        name = el.get("name")
        if not name:
            raise OspError(f"{where}: a <{_local(el.tag)}> group has no name attribute")
        if name in seen:
            raise OspError(f"{where}: variable group name {name!r} is used twice; names must be unique")
        seen.add(name)
        variables, groups = [], []
        for child in el:
            if not isinstance(child.tag, str):
                continue
            if _local(child.tag) == "Variable":
                ref = child.get("ref")
                if not ref:
                    raise OspError(f"{where}: group {name!r} has a <Variable> without ref")
                variables.append(GroupVariable(ref, child.get("unit"), child.get("axis")))
            else:
                groups.append(group(child))
        return VariableGroup(_local(el.tag), name, tuple(variables), tuple(groups))

    groups: list[VariableGroup] = []
    for section in root:
        if not isinstance(section.tag, str):
            continue
        tag = _local(section.tag)
        if tag == "UnitDefinitions":
            for u in section:
                if isinstance(u.tag, str) and _local(u.tag) == "Unit" and u.get("name"):
                    bu = next((b for b in u if isinstance(b.tag, str) and _local(b.tag) == "BaseUnit"), None)
                    units[u.get("name")] = _signature_of_base_unit(bu.attrib if bu is not None else {})
        elif tag == "VariableGroups":
            groups += [group(g) for g in section if isinstance(g.tag, str)]
    return OspModelDescription(tuple(groups), units, source)


_CACHE: dict[tuple[str, int, int], OspModelDescription] = {}


def read(path: Union[str, Path]) -> OspModelDescription:
    """:func:`parse` a file, cached by path, modification time and size."""
    p = Path(path).resolve()
    try:
        st = p.stat()
        key = (str(p), st.st_mtime_ns, st.st_size)
        if key not in _CACHE:
            _CACHE[key] = parse(p.read_bytes(), str(p))
        return _CACHE[key]
    except OSError as exc:
        raise OspError(f"{p}: cannot read: {exc.strerror or exc}") from None


def sidecar_name(model_name: str) -> str:
    """``"AuvPlant"`` -> ``"AuvPlant_OspModelDescription.xml"``."""
    return f"{model_name}{SUFFIX}"


def find(fmu: Union[str, Path], model_names: Sequence[str], also: Sequence[Union[str, Path]] = ()) -> Path | None:
    """The OSP model description of an FMU, or None.

    Looks for ``<name>_OspModelDescription.xml`` for each of ``model_names``
    (libcosim uses the model description's ``modelName``; pass the model
    identifier too) beside the FMU, then in each directory of ``also`` (the
    system file's directory, as libcosim does).
    """
    dirs = [Path(fmu).parent] + [Path(d) for d in also]
    for d in dirs:
        for n in model_names:
            if n:
                p = d / sidecar_name(n)
                if p.is_file():
                    return p
    return None


# --------------------------------------------------------------------------- writing


def _group_element(parent, g: VariableGroup) -> None:
    if g.type not in GROUP_TYPES:
        raise OspError(f"group {g.name!r}: unknown OSP-IS group type {g.type!r}; use one of "
                       + ", ".join(GROUP_TYPES[:11]) + ", ...")
    if g.type in TYPED_GROUPS and (g.groups or not 1 <= len(g.variables) <= 3):
        raise OspError(f"group {g.name!r}: a {g.type} holds 1 to 3 variables and no nested groups "
                       f"(it has {len(g.variables)} and {len(g.groups)}); group more in a Generic")
    el = ET.SubElement(parent, f"{{{NS}}}{g.type}", {"name": g.name})
    for v in g.variables:
        attrs = {"ref": v.ref}
        if v.unit:
            attrs["unit"] = v.unit
        if v.axis:
            if v.axis not in ("x", "y", "z"):
                raise OspError(f"group {g.name!r}, variable {v.ref!r}: axis {v.axis!r} must be x, y or z")
            attrs["axis"] = v.axis
        ET.SubElement(el, f"{{{NS}}}Variable", attrs)
    # The schema's sequence fixes the order of nested group types; keep ours within a type.
    for child in sorted(g.groups, key=lambda c: GROUP_TYPES.index(c.type) if c.type in GROUP_TYPES else 0):
        _group_element(el, child)


def _base_unit_attrs(sig: tuple) -> dict[str, str]:
    attrs = {k: str(e) for k, e in zip(_BASE_KEYS, sig[:len(_BASE_KEYS)]) if e}
    factor, offset = sig[len(_BASE_KEYS)], sig[len(_BASE_KEYS) + 1]
    if factor != 1.0:
        attrs["factor"] = repr(float(factor))
    if offset != 0.0:
        attrs["offset"] = repr(float(offset))
    return attrs


def to_xml(omd: OspModelDescription) -> bytes:
    """The XML text (UTF-8, with declaration) of an OSP model description.

    Groups are written in the order the schema requires (by type, then as
    given); the units in ``omd.units``, sorted by name.

    Raises
    ------
    OspError
        For an unknown group type, a typed group with 0 or more than 3
        variables or with nested groups, or a bad axis.
    """
    ET.register_namespace("", NS)
    root = ET.Element(f"{{{NS}}}OspModelDescription", {"version": "1.0"})
    if omd.units:
        ud = ET.SubElement(root, f"{{{NS}}}UnitDefinitions")
        for name in sorted(omd.units):
            u = ET.SubElement(ud, f"{{{NS}}}Unit", {"name": name})
            ET.SubElement(u, f"{{{NS}}}BaseUnit", _base_unit_attrs(omd.units[name]))
    vg = ET.SubElement(root, f"{{{NS}}}VariableGroups")
    for g in sorted(omd.groups, key=lambda c: GROUP_TYPES.index(c.type) if c.type in GROUP_TYPES else 0):
        _group_element(vg, g)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def write(omd: OspModelDescription, path: Union[str, Path]) -> Path:
    """Write :func:`to_xml` to ``path`` atomically (through a temporary file); return the path."""
    p = Path(path)
    tmp = p.with_name(p.name + ".part")
    tmp.write_bytes(to_xml(omd))
    tmp.replace(p)
    return p


def validate(xml: Union[str, Path, bytes], xsd: Union[str, Path]) -> list[str]:
    """Problems of an OSP model description against the OspModelDescription XSD (lxml); [] if valid."""
    from lxml import etree

    data = Path(xml).read_bytes() if isinstance(xml, (str, Path)) else xml
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.fromstring(data)
    if schema.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


# --------------------------------------------------------------------------- checking


def unit_signature(unit_definitions: Any, name: str) -> tuple | None:
    """The SI signature of unit ``name`` in fmpy's ``modelDescription.unitDefinitions``, or None."""
    for u in unit_definitions or ():
        if u.name == name:
            bu = u.baseUnit
            if bu is None:
                return tuple(0 for _ in _BASE_KEYS) + (1.0, 0.0)
            exps = tuple(int(getattr(bu, k, 0) or 0) for k in _BASE_KEYS)
            return exps + (float(getattr(bu, "factor", 1.0) or 1.0), float(getattr(bu, "offset", 0.0) or 0.0))
    return None


def effective(group: VariableGroup, variables: Mapping[str, Any]) -> VariableGroup:
    """``group`` with every variable's unit filled in from the FMU (``variables``:
    name -> fmpy ScalarVariable) where the OSP file gives none."""
    vs = tuple(GroupVariable(v.ref, v.unit if v.unit else getattr(variables.get(v.ref), "unit", None), v.axis)
               for v in group.variables)
    return VariableGroup(group.type, group.name, vs, tuple(effective(g, variables) for g in group.groups))


def check_against(group: VariableGroup, variables: Mapping[str, Any], label: str) -> list[str]:
    """Problems of a group against its FMU: unknown variables, a unit that is not
    the FMU's, members of different causality or of a type other than Real.

    ``label`` (``"plant.tau"``) starts each message.
    """
    out = []
    causalities = {}
    for gv in group.flat():
        v = variables.get(gv.ref)
        if v is None:
            out.append(f"{label}: member {gv.ref!r} is no variable of the FMU (fix its OSP model description)")
            continue
        causalities.setdefault(v.causality, []).append(gv.ref)
        if gv.unit and getattr(v, "unit", None) and gv.unit != v.unit:
            out.append(f"{label}: member {gv.ref!r} has unit {gv.unit!r} in the OSP model description but "
                       f"{v.unit!r} in the FMU (fix the OSP model description)")
    if len(causalities) > 1:
        parts = "; ".join(f"{c}: {', '.join(refs)}" for c, refs in causalities.items())
        out.append(f"{label}: members of different causality ({parts}); a port is all inputs or all outputs")
    return out


def compare(a: VariableGroup, b: VariableGroup, a_label: str, b_label: str,
            units_a: Mapping[str, tuple | None] | None = None,
            units_b: Mapping[str, tuple | None] | None = None) -> list[str]:
    """Every difference between two groups that libcosim would connect by position.

    Parameters
    ----------
    a, b
        Groups with effective units (:func:`effective`).
    a_label, b_label
        ``"component"`` of each side, for messages.
    units_a, units_b
        Unit name -> SI signature (or None if undefined) on each side.

    Returns
    -------
    list of str
        One message per mismatch: group type, number of variables or nested
        groups (at every level), and, member by member, unit and axis.
    """
    out: list[str] = []
    ua, ub = units_a or {}, units_b or {}

    def rec(x: VariableGroup, y: VariableGroup) -> None:
        xl, yl = f"{a_label}.{x.name}", f"{b_label}.{y.name}"
        if x.type != y.type:
            out.append(f"{xl} is {_a(x.type)}, {yl} is {_a(y.type)}")
            return
        if len(x.variables) != len(y.variables):
            out.append(f"{xl} has {_n(len(x.variables), 'variable')}, {yl} has {len(y.variables)}")
        if len(x.groups) != len(y.groups):
            out.append(f"{xl} has {len(x.groups)} nested groups ({', '.join(g.name for g in x.groups) or '-'}), "
                       f"{yl} has {len(y.groups)} ({', '.join(g.name for g in y.groups) or '-'})")
        for k, (vx, vy) in enumerate(zip(x.variables, y.variables), 1):
            where = f"member {k} of {x.type} {xl} -> {yl} ({a_label}.{vx.ref} -> {b_label}.{vy.ref})"
            if (vx.unit or "") != (vy.unit or ""):
                out.append(f"{where}: units differ: {vx.unit or 'none'} vs {vy.unit or 'none'}")
            elif vx.unit:
                sx, sy = ua.get(vx.unit), ub.get(vy.unit)
                if sx is not None and sy is not None and sx != sy:
                    out.append(f"{where}: unit {vx.unit!r} is defined differently on the two sides "
                               f"({_fmt_sig(sx)} vs {_fmt_sig(sy)})")
            if (vx.axis or "") != (vy.axis or ""):
                out.append(f"{where}: axes differ: {vx.axis or 'none'} vs {vy.axis or 'none'}")
        for gx, gy in zip(x.groups, y.groups):
            rec(gx, gy)

    rec(a, b)
    return out


def member_pairs(a: VariableGroup, b: VariableGroup) -> list[tuple[str, str]]:
    """``(a ref, b ref)`` by position, as libcosim connects them (structures must agree)."""
    return [(x.ref, y.ref) for x, y in zip(a.flat(), b.flat())]


def libcosim_safe(group: VariableGroup) -> bool:
    """True if libcosim connects every variable of ``group`` (at most 2 levels deep)."""
    return group.depth <= 2


def _n(k: int, noun: str) -> str:
    return f"{k} {noun}" + ("" if k == 1 else "s")


def _a(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


def _fmt_sig(sig: tuple) -> str:
    parts = [f"{k}^{e}" for k, e in zip(_BASE_KEYS, sig[:len(_BASE_KEYS)]) if e]
    factor, offset = sig[len(_BASE_KEYS)], sig[len(_BASE_KEYS) + 1]
    s = " ".join(parts) or "1"
    if factor != 1.0:
        s = f"{factor!r} {s}"
    if offset != 0.0:
        s += f" + {offset!r}"
    return s
