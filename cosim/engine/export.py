"""Export a scenario for other co-simulation engines: SSP 1.0, OSP, one container FMU.

``python -m cosim export SCENARIO --format ssp|osp|container --out DIR``
calls :func:`export`.  The system is the one :func:`cosim.system.load_system`
reads and :func:`cosim.system.resolve` checks; the connections written are the
resolved (wildcard-expanded) scalar connections.

Formats
-------
``ssp``
    ``DIR/<name>.ssp``, a zip archive with ``SystemStructure.ssd`` and the
    FMUs under ``resources/``.  Every component lists its inputs, outputs and
    parameters as connectors (with units, defined in ``ssd:Units``); every
    scenario parameter is bound inline (``ssd:ParameterBinding`` /
    ``ssd:ParameterValues`` / ``ssv:ParameterSet``, names = FMU variable
    names).  ``ssd:DefaultExperiment`` carries start and stop time, and the
    step size in two tool annotations, since SSP 1.0 has no standard one:

    - OSP / libcosim: ``DefaultExperiment/Annotations/Annotation
      type="com.opensimulationplatform"/osp:Algorithm/osp:FixedStepAlgorithm
      baseStepSize=h numWorkerThreads=0`` (read by libcosim's ``ssp_parser``;
      0 worker threads, see :data:`LIBCOSIM_WORKER_THREADS`);
    - OMSimulator: ``System/Annotations/Annotation type="org.openmodelica"/
      oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster
      description="oms-ma" stepSize=h`` (the weakly coupled system's master).

    A third annotation, ``type="org.auv-ppc-cosim"`` on the system, records
    what SSP cannot say: our master's algorithm and stepping order and the
    recording interval, so that nothing of the scenario is lost.
``osp``
    ``DIR/OspSystemStructure.xml`` (OSP system structure 0.1, the format of
    libcosim's ``osp_config_parser``) and the FMUs beside it: one
    ``Simulator`` per component (``source`` relative to the file,
    ``stepSize`` = h), an ``InitialValue`` for every scenario parameter,
    one ``VariableConnection`` per scalar connection, ``BaseStepSize`` = h
    and ``Algorithm`` ``fixedStep``.
``container``
    ``DIR/<name>.fmu``: the whole closed loop as one FMI 2.0 co-simulation
    FMU built with fmu-manipulation-toolbox (``fmucontainer``'s library),
    see :func:`write_container`.

Both libcosim's fixed-step algorithm and the container's parallel mode are
Jacobi: each component steps from the values exchanged at the end of the
previous step.  A Gauss-Seidel scenario (the paper's) therefore runs with one
step more delay in libcosim than in our master; compare with our master's
``algorithm = "jacobi"``.  The container's sequential mode is Gauss-Seidel in
the order of the embedded FMUs, so there the paper's order is kept.

Number formats: Reals are written with :func:`repr` (shortest text that reads
back to the same double), so the exported values are exactly the scenario's.
libcosim keeps time as integer nanoseconds; a step that is no whole number of
nanoseconds is refused here, since libcosim would truncate it.
"""

from __future__ import annotations

import logging
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Mapping, Sequence, Union

from .errors import SystemDescriptionError
from .system import Resolution, System, load_system, resolve

__all__ = [
    "FORMATS", "NS", "OSP_NS", "export_system", "write_ssp", "write_osp", "write_container",
    "ssd_document", "osp_document", "validate_ssd", "validate_osp", "ssp_schema_dir", "format_value",
    "step_nanoseconds", "exported_experiment", "run_libcosim",
]

log = logging.getLogger(__name__)

FORMATS = ("ssp", "osp", "container")

#: XML namespaces.  libcosim's SSP parser matches the *prefixes* literally
#: ("ssd:System", "osp:Algorithm"), so these prefixes are part of the format.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
    "cosim": "https://github.com/auv-ppc-cosim/annotations",
}
OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
OSP_FILE = "OspSystemStructure.xml"
SSD_FILE = "SystemStructure.ssd"
FMU_MIME = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME = "application/x-ssp-parameter-set"
#: ``numWorkerThreads`` of the OSP annotation.  All pythonfmu FMUs of a process
#: share one interpreter and its GIL, so libcosim's worker threads cannot step
#: them in parallel; its pool busy-waits (``std::this_thread::yield``) while
#: the GIL holder works.  0 threads: libcosim steps them in the calling thread
#: (measured here: 4-6x faster than the default pool on 2 cores).
LIBCOSIM_WORKER_THREADS = 0
_SSC_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Integer"}
_BASE_UNIT_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _register_namespaces() -> None:
    for p, uri in NS.items():
        ET.register_namespace(p, uri)


# --------------------------------------------------------------------------- values


def format_value(value: Any, vtype: str) -> str:
    """The XML text of a start value of an FMI variable of type ``vtype``.

    Reals use :func:`repr` (round-trips exactly); Booleans ``true``/``false``.

    Raises
    ------
    ValueError
        For a non-finite Real (no XML schema type of the formats here allows it
        as a start value in every tool).
    """
    if vtype == "Real":
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"{value!r} is not a finite Real")
        return repr(x)
    if vtype in ("Integer", "Enumeration"):
        return str(int(value))
    if vtype == "Boolean":
        return "true" if bool(value) else "false"
    return str(value)


def step_nanoseconds(step: float) -> int:
    """``step`` [s] as whole nanoseconds, libcosim's time unit.

    Raises
    ------
    ValueError
        If ``step`` is no whole number of nanoseconds (libcosim would truncate it).
    """
    ns = step * 1e9
    k = round(ns)
    if k < 1 or abs(ns - k) > 1e-9 * max(1.0, ns):
        raise ValueError(f"step = {step!r} s is not a whole number of nanoseconds; libcosim keeps time as "
                         f"integer nanoseconds and would truncate it to {math.floor(ns)} ns")
    return k


# --------------------------------------------------------------------------- resolution


def _resolved(system: System) -> Resolution:
    res = resolve(system)
    if res.errors:
        raise SystemDescriptionError(res.errors)
    return res


def _fmu_file_names(res: Resolution) -> dict[str, str]:
    """Archive name of each component's FMU: ``<stem>.fmu``, one file per distinct FMU."""
    by_path: dict[Path, str] = {}
    used: set[str] = set()
    names: dict[str, str] = {}
    for c in res.system.components:
        p = Path(res.fmus[c.name]).resolve()
        if p not in by_path:
            stem, n = p.stem, 1
            name = f"{stem}.fmu"
            while name in used:
                n += 1
                name = f"{stem}_{n}.fmu"
            used.add(name)
            by_path[p] = name
        names[c.name] = by_path[p]
    return names


def _interface(res: Resolution, comp: str) -> list[Any]:
    """Inputs, outputs and parameters of a component, in model-description order."""
    md = res.descriptions[comp]
    return [v for v in md.modelVariables if v.causality in ("input", "output", "parameter")]


def _parameters(res: Resolution, comp: str) -> list[tuple[Any, str]]:
    """``(variable, text)`` of every scenario parameter of ``comp``, in scenario order."""
    vars_ = res.variables[comp]
    out = []
    for name, value in res.system.component(comp).parameters.items():
        v = vars_[name]
        out.append((v, format_value(value, v.type)))
    return out


# --------------------------------------------------------------------------- SSP


def ssd_document(system: System, fmu_names: Mapping[str, str] | None = None,
                 generation_tool: str = "auv-ppc-cosim (cosim.export)") -> ET.ElementTree:
    """The ``SystemStructure.ssd`` of a system (SSP 1.0).

    Parameters
    ----------
    system
        The system; resolved against its FMUs.
    fmu_names
        File name of each component's FMU under ``resources/``; default
        ``<FMU stem>.fmu``.
    generation_tool
        The ``generationTool`` attribute.

    Returns
    -------
    xml.etree.ElementTree.ElementTree
    """
    _register_namespaces()
    res = _resolved(system)
    fmu_names = dict(fmu_names or _fmu_file_names(res))
    step = float(system.step)
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"name": system.name, "version": "1.0", "generationTool": generation_tool})
    sysel = ET.SubElement(root, _q("ssd", "System"), {"name": system.name})
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    units_used: dict[str, Any] = {}
    for c in system.components:
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": c.name, "type": FMU_MIME, "source": f"resources/{fmu_names[c.name]}"})
        md = res.descriptions[c.name]
        unit_defs = {u.name: u for u in (md.unitDefinitions or [])}
        conns = ET.SubElement(comp, _q("ssd", "Connectors"))
        for v in _interface(res, c.name):
            ce = ET.SubElement(conns, _q("ssd", "Connector"), {"name": v.name, "kind": v.causality})
            attrs = {}
            if v.type == "Real" and v.unit:
                attrs["unit"] = v.unit
                if v.unit in unit_defs:
                    units_used.setdefault(v.unit, unit_defs[v.unit])
            ET.SubElement(ce, _q("ssc", _SSC_TYPES.get(v.type, "Real")), attrs)
        params = _parameters(res, c.name)
        if params:
            pbs = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            pb = ET.SubElement(pbs, _q("ssd", "ParameterBinding"), {"type": PARAMETER_SET_MIME})
            pv = ET.SubElement(pb, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(pv, _q("ssv", "ParameterSet"), {"version": "1.0", "name": f"{c.name}"})
            plist = ET.SubElement(pset, _q("ssv", "Parameters"))
            for v, text in params:
                pe = ET.SubElement(plist, _q("ssv", "Parameter"), {"name": v.name})
                attrs = {"value": text}
                if v.type == "Real" and v.unit and v.unit in units_used:
                    attrs["unit"] = v.unit
                ET.SubElement(pe, _q("ssv", _SSC_TYPES.get(v.type, "Real")), attrs)
    conns_el = ET.SubElement(sysel, _q("ssd", "Connections"))
    for rc in res.connections:
        ET.SubElement(conns_el, _q("ssd", "Connection"),
                      {"startElement": rc.src, "startConnector": rc.src_var.name,
                       "endElement": rc.dst, "endConnector": rc.dst_var.name})
    # System annotations: OMSimulator's fixed-step master, and our own master's settings.
    anns = ET.SubElement(sysel, _q("ssd", "Annotations"))
    oms = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": "org.openmodelica"})
    oms_info = ET.SubElement(ET.SubElement(oms, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
    ET.SubElement(oms_info, _q("oms", "FixedStepMaster"), {"description": "oms-ma", "stepSize": repr(step)})
    ours = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": "org.auv-ppc-cosim"})
    master = {"algorithm": system.algorithm, "stepSize": repr(step)}
    if system.order is not None:
        master["order"] = " ".join(system.order)
    if system.output_interval is not None:
        master["outputInterval"] = repr(float(system.output_interval))
    ET.SubElement(ours, _q("cosim", "Master"), master)
    if units_used:
        units = ET.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units_used):
            bu = units_used[name].baseUnit
            ue = ET.SubElement(units, _q("ssc", "Unit"), {"name": name})
            attrs = {}
            if bu is not None:
                for k in _BASE_UNIT_KEYS:
                    e = getattr(bu, k, 0)
                    if e:
                        attrs[k] = str(int(e))
                if getattr(bu, "factor", 1.0) not in (1.0, None):
                    attrs["factor"] = repr(float(bu.factor))
                if getattr(bu, "offset", 0.0) not in (0.0, None):
                    attrs["offset"] = repr(float(bu.offset))
            ET.SubElement(ue, _q("ssc", "BaseUnit"), attrs)
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                       {"startTime": repr(float(system.start_time)), "stopTime": repr(float(system.stop_time))})
    de_anns = ET.SubElement(de, _q("ssd", "Annotations"))
    osp = ET.SubElement(de_anns, _q("ssc", "Annotation"), {"type": "com.opensimulationplatform"})
    alg = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"),
                  {"baseStepSize": repr(step), "numWorkerThreads": str(LIBCOSIM_WORKER_THREADS)})
    ET.indent(root)
    return ET.ElementTree(root)


def write_ssp(system: System, out_dir: Union[str, Path]) -> Path:
    """Write ``out_dir/<name>.ssp`` (SSD + FMUs under ``resources/``); return its path."""
    res = _resolved(system)
    step_nanoseconds(system.step)
    names = _fmu_file_names(res)
    tree = ssd_document(system, names)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{system.name}.ssp"
    tmp = path.with_suffix(".ssp.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD_FILE, ET.tostring(tree.getroot(), encoding="utf-8", xml_declaration=True))
        written = set()
        for c in system.components:
            if names[c.name] not in written:
                z.write(res.fmus[c.name], f"resources/{names[c.name]}")
                written.add(names[c.name])
    tmp.replace(path)
    return path


def ssp_schema_dir() -> Path:
    """Directory of the SSP 1.0 XSDs shipped with fmpy (``fmpy/ssp/schema``)."""
    import fmpy.ssp

    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


def validate_ssd(ssd: Union[str, Path, bytes]) -> list[str]:
    """Problems of an SSD against the SSP 1.0 schema (lxml, fmpy's XSDs); [] if valid.

    Parameters
    ----------
    ssd
        A path to an ``.ssd`` file, an ``.ssp`` archive, or the SSD's bytes.
    """
    from lxml import etree

    if isinstance(ssd, (str, Path)):
        p = Path(ssd)
        data = zipfile.ZipFile(p).read(SSD_FILE) if p.suffix == ".ssp" else p.read_bytes()
    else:
        data = ssd
    schema = etree.XMLSchema(etree.parse(str(ssp_schema_dir() / "SystemStructureDescription.xsd")))
    doc = etree.fromstring(data)
    if schema.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


# --------------------------------------------------------------------------- OSP


def osp_document(system: System, fmu_names: Mapping[str, str] | None = None,
                 initial_values: Mapping[str, Mapping[str, Any]] | None = None) -> ET.ElementTree:
    """The ``OspSystemStructure.xml`` of a system (OSP system structure 0.1).

    Parameters
    ----------
    system
        The system; resolved against its FMUs.
    fmu_names
        ``source`` of each component (relative to the file); default ``<stem>.fmu``.
    initial_values
        Extra initial values ``{component: {variable: value}}`` (e.g. inputs);
        written after the scenario parameters.
    """
    res = _resolved(system)
    fmu_names = dict(fmu_names or _fmu_file_names(res))
    step = repr(float(system.step))
    # Unqualified tags and a literal xmlns: libcosim looks elements up by their
    # unprefixed name, and ElementTree cannot write a default namespace with
    # unqualified attributes.
    root = ET.Element("OspSystemStructure", {"xmlns": OSP_NS, "version": "0.1"})
    ET.SubElement(root, "StartTime").text = repr(float(system.start_time))
    ET.SubElement(root, "EndTime").text = repr(float(system.stop_time))
    ET.SubElement(root, "BaseStepSize").text = step
    ET.SubElement(root, "Algorithm").text = "fixedStep"
    sims = ET.SubElement(root, "Simulators")
    extra = initial_values or {}
    for c in system.components:
        sim = ET.SubElement(sims, "Simulator", {"name": c.name, "source": fmu_names[c.name], "stepSize": step})
        items = [(v, t) for v, t in _parameters(res, c.name)]
        vars_ = res.variables[c.name]
        for name, value in extra.get(c.name, {}).items():
            v = vars_[name]
            items.append((v, format_value(value, v.type)))
        if items:
            ivs = ET.SubElement(sim, "InitialValues")
            for v, text in items:
                iv = ET.SubElement(ivs, "InitialValue", {"variable": v.name})
                ET.SubElement(iv, "Integer" if v.type == "Enumeration" else v.type, {"value": text})
    conns = ET.SubElement(root, "Connections")
    for rc in res.connections:
        vc = ET.SubElement(conns, "VariableConnection")
        ET.SubElement(vc, "Variable", {"simulator": rc.src, "name": rc.src_var.name})
        ET.SubElement(vc, "Variable", {"simulator": rc.dst, "name": rc.dst_var.name})
    ET.indent(root)
    return ET.ElementTree(root)


def write_osp(system: System, out_dir: Union[str, Path],
              initial_values: Mapping[str, Mapping[str, Any]] | None = None) -> list[Path]:
    """Write ``OspSystemStructure.xml`` and the FMUs into ``out_dir``; return the paths
    (the XML file first)."""
    res = _resolved(system)
    step_nanoseconds(system.step)
    names = _fmu_file_names(res)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    xml = out / OSP_FILE
    osp_document(system, names, initial_values).write(xml, encoding="utf-8", xml_declaration=True)
    paths = [xml]
    for c in system.components:
        dst = out / names[c.name]
        if dst not in paths:
            shutil.copyfile(res.fmus[c.name], dst)
            paths.append(dst)
    return paths


def validate_osp(path: Union[str, Path], xsd: Union[str, Path]) -> list[str]:
    """Problems of an ``OspSystemStructure.xml`` against an OSP XSD; [] if valid."""
    from lxml import etree

    schema = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.parse(str(path))
    if schema.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


# --------------------------------------------------------------------------- container


def _embedded_names(res: Resolution) -> dict[str, str]:
    """File name of each component's FMU inside the container.

    The container names the local variable of a link ``<file stem>.<variable>``;
    the FMU's own file name (``AuvPlant.fmu``) keeps those apart from the
    container outputs, which are named ``<component>.<variable>``.  A second
    component on the same FMU gets ``<stem>-<component>.fmu``.
    """
    names, used = {}, set()
    for c in res.system.components:
        stem = Path(res.fmus[c.name]).stem
        name = f"{stem}.fmu"
        if name in used or stem in res.system.component_names:
            name = f"{stem}-{c.name}.fmu"
        used.add(name)
        names[c.name] = name
    return names


def write_container(system: System, out_dir: Union[str, Path], *, sequential: bool | None = None) -> Path:
    """Build the whole system as one FMI 2.0 co-simulation FMU ``out_dir/<name>.fmu``.

    Built with fmu-manipulation-toolbox's :class:`FMUContainer` (the library
    behind ``fmucontainer``).  Inside the container:

    - the embedded FMUs step at the scenario's step h, whatever the
      communication step the importer uses (``fmi2DoStep(t, H)`` runs H/h
      internal steps at ``t0 + k*h``);
    - ``sequential`` (default: the scenario is Gauss-Seidel) steps the FMUs one
      after the other in our master's :func:`cosim.master.execution_order`,
      each with the outputs just computed: Gauss-Seidel in the same order.
      Otherwise they step in parallel from the values of the previous step
      (Jacobi);
    - every scenario parameter is a start value of its embedded FMU
      (``container.txt``, set before ``fmi2EnterInitializationMode``), written
      with :func:`repr`, so the values are the scenario's to the last bit;
    - the embedded FMUs leave initialization mode in our master's
      :func:`cosim.master.initialization_order` (sources before the FMUs
      whose outputs depend on them, from ``ModelStructure``), so the
      controller sees the plant's real initial pose.  The toolbox's own order
      ignores feedthrough and cuts the plant-controller loop before the first
      FMU of the configuration; in sequential mode that is the controller,
      which would then see zeros and refuse to start (condition a of Sec.
      IV-A);
    - every output of every component is a container output named
      ``<component>.<variable>``, the column names of :class:`cosim.master.Result`.

    Right after initialization the container's runtime sets every embedded
    FMU's inputs and reads its outputs without ``fmi2DoStep``; the project's
    controller (direct feedthrough) answers with the law on those inputs at
    the current communication point, so this is harmless.

    Returns
    -------
    Path
        The container FMU.
    """
    from fmu_manipulation_toolbox.container import FMUContainer

    from .master import execution_order, initialization_order

    res = _resolved(system)
    if sequential is None:
        sequential = system.algorithm == "gauss-seidel"
    order = list(system.order) if (sequential and system.order) else (
        execution_order(res) if sequential else list(system.component_names))
    init = initialization_order(res)
    names = _embedded_names(res)
    class _Container(FMUContainer):
        def initialization_order(self, fmu_rank: dict[str, int]) -> list[int]:
            return [fmu_rank[names[c]] for c in init]

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{system.name}.fmu"
    with tempfile.TemporaryDirectory(prefix="cosim-container-") as tmp:
        tmp = Path(tmp)
        for c in system.components:
            shutil.copyfile(res.fmus[c.name], tmp / names[c.name])
        ct = _Container(system.name, tmp)
        ct.start_time = float(system.start_time)
        ct.stop_time = float(system.stop_time)
        for c in order:
            ct.get_fmu(names[c])
        for rc in res.connections:
            ct.add_link(names[rc.src], rc.src_var.name, names[rc.dst], rc.dst_var.name)
        for c in system.components:
            for v in res.descriptions[c.name].modelVariables:
                if v.causality == "output":
                    ct.add_output(names[c.name], v.name, f"{c.name}.{v.name}")
            for v, text in _parameters(res, c.name):
                ct.add_start_value(names[c.name], v.name, text)
        ct.add_implicit_rule(auto_input=False, auto_output=False, auto_link=False, auto_parameter=False,
                             auto_local=False)
        ct.make_fmu(f"{system.name}.fmu", float(system.step), sequential=sequential)
        shutil.move(str(tmp / f"{system.name}.fmu"), target)
    return target


# --------------------------------------------------------------------------- running an export in libcosim


def exported_experiment(path: Union[str, Path]) -> tuple[float, float, float]:
    """``(start, stop, step)`` [s] written in an exported ``.ssp``/``.ssd`` or ``OspSystemStructure.xml``."""
    p = Path(path)
    if p.suffix in (".ssp", ".ssd"):
        data = zipfile.ZipFile(p).read(SSD_FILE) if p.suffix == ".ssp" else p.read_bytes()
        root = ET.fromstring(data)
        de = root.find(_q("ssd", "DefaultExperiment"))
        el = root.find(f".//{_q('osp', 'FixedStepAlgorithm')}")
        if de is None or el is None:
            raise ValueError(f"{p}: no DefaultExperiment with an osp:FixedStepAlgorithm annotation")
        return float(de.get("startTime", 0.0)), float(de.get("stopTime")), float(el.get("baseStepSize"))
    root = ET.parse(p).getroot()

    def text(tag: str) -> str:
        el = root.find(f"{{{OSP_NS}}}{tag}")
        if el is None:
            raise ValueError(f"{p}: no {tag}")
        return el.text

    return float(text("StartTime")), float(text("EndTime")), float(text("BaseStepSize"))


def run_libcosim(path: Union[str, Path], stop_time: float, variables: Sequence[str],
                 output_interval: float | None = None):
    """Run an exported system in libcosim (libcosimpy) and record some variables.

    Parameters
    ----------
    path
        An exported ``.ssp`` archive or ``OspSystemStructure.xml``.
    stop_time
        End time [s]; the start time and the step are the file's.
    variables
        ``"component.variable"`` names (exact, no patterns), of any causality.
    output_interval
        Recording interval [s], a multiple of the base step; default: every step.

    Returns
    -------
    numpy.ndarray
        Structured array: ``time`` (libcosim's integer-nanosecond time / 1e9)
        and one column per variable, one row per recording point *after* t0
        (libcosim initializes on its first step, so there is no row at t0).

    Raises
    ------
    RuntimeError
        If libcosim cannot load the system or a step fails, with libcosim's
        last error message.
    """
    import numpy as np
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    p = Path(path)
    t0, _, h = exported_experiment(p)
    try:
        ex = CosimExecution.from_ssp_file(str(p)) if p.suffix == ".ssp" else \
            CosimExecution.from_osp_config_file(str(p))
    except AssertionError as exc:
        raise RuntimeError(f"libcosim cannot load {p}: {exc}") from None
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    readers: dict = {}
    try:
        columns: list[tuple[str, int, int, CosimVariableType]] = []
        problems = []
        cache: dict[str, dict[str, Any]] = {}
        for full in variables:
            comp, _, var = full.partition(".")
            if comp not in cache:
                idx = ex.slave_index_from_instance_name(comp)
                if idx is None or idx < 0:
                    problems.append(f"no simulator {comp!r}")
                    cache[comp] = {}
                    continue
                cache[comp] = {v.name.decode(): (idx, v) for v in ex.slave_variables(idx)}
            if var not in cache[comp]:
                problems.append(f"no variable {full!r}")
                continue
            idx, v = cache[comp][var]
            columns.append((full, idx, v.reference, CosimVariableType(v.type)))
        if problems:
            raise RuntimeError(f"{p}: " + "; ".join(problems))
        every = 1 if output_interval is None else max(1, round(output_interval / h))
        n_steps = round((stop_time - t0) / h)
        n_rows = n_steps // every
        kinds = {CosimVariableType.REAL: "f8", CosimVariableType.INTEGER: "i4", CosimVariableType.BOOLEAN: "?"}
        dtype = [("time", "f8")] + [(c[0], kinds.get(c[3], "f8")) for c in columns]
        data = np.zeros(n_rows, dtype=dtype)
        groups: dict[tuple[int, CosimVariableType], list[tuple[str, int]]] = {}
        for name, idx, ref, typ in columns:
            groups.setdefault((idx, typ), []).append((name, ref))
        readers.update({CosimVariableType.REAL: obs.last_real_values,
                        CosimVariableType.INTEGER: obs.last_integer_values,
                        CosimVariableType.BOOLEAN: obs.last_boolean_values})
        for r in range(n_rows):
            if not ex.step(every):
                raise RuntimeError(f"{p}: libcosim step failed before t = {(r + 1) * every * h!r} s: "
                                   f"{get_last_error_message()}")
            data["time"][r] = ex.status().current_time / 1e9
            for (idx, typ), items in groups.items():
                values = readers[typ](idx, [ref for _, ref in items])
                for (name, _), val in zip(items, values):
                    data[name][r] = val
    finally:
        # Free the execution now, even after an error: with a thread pool (OSP files)
        # its workers busy-wait until the execution is destroyed.
        readers.clear()
        del ex, obs
    return data


# --------------------------------------------------------------------------- entry points


def export_system(system: System, format: str, out_dir: Union[str, Path]) -> list[Path]:
    """Export a loaded system; return the files written (the main one first)."""
    if format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}; use one of {', '.join(FORMATS)}")
    if system.algorithm == "gauss-seidel" and format in ("ssp", "osp"):
        log.warning("%s: the scenario uses Gauss-Seidel; libcosim's fixedStep algorithm is Jacobi (one more step "
                    "of delay in the loop). Its results equal our master's with algorithm = 'jacobi'.",
                    system.location)
    if format == "ssp":
        return [write_ssp(system, out_dir)]
    if format == "osp":
        return write_osp(system, out_dir)
    return [write_container(system, out_dir)]
