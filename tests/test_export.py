"""Tests of :mod:`cosim.export`: what the SSP, OSP and container files say.

Oracle: the files are read back independently (ElementTree with the formats'
own namespaces, fmpy's SSP reader, pyssp-standard) and compared with the
scenario and its resolved connections; the SSD is validated against the SSP
1.0 XSDs (lxml) and, independently, by pyssp-standard (XSD 1.1).  Whether
third-party engines *run* the exports the same way is tests/test_third_party.py.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from cosim import cli
from cosim.engine.export import (NS, OSP_NS, exported_experiment, format_value, osp_document, ssd_document,
                          step_nanoseconds, validate_ssd, write_container, write_osp, write_ssp)
from cosim.engine.master import execution_order, initialization_order
from cosim.engine.system import load_system, resolve

PAPER = Path(__file__).resolve().parent.parent / "cosim" / "scenarios" / "paper.toml"
#: Unmodified copies of the OSP schemas (open-simulation-platform/osp-validator, MPL 2.0).
OSP_SCHEMAS = Path(__file__).resolve().parent / "osp"


@pytest.fixture(scope="module")
def paper(fmu_dir):
    return load_system(PAPER, fmu_dir=fmu_dir)


@pytest.fixture(scope="module")
def resolved(paper):
    return resolve(paper)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _typed(text: str, vtype: str):
    if vtype == "Real":
        return float(text)
    if vtype in ("Integer", "Enumeration"):
        return int(text)
    if vtype == "Boolean":
        assert text in ("true", "false")
        return text == "true"
    return text


def _expected_parameters(system, res):
    """{(component, name): (FMI type, value as typed)} of every scenario parameter."""
    out = {}
    for c in system.components:
        for name, value in c.parameters.items():
            v = res.variables[c.name][name]
            out[(c.name, name)] = (v.type, float(value) if v.type == "Real" else value)
    return out


# --------------------------------------------------------------------------- values


def test_values_round_trip_exactly():
    for x in (0.06283185307179587, 0.47123889803846897, -65.0, 1e-300, 2.0 ** -1074, 0.1 + 0.2):
        assert float(format_value(x, "Real")) == x
    assert format_value(3, "Real") == "3.0"
    assert format_value(True, "Boolean") == "true" and format_value(False, "Boolean") == "false"
    assert format_value(7, "Integer") == "7"
    with pytest.raises(ValueError, match="finite"):
        format_value(math.nan, "Real")


def test_step_must_be_whole_nanoseconds():
    assert step_nanoseconds(0.001) == 1_000_000
    assert step_nanoseconds(2.5e-4) == 250_000
    with pytest.raises(ValueError, match="whole number of nanoseconds"):
        step_nanoseconds(1e-3 / 3)


# --------------------------------------------------------------------------- SSP


@pytest.fixture(scope="module")
def ssp(paper, tmp_path_factory):
    return write_ssp(paper, tmp_path_factory.mktemp("ssp"))


def test_ssp_archive_holds_the_ssd_the_very_fmus_and_their_ports(ssp, paper, resolved):
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        sidecars = {f"{Path(p).stem}_OspModelDescription.xml": Path(p).parent for p in resolved.fmus.values()}
        assert names == ({"SystemStructure.ssd"} | {f"resources/{Path(p).name}" for p in resolved.fmus.values()}
                         | {f"resources/{n}" for n in sidecars})
        for comp, path in resolved.fmus.items():
            assert z.read(f"resources/{Path(path).name}") == Path(path).read_bytes(), comp
        for n, d in sidecars.items():
            assert z.read(f"resources/{n}") == (d / n).read_bytes(), n


def test_ssd_is_valid_ssp_1_0(ssp):
    assert validate_ssd(ssp) == []


def test_ssd_is_valid_for_pyssp_standard(ssp, tmp_path):
    from pyssp_standard.ssd import SSD

    with zipfile.ZipFile(ssp) as z:
        z.extract("SystemStructure.ssd", tmp_path)
    with SSD(tmp_path / "SystemStructure.ssd") as ssd:
        ssd.__check_compliance__()          # raises on any violation (xmlschema, XSD 1.1)
        assert ssd.name == "paper" and ssd.version == "1.0"


def test_validate_ssd_reports_violations(ssp):
    bad = zipfile.ZipFile(ssp).read("SystemStructure.ssd").replace(b'kind="input"', b'kind="sideways"', 1)
    problems = validate_ssd(bad)
    assert problems and any("kind" in p for p in problems)


def test_ssd_says_everything_the_scenario_says(ssp, paper, resolved):
    root = ET.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
    system = root.find(_q("ssd", "System"))
    comps = {e.get("name"): e for e in system.find(_q("ssd", "Elements"))}
    assert set(comps) == set(paper.component_names)
    # connections: the resolved scalar connections, each once
    got = sorted((c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                 for c in system.find(_q("ssd", "Connections")))
    want = sorted((rc.src, rc.src_var.name, rc.dst, rc.dst_var.name) for rc in resolved.connections)
    assert got == want and len(got) == 30
    # every connection end is a connector of the right kind and type
    units = {u.get("name") for u in root.find(_q("ssd", "Units"))}
    for name, el in comps.items():
        conns = {c.get("name"): c for c in el.find(_q("ssd", "Connectors"))}
        for v in resolved.descriptions[name].modelVariables:
            if v.causality in ("input", "output", "parameter"):
                c = conns.pop(v.name)
                assert c.get("kind") == v.causality
                t = c[0]
                assert t.tag == _q("ssc", v.type if v.type != "Enumeration" else "Integer")
                assert t.get("unit") == (v.unit if v.type == "Real" else None)
                if t.get("unit"):
                    assert t.get("unit") in units
        assert not conns, f"{name}: connectors of no variable: {sorted(conns)}"
    # parameter bindings: every scenario parameter, with its exact value and type
    found = {}
    for name, el in comps.items():
        for p in el.iter(_q("ssv", "Parameter")):
            (val,) = list(p)
            vtype = val.tag.split("}")[1]
            found[(name, p.get("name"))] = (vtype, _typed(val.get("value"), vtype))
    want_p = {k: ("Integer" if t == "Enumeration" else t, v)
              for k, (t, v) in _expected_parameters(paper, resolved).items()}
    assert found == want_p
    assert found[("controller", "rho_o_0")] == ("Real", 0.8) and found[("controller", "strict")] == ("Boolean", False)
    assert found[("reference", "axial_speed")] == ("Real", 0.47123889803846897)   # FMU start: 0.471238898038469


def test_ssd_experiment_and_step_annotations(ssp, paper):
    root = ET.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
    de = root.find(_q("ssd", "DefaultExperiment"))
    assert float(de.get("startTime")) == paper.start_time and float(de.get("stopTime")) == paper.stop_time
    (osp,) = [a for a in de.iter(_q("ssc", "Annotation")) if a.get("type") == "com.opensimulationplatform"]
    fixed = osp.find(f"{_q('osp', 'Algorithm')}/{_q('osp', 'FixedStepAlgorithm')}")
    assert float(fixed.get("baseStepSize")) == paper.step and fixed.get("numWorkerThreads") == "0"
    system = root.find(_q("ssd", "System"))
    (oms,) = [a for a in system.find(_q("ssd", "Annotations")) if a.get("type") == "org.openmodelica"]
    master = oms.find(f"{_q('oms', 'Annotations')}/{_q('oms', 'SimulationInformation')}/{_q('oms', 'FixedStepMaster')}")
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == paper.step
    (ours,) = [a for a in system.find(_q("ssd", "Annotations")) if a.get("type") == "org.auv-ppc-cosim"]
    m = ours.find(_q("cosim", "Master"))
    assert m.get("algorithm") == "gauss-seidel" and m.get("order").split() == list(paper.order)
    assert exported_experiment(ssp) == (0.0, 200.0, 0.001)
    # libcosim's parser matches these prefixes literally
    text = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    for tag in ("<ssd:System ", "<ssc:Annotation ", "<osp:Algorithm>", "<osp:FixedStepAlgorithm ",
                "<ssv:ParameterSet ", "<ssd:ParameterValues>"):
        assert tag in text, tag


def test_fmpy_reads_the_ssd(ssp):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp), validate=True)
    assert ssd.system.name == "paper" and len(ssd.system.connections) == 30
    assert sorted(e.source for e in ssd.system.elements) == sorted(
        f"resources/{m}.fmu" for m in ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory"))


# --------------------------------------------------------------------------- OSP


def test_osp_says_everything_the_scenario_says(paper, resolved, tmp_path):
    paths = write_osp(paper, tmp_path)
    xml = paths[0]
    assert xml.name == "OspSystemStructure.xml"
    fmus = {Path(p).name: Path(p) for p in resolved.fmus.values()}
    sidecars = {f"{p.stem}_OspModelDescription.xml": p.parent / f"{p.stem}_OspModelDescription.xml"
                for p in fmus.values()}
    assert sorted(p.name for p in paths[1:]) == sorted([*fmus, *sidecars])
    for p in paths[1:]:
        assert p.read_bytes() == {**fmus, **sidecars}[p.name].read_bytes()
    root = ET.parse(xml).getroot()
    o = lambda tag: f"{{{OSP_NS}}}{tag}"  # noqa: E731
    assert root.tag == o("OspSystemStructure") and root.get("version") == "0.1"
    assert float(root.find(o("BaseStepSize")).text) == paper.step
    assert float(root.find(o("StartTime")).text) == 0.0 and float(root.find(o("EndTime")).text) == 200.0
    assert root.find(o("Algorithm")).text == "fixedStep"
    sims = {s.get("name"): s for s in root.find(o("Simulators"))}
    assert set(sims) == set(paper.component_names)
    found = {}
    for name, s in sims.items():
        assert (tmp_path / s.get("source")).is_file() and float(s.get("stepSize")) == paper.step
        for iv in s.iter(o("InitialValue")):
            (val,) = list(iv)
            vtype = val.tag.split("}")[1]
            found[(name, iv.get("variable"))] = (vtype, _typed(val.get("value"), vtype))
    assert found == {k: ("Integer" if t == "Enumeration" else t, v)
                     for k, (t, v) in _expected_parameters(paper, resolved).items()}
    # connections: group connections expanded as libcosim expands them, plus the scalar ones,
    # are exactly the resolved scalar connections
    models = {s.get("name"): Path(s.get("source")).stem for s in sims.values()}
    got = []
    for vc in root.find(o("Connections")):
        (a_sim, a), (b_sim, b) = [(v.get("simulator"), v.get("name")) for v in vc]
        if vc.tag == o("VariableConnection"):
            got.append((a_sim, a, b_sim, b))
        else:
            assert vc.tag == o("VariableGroupConnection")
            ma = _libcosim_group_variables(tmp_path / f"{models[a_sim]}_OspModelDescription.xml", a)
            mb = _libcosim_group_variables(tmp_path / f"{models[b_sim]}_OspModelDescription.xml", b)
            assert len(ma) == len(mb) > 0
            got += [(a_sim, x, b_sim, y) for x, y in zip(ma, mb)]
    assert sorted(got) == sorted((rc.src, rc.src_var.name, rc.dst, rc.dst_var.name) for rc in resolved.connections)
    assert len(got) == len(set(got)) == 30
    assert exported_experiment(xml) == (0.0, 200.0, 0.001)


OSPMD = "{https://open-simulation-platform.com/OspModelDescription/1.0.1}"


def _libcosim_group_variables(sidecar: Path, name: str) -> list[str]:
    """The variables libcosim connects for group ``name`` (its ``connect_variable_groups``):
    nested groups first, pairwise, then the group's own Variables, by position."""
    root = ET.parse(sidecar).getroot()
    (el,) = [g for g in root.iter() if g.get("name") == name and g.tag != OSPMD + "Variable"]

    def rec(g) -> list[str]:
        nested = [x for x in g if x.tag != OSPMD + "Variable"]
        own = [x.get("ref") for x in g if x.tag == OSPMD + "Variable"]
        return [v for x in nested for v in rec(x)] + own
    return rec(el)


def test_osp_export_connects_the_paper_scenario_by_groups(paper, tmp_path):
    xml = write_osp(paper, tmp_path)[0]
    root = ET.parse(xml).getroot()
    o = lambda tag: f"{{{OSP_NS}}}{tag}"  # noqa: E731
    conns = root.find(o("Connections"))
    groups = sorted(tuple(f"{v.get('simulator')}.{v.get('name')}" for v in vc)
                    for vc in conns.iter(o("VariableGroupConnection")))
    assert groups == sorted([("plant.pose", "controller.pose"), ("plant.nu.actuated", "controller.nu"),
                             ("reference.ref", "controller.ref"), ("controller.tau", "plant.tau"),
                             ("disturbance.wave", "plant.wave"), ("disturbance.current", "plant.current")])
    assert not list(conns.iter(o("VariableConnection")))
    # the scalar export of the same system: 30 VariableConnections, no group
    flat = ET.fromstring(ET.tostring(osp_document(paper, groups=False).getroot()))
    assert len(list(flat.iter(o("VariableConnection")))) == 30
    assert not list(flat.iter(o("VariableGroupConnection")))


def test_osp_export_is_valid_against_the_osp_schema(paper, tmp_path):
    from cosim.engine.export import validate_osp

    xml = write_osp(paper, tmp_path)[0]
    assert validate_osp(xml, OSP_SCHEMAS / "OspSystemStructure.xsd") == []
    bad = tmp_path / "bad.xml"
    bad.write_bytes(xml.read_bytes().replace(b"<VariableGroup ", b"<VariableGrup ", 1))
    assert validate_osp(bad, OSP_SCHEMAS / "OspSystemStructure.xsd")


def test_osp_extra_initial_values(paper):
    tree = osp_document(paper, initial_values={"controller": {"pose.x": -65.0}})
    root = ET.fromstring(ET.tostring(tree.getroot()))      # as written: in the OSP namespace
    ctrl = next(s for s in root.iter(f"{{{OSP_NS}}}Simulator") if s.get("name") == "controller")
    ivs = {iv.get("variable"): iv[0].get("value") for iv in ctrl.iter(f"{{{OSP_NS}}}InitialValue")}
    assert ivs["pose.x"] == "-65.0" and ivs["rho_o_0"] == "0.8"


def test_ssd_of_an_overridden_scenario(paper):
    s = load_system(PAPER, {"controller.rho_o_0": 0.85, "disturbance.seed": 7}, fmu_dir=paper.fmu_dir)
    root = ssd_document(s).getroot()
    vals = {p.get("name"): p[0].get("value") for p in root.iter(_q("ssv", "Parameter"))}
    assert vals["rho_o_0"] == "0.85" and vals["seed"] == "7"


# --------------------------------------------------------------------------- container (build only)


def _container_txt(fmu: Path) -> list[str]:
    return zipfile.ZipFile(fmu).read("resources/container.txt").decode().splitlines()


def _section(lines: list[str], header: str) -> list[str]:
    i = lines.index(header)
    return lines[i + 1:]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_container_structure(paper, resolved, tmp_path, algorithm):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    system = paper.replace(algorithm=algorithm)
    fmu = write_container(system, tmp_path)
    assert fmu == tmp_path / "paper.fmu"
    assert validate_fmu(str(fmu)) == []
    lines = _container_txt(fmu)
    flags = _section(lines, "# Container flags <MT> <Profiling> <Sequential>")[0].split()
    assert flags == ["0", "0", "1" if algorithm == "gauss-seidel" else "0"]
    assert float(_section(lines, "# Internal time step in seconds")[0]) == 0.001
    # embedded FMUs, in stepping order; initialization in our master's order
    n = int(_section(lines, "# NB of embedded FMU's")[0].split()[0])
    embedded = [ln.split()[0] for ln in _section(lines, "# NB of embedded FMU's")[1:1 + 3 * n:3]]
    model = {c.name: f"{Path(resolved.fmus[c.name]).stem}.fmu" for c in paper.components}
    order = execution_order(resolved) if algorithm == "gauss-seidel" else paper.component_names
    assert embedded == [model[c] for c in order]
    init = [int(i) for i in _section(lines, "# Initialization order of the embedded FMU's")[0].split()]
    assert [embedded[i] for i in init] == [model[c] for c in initialization_order(resolved)]
    assert [embedded[i] for i in init][-1] == "PpcController.fmu"      # after the plant and the reference
    # every scenario parameter is a start value of its FMU, exactly
    md = {c.name: {v.name: v for v in resolved.descriptions[c.name].modelVariables} for c in paper.components}
    for c in paper.components:
        by_vr = {}
        for kind in ("real64", "integer32", "boolean"):
            head = f"# Start values of {model[c.name]} - {kind}: <FMU_VR> <DIM> <RESET> <VALUE>"
            body = _section(lines, head)
            count = int(body[0].split()[0])
            for ln in body[1:1 + count]:
                vr, _dim, _reset, value = ln.split()
                by_vr[int(vr)] = value
        for name, value in c.parameters.items():
            v = md[c.name][name]
            text = by_vr[v.valueReference]
            got = {"Real": float, "Integer": int}.get(v.type, lambda s: s in ("1", "true"))(text)
            assert got == value, (c.name, name, text)
    # outputs named like our Result columns
    cmd = read_model_description(str(fmu))
    outs = {v.name for v in cmd.modelVariables if v.causality == "output"}
    assert outs == {f"{c.name}.{v.name}" for c in paper.components
                    for v in resolved.descriptions[c.name].modelVariables if v.causality == "output"}
    assert float(cmd.defaultExperiment.stopTime) == 200.0 and float(cmd.defaultExperiment.stepSize) == 0.001
    # its own ports beside it: the components' output ports, renamed like its variables
    from cosim.engine import ospis

    side = tmp_path / f"{cmd.modelName}_OspModelDescription.xml"
    assert ospis.validate(side, OSP_SCHEMAS / "OspModelDescription-1.0.1.xsd") == []
    omd = ospis.read(side)
    assert sorted(g.name for g in omd.groups) == sorted(
        ["plant.pose", "plant.euler", "plant.nu", "plant.nu.actuated", "controller.tau", "controller.cmd",
         "disturbance.wave", "disturbance.current", "reference.ref"])
    assert all(v.ref in outs and v.unit for g in omd.groups for v in g.flat())
    pose = omd.group("plant.pose.position")
    assert [(v.ref, v.unit, v.axis) for v in pose.variables] == [(f"plant.pose.{c}", "m", c) for c in "xyz"]


# --------------------------------------------------------------------------- command line


def test_cli_export(tmp_path, fmu_dir, capsys, monkeypatch):
    monkeypatch.setenv("COSIM_FMU_DIR", str(fmu_dir))
    assert cli.main(["export", str(PAPER), "--format", "ssp", "--out", str(tmp_path / "s")]) == 0
    assert capsys.readouterr().out.split() == [str(tmp_path / "s" / "paper.ssp")]
    assert cli.main(["export", str(PAPER), "--format", "osp", "--out", str(tmp_path / "o")]) == 0
    printed = capsys.readouterr().out.split()
    assert printed[0] == str(tmp_path / "o" / "OspSystemStructure.xml") and len(printed) == 9   # + 4 FMUs, 4 ports
    assert validate_ssd(tmp_path / "s" / "paper.ssp") == []


def test_unknown_format_is_refused(paper, tmp_path):
    from cosim.build.project import export

    with pytest.raises(ValueError, match=re.escape("use one of ssp, osp, container")):
        export(paper, "fmi3", tmp_path)
