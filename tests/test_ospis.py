"""Typed ports: the OSP-IS model descriptions of our FMUs, port connections in
our master, and group connections in the OSP export.

Oracles: the OSP schemas (``tests/osp/``, unmodified copies, validated with
lxml); the FMUs' own ``modelDescription.xml`` read with ElementTree from the
FMU archive (units, causalities), independently of :mod:`cosim.engine.ospis`;
the issue's list of expected port types; and, for the master, the same system
connected variable by variable.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from cosim.engine import ospis
from cosim.engine.errors import SystemDescriptionError
from cosim.engine.system import Component, System, resolve, validate

OSP_SCHEMAS = Path(__file__).resolve().parent / "osp"
XSD = OSP_SCHEMAS / "OspModelDescription-1.0.1.xsd"
MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
OSPMD = "https://open-simulation-platform.com/OspModelDescription/1.0.1"
Q = f"{{{OSPMD}}}"


def assert_one(problems: list[str], *parts: str) -> str:
    hits = [p for p in problems if all(part in p for part in parts)]
    assert len(hits) == 1, f"{parts} in {problems}"
    return hits[0]


def _fmu_variables(fmu: Path) -> dict[str, dict]:
    """name -> {causality, unit} from the FMU's modelDescription.xml (ElementTree, no fmpy)."""
    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    out = {}
    for sv in root.iter("ScalarVariable"):
        out[sv.get("name")] = {"causality": sv.get("causality"), "unit": sv[0].get("unit")}
    return out


def _groups(path: Path) -> dict[str, ET.Element]:
    root = ET.parse(path).getroot()
    return {g.get("name"): g for g in root.iter() if g.get("name") and g.tag not in (Q + "Unit",)}


def _members(el) -> list[tuple[str, str, str | None, str | None]]:
    """(group type, ref, unit, axis) of every variable of a group, in document order."""
    out = []
    for x in el:
        if x.tag == Q + "Variable":
            out.append((el.tag[len(Q):], x.get("ref"), x.get("unit"), x.get("axis")))
        else:
            out += _members(x)
    return out


# --------------------------------------------------------------------------- our FMUs' OSP model descriptions


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_has_a_valid_osp_model_description(fmu_dir, model):
    path = fmu_dir / f"{model}_OspModelDescription.xml"
    assert path.is_file(), f"the build writes {path.name} beside {model}.fmu"
    assert ospis.validate(path, XSD) == []
    # every member is a variable of the FMU, with the FMU's unit; a port is all inputs or all outputs
    fmu_vars = _fmu_variables(fmu_dir / f"{model}.fmu")
    root = ET.parse(path).getroot()
    defined = {u.get("name") for u in root.iter(Q + "Unit")}
    for name, el in _groups(path).items():
        members = _members(el)
        assert members, name
        causalities = {fmu_vars[ref]["causality"] for _, ref, _, _ in members}
        assert len(causalities) == 1 and causalities <= {"input", "output"}, (name, causalities)
        for _, ref, unit, _ in members:
            assert unit == fmu_vars[ref]["unit"] and unit in defined, (name, ref, unit)


def test_the_schema_rejects_what_libcosim_would_accept(fmu_dir, tmp_path):
    """Sensitivity of the XSD check: a Force of 4 variables and a bad axis are invalid."""
    text = (fmu_dir / "AuvPlant_OspModelDescription.xml").read_text()
    four = text.replace('<Variable ref="tau.X" unit="N" axis="x" />',
                        '<Variable ref="tau.X" unit="N" axis="x" />' * 4, 1)
    assert any("Variable" in p for p in ospis.validate(four.encode(), XSD))
    assert ospis.validate(text.replace('axis="x"', 'axis="q"', 1).encode(), XSD)


def _expected():
    f, t, lv, av, ld, ad, g = ("Force", "Torque", "LinearVelocity", "AngularVelocity", "LinearDisplacement",
                               "AngularDisplacement", "Generic")
    R = [(g, f"pose.R{i}{j}", "1", None) for i in (1, 2, 3) for j in (1, 2, 3)]
    pos = [(ld, f"pose.{c}", "m", c) for c in "xyz"]
    tau = [(f, "tau.X", "N", "x"), (t, "tau.M", "N.m", "y"), (t, "tau.N", "N.m", "z")]
    wave = [(f, f"wave.{c}", "N", a) for c, a in zip("XYZ", "xyz")] + \
           [(t, f"wave.{c}", "N.m", a) for c, a in zip("KMN", "xyz")]
    cur = [(lv, f"current.{c}", "m/s", c) for c in "xyz"]
    nu_act = [(lv, "nu.u", "m/s", "x"), (av, "nu.q", "rad/s", "y"), (av, "nu.r", "rad/s", "z")]
    ref = [(ld, f"ref.{c}", "m", c) for c in "xyz"]
    return {
        "AuvPlant": {"tau": tau, "wave": wave, "current": cur, "pose": R + pos,
                     "euler": [(ad, f"pose.{n}", "rad", a) for n, a in zip(("roll", "pitch", "yaw"), "xyz")],
                     "nu": [(lv, f"nu.{c}", "m/s", a) for c, a in zip("uvw", "xyz")]
                           + [(av, f"nu.{c}", "rad/s", a) for c, a in zip("pqr", "xyz")],
                     "nu.actuated": nu_act},
        "PpcController": {"pose": R + pos, "nu": nu_act, "ref": ref, "tau": tau,
                          "cmd": [(lv, "cmd.u_d", "m/s", "x"), (av, "cmd.q_d", "rad/s", "y"),
                                  (av, "cmd.r_d", "rad/s", "z")]},
        "OceanDisturbance": {"current": cur, "wave": wave},
        "ReferenceTrajectory": {"ref": ref},
        # actuator level: rpm and rad have no OSP-IS type, so commands and actuator states are Generic
        "Remus100Plant": {"cmd": _actuators("cmd"), "wave": wave, "current": cur, "pose": R + pos,
                          "euler": [(ad, f"pose.{n}", "rad", a) for n, a in zip(("roll", "pitch", "yaw"), "xyz")],
                          "nu": [(lv, f"nu.{c}", "m/s", a) for c, a in zip("uvw", "xyz")]
                                + [(av, f"nu.{c}", "rad/s", a) for c, a in zip("pqr", "xyz")],
                          "nu.actuated": nu_act,
                          "nu_r": [(lv, f"nu_r.{c}", "m/s", a) for c, a in zip("uvw", "xyz")],
                          "act": _actuators("act") + [(f, "act.X", "N", "x"), (t, "act.M", "N.m", "y"),
                                                      (t, "act.N", "N.m", "z")]},
        "WrenchAllocator": {"tau": tau, "nu": [(lv, f"nu.{c}", "m/s", a) for c, a in zip("uvw", "xyz")],
                            "cmd": _actuators("cmd"),
                            "alloc": [(f, "alloc.X", "N", "x"), (t, "alloc.M", "N.m", "y"), (t, "alloc.N", "N.m", "z")]},
        "LosPidController": {"pose": R + pos, "nu": nu_act, "ref": ref, "tau": tau},
    }


def _actuators(prefix: str) -> list:
    return [("Generic", f"{prefix}.n", "rpm", None), ("Generic", f"{prefix}.delta_r", "rad", None),
            ("Generic", f"{prefix}.delta_s", "rad", None)]


@pytest.mark.parametrize("model", MODELS)
def test_ports_have_the_types_units_and_axes_of_the_issue(fmu_dir, model):
    root = ET.parse(fmu_dir / f"{model}_OspModelDescription.xml").getroot()
    top = {el.get("name"): el for el in root.find(Q + "VariableGroups")}
    groups = {g.get("name"): g for g in root.iter() if g.get("name") and g.tag != Q + "Unit"}
    got = {n: _members(el) for n, el in top.items()}
    assert got == _expected()[model]
    # typed groups hold at most 3 variables; wrenches are a Generic of a Force and a Torque
    for el in groups.values():
        kind = el.tag[len(Q):]
        if kind in ospis.TYPED_GROUPS:
            assert 1 <= len(el) <= 3
    if "tau" in top:
        assert [c.tag[len(Q):] for c in top["tau"]] == ["Force", "Torque"]


def test_read_and_write_round_trip(fmu_dir):
    for model in MODELS:
        p = fmu_dir / f"{model}_OspModelDescription.xml"
        omd = ospis.read(p)
        assert ospis.to_xml(omd) == p.read_bytes()
        assert ospis.parse(ospis.to_xml(omd)).groups == omd.groups


def test_the_build_refreshes_a_stale_osp_model_description(fmu_dir, tmp_path):
    from cosim.build import build_one

    for f in ("AuvPlant.fmu", "AuvPlant_OspModelDescription.xml"):
        shutil.copy(fmu_dir / f, tmp_path / f)
    side = tmp_path / "AuvPlant_OspModelDescription.xml"
    good = side.read_bytes()
    side.write_bytes(good.replace(b'axis="y"', b'axis="z"'))
    assert not build_one("AuvPlant", tmp_path).built        # the FMU is up to date ...
    assert side.read_bytes() == good                         # ... and its ports are rewritten


# --------------------------------------------------------------------------- comparing groups (pure)


def _g(kind, name, *vs, groups=()):
    return ospis.VariableGroup(kind, name, tuple(ospis.GroupVariable(*v) for v in vs), tuple(groups))


def test_compare_reports_type_unit_and_axis_member_by_member():
    pos = _g("LinearDisplacement", "p", ("a", "m", "x"), ("b", "m", "y"))
    assert ospis.compare(pos, pos, "s", "d") == []
    assert ospis.compare(_g("Force", "f", ("a", "N", "x")), _g("Torque", "t", ("b", "N", "x")), "s", "d") == \
        ["s.f is a Force, d.t is a Torque"]
    (p,) = ospis.compare(pos, _g("LinearDisplacement", "q", ("a", "mm", "x"), ("b", "m", "y")), "s", "d")
    assert p == "member 1 of LinearDisplacement s.p -> d.q (s.a -> d.a): units differ: m vs mm"
    (p,) = ospis.compare(pos, _g("LinearDisplacement", "q", ("a", "m", "y"), ("b", "m", "y")), "s", "d")
    assert p.endswith("axes differ: x vs y")
    # nested Generic groups recurse; counts are compared at every level
    w1 = _g("Generic", "w", groups=(_g("Force", "w.f", ("X", "N", "x")), _g("Torque", "w.t", ("M", "N.m", "y"))))
    w2 = _g("Generic", "v", groups=(_g("Force", "v.f", ("X", "N", "x")), _g("Torque", "v.t", ("M", "N.m", "z"))))
    (p,) = ospis.compare(w1, w2, "s", "d")
    assert "member 1 of Torque s.w.t -> d.v.t (s.M -> d.M): axes differ: y vs z" == p
    w3 = _g("Generic", "u", groups=(_g("Force", "u.f", ("X", "N", "x")),))
    assert ospis.compare(w1, w3, "s", "d") == ["s.w has 2 nested groups (w.f, w.t), d.u has 1 (u.f)"]
    # a unit of the same name but another definition
    ps = ospis.compare(pos, pos, "s", "d", {"m": (0, 1, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.0)},
                       {"m": (0, 1, 0, 0, 0, 0, 0, 0, 0, 1e-3, 0.0)})
    assert len(ps) == 2 and all("unit 'm' is defined differently on the two sides (m^1 vs 0.001 m^1)" in p for p in ps)
    assert ospis.member_pairs(w1, w2) == [("X", "X"), ("M", "M")]


def test_writer_refuses_what_the_schema_forbids():
    with pytest.raises(ospis.OspError, match="holds 1 to 3 variables"):
        ospis.to_xml(ospis.OspModelDescription((_g("Force", "f", *[(f"v{i}", "N", "x") for i in range(4)]),)))
    with pytest.raises(ospis.OspError, match="unknown OSP-IS group type 'Position'"):
        ospis.to_xml(ospis.OspModelDescription((_g("Position", "p", ("a", "m", "x")),)))
    with pytest.raises(ospis.OspError, match="used twice"):
        ospis.parse(f'<OspModelDescription xmlns="{OSPMD}" version="1.0"><VariableGroups>'
                    '<Force name="a"><Variable ref="x"/></Force><Torque name="a"><Variable ref="y"/></Torque>'
                    '</VariableGroups></OspModelDescription>', "f.xml")


# --------------------------------------------------------------------------- port connections in our master



def toy(d, connections, **params) -> System:
    comps = [Component("src", "ToySource"), Component("gain", "ToyGain", params.get("gain", {})),
             Component("integ", "ToyIntegrator", params.get("integ", {}))]
    return System("toy", comps, connections, step=0.01, stop_time=1.0, fmu_dir=d)


def _sidecar(groups: str) -> str:
    return (f'<?xml version="1.0" encoding="utf-8"?>\n<OspModelDescription xmlns="{OSPMD}" version="1.0">\n'
            f'<VariableGroups>\n{groups}\n</VariableGroups>\n</OspModelDescription>\n')


#: Ports of the toy FMUs, written by hand (the toy FMUs declare no units; the
#: OSP model descriptions give them).
TOY_PORTS = {
    "ToySource": """
        <LinearDisplacement name="pos"><Variable ref="y" unit="m" axis="x"/></LinearDisplacement>
        <Force name="push"><Variable ref="y" unit="N" axis="x"/></Force>""",
    "ToyGain": """
        <Generic name="both">
          <LinearDisplacement name="both.u"><Variable ref="u" unit="m" axis="x"/></LinearDisplacement>
          <LinearDisplacement name="both.w"><Variable ref="w" unit="m" axis="x"/></LinearDisplacement>
        </Generic>
        <LinearDisplacement name="pos_u"><Variable ref="u" unit="m" axis="x"/></LinearDisplacement>
        <LinearDisplacement name="mm_u"><Variable ref="u" unit="mm" axis="x"/></LinearDisplacement>
        <LinearDisplacement name="y_u"><Variable ref="u" unit="m" axis="y"/></LinearDisplacement>
        <Torque name="turn_u"><Variable ref="u" unit="N" axis="x"/></Torque>
        <Force name="push_w"><Variable ref="w" unit="N" axis="x"/></Force>
        <LinearDisplacement name="out"><Variable ref="y" unit="m" axis="x"/></LinearDisplacement>""",
    "ToyIntegrator": """
        <LinearDisplacement name="state"><Variable ref="x" unit="m" axis="x"/></LinearDisplacement>
        <Generic name="state2">
          <LinearDisplacement name="state2.a"><Variable ref="x" unit="m" axis="x"/></LinearDisplacement>
          <LinearDisplacement name="state2.b"><Variable ref="x" unit="m" axis="x"/></LinearDisplacement>
        </Generic>""",
}


@pytest.fixture(scope="module")
def ported_fmu_dir(toy_fmu_dir, tmp_path_factory) -> Path:
    """The toy FMUs with hand-written ``<model>_OspModelDescription.xml`` beside them."""
    d = tmp_path_factory.mktemp("ported")
    for model, groups in TOY_PORTS.items():
        shutil.copy(toy_fmu_dir / f"{model}.fmu", d / f"{model}.fmu")
        (d / f"{model}_OspModelDescription.xml").write_text(_sidecar(groups))
    return d


def test_port_connection_expands_to_the_scalar_connections(ported_fmu_dir):
    from cosim.engine.master import run

    by_port = toy(ported_fmu_dir, ["integ.state2 -> gain.both", "gain.y -> integ.u"], gain={"k": -2.0})
    res = resolve(by_port)
    assert res.errors == []
    assert [str(rc) for rc in res.connections] == ["integ.x -> gain.u", "integ.x -> gain.w", "gain.y -> integ.u"]
    scalar = toy(ported_fmu_dir, ["integ.x -> gain.u", "integ.x -> gain.w", "gain.y -> integ.u"], gain={"k": -2.0})
    a, b = run(by_port.replace(stop_time=0.5)).data, run(scalar.replace(stop_time=0.5)).data
    assert all((a[n] == b[n]).all() for n in a.dtype.names)


def test_mismatched_port_connections_are_rejected_with_their_locations(ported_fmu_dir):
    from cosim.engine.master import run

    bad = ["src.push -> gain.turn_u",      # Force to Torque
           "src.pos -> gain.mm_u",         # m to mm
           "src.pos -> gain.y_u",          # x to y
           "integ.state -> gain.both",     # a typed group to a Generic of two
           "gain.both -> integ.state2",    # inputs as the source, outputs as the destination
           "src.pos -> gain.posu",         # a typo
           "src.y -> gain.pos_u"]          # a variable to a port
    s = toy(ported_fmu_dir, bad)
    probs = validate(s)
    assert_one(probs, "system 'toy': connections[0] 'src.push -> gain.turn_u': port mismatch:",
               "src.push is a Force, gain.turn_u is a Torque")
    assert_one(probs, "connections[1] 'src.pos -> gain.mm_u': port mismatch: member 1 of LinearDisplacement "
               "src.pos -> gain.mm_u (src.y -> gain.u): units differ: m vs mm",
               "connect ports whose members agree in type, unit and axis")
    assert_one(probs, "connections[2] 'src.pos -> gain.y_u': port mismatch:", "(src.y -> gain.u): axes differ: x vs y")
    assert_one(probs, "connections[3] 'integ.state -> gain.both'", "integ.state is a LinearDisplacement, "
               "gain.both is a Generic")
    assert_one(probs, "connections[4] 'gain.both -> integ.state2'", "port 'gain.both' has inputs (u, w)")
    assert_one(probs, "connections[4] 'gain.both -> integ.state2'", "port 'integ.state2' has outputs (x, x)")
    assert_one(probs, "connections[5] 'src.pos -> gain.posu'", "has no port or variable 'posu'",
               "did you mean 'pos_u'")
    assert_one(probs, "connections[6] 'src.y -> gain.pos_u'", "connects a port to the variable 'src.y'")
    # the master refuses to run it, with the same messages, before anything runs
    with pytest.raises(SystemDescriptionError) as info:
        run(s)
    assert [p for p in info.value.problems if "connections[" in p] == [p for p in probs if "connections[" in p]


def test_units_compare_by_definition_too(ported_fmu_dir, tmp_path):
    """The same unit name defined differently on the two sides (UnitDefinitions) is a mismatch."""
    for model in TOY_PORTS:
        shutil.copy(ported_fmu_dir / f"{model}.fmu", tmp_path / f"{model}.fmu")
        (tmp_path / f"{model}_OspModelDescription.xml").write_text(
            (ported_fmu_dir / f"{model}_OspModelDescription.xml").read_text())
    gain = (tmp_path / "ToyGain_OspModelDescription.xml").read_text().replace(
        "<VariableGroups>", '<UnitDefinitions><Unit name="m"><BaseUnit m="1" factor="0.001"/></Unit>'
                            '</UnitDefinitions><VariableGroups>')
    (tmp_path / "ToyGain_OspModelDescription.xml").write_text(gain)
    src = (tmp_path / "ToySource_OspModelDescription.xml").read_text().replace(
        "<VariableGroups>", '<UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>'
                            '<VariableGroups>')
    (tmp_path / "ToySource_OspModelDescription.xml").write_text(src)
    (p,) = [p for p in validate(toy(tmp_path, ["src.pos -> gain.pos_u"])) if "connections[" in p]
    assert "unit 'm' is defined differently on the two sides (m^1 vs 0.001 m^1)" in p


def test_no_ports_without_an_osp_model_description(toy_fmu_dir):
    probs = validate(toy(toy_fmu_dir, ["src.pos -> gain.pos_u"]))
    assert_one(probs, "connections[0] 'src.pos -> gain.pos_u'", "source component 'src' has no variable 'pos'",
               "no ports: no ToySource_OspModelDescription.xml beside")


# --------------------------------------------------------------------------- group connections in the export


def test_the_export_refuses_a_mismatched_port_connection(ported_fmu_dir, tmp_path):
    from cosim.engine.export import write_osp, write_ssp

    s = toy(ported_fmu_dir, ["src.pos -> gain.mm_u", "src.push -> gain.turn_u"])
    for write in (write_osp, write_ssp):
        with pytest.raises(SystemDescriptionError) as info:
            write(s, tmp_path / write.__name__)
        problems = info.value.problems
        assert_one(problems, "connections[0] 'src.pos -> gain.mm_u': port mismatch", "units differ: m vs mm")
        assert_one(problems, "connections[1] 'src.push -> gain.turn_u': port mismatch",
                   "src.push is a Force, gain.turn_u is a Torque")
        assert not (tmp_path / write.__name__).exists() or not any((tmp_path / write.__name__).iterdir())


def test_the_export_writes_no_group_connection_whose_units_differ(ported_fmu_dir, tmp_path):
    """Scalar connections between groups that do not match stay scalar in the OSP file."""
    from cosim.engine.export import group_connections, write_osp

    q = lambda t: f"{{http://opensimulationplatform.com/MSMI/OSPSystemStructure}}{t}"  # noqa: E731
    # src.y -> gain.u: src offers pos (m, x) and push (N, x); gain.u is in pos_u and both.u (m, x),
    # mm_u (mm), y_u (axis y), turn_u (a Torque): only pos_u and both.u match. integ.x -> gain.w:
    # state (m, x) matches both.w, not push_w (a Force in N).
    s = toy(ported_fmu_dir, ["src.y -> gain.u", "integ.x -> gain.w", "gain.y -> integ.u"])
    groups, scalars = group_connections(resolve(s))
    assert [str(g) for g in groups] == ["src.pos -> gain.both.u", "integ.state -> gain.both.w"]
    assert [str(rc) for rc in scalars] == ["gain.y -> integ.u"]
    root = ET.parse(write_osp(s, tmp_path / "a")[0]).getroot()
    assert [(v[0].get("name"), v[1].get("name")) for v in root.iter(q("VariableGroupConnection"))] == \
        [("pos", "both.u"), ("state", "both.w")]
    # with only mismatched ports left on gain, the same wiring is written scalar by scalar
    d = tmp_path / "nomatch"
    d.mkdir()
    for model in TOY_PORTS:
        shutil.copy(ported_fmu_dir / f"{model}.fmu", d / f"{model}.fmu")
        shutil.copy(ported_fmu_dir / f"{model}_OspModelDescription.xml", d / f"{model}_OspModelDescription.xml")
    (d / "ToyGain_OspModelDescription.xml").write_text(_sidecar("""
        <LinearDisplacement name="mm_u"><Variable ref="u" unit="mm" axis="x"/></LinearDisplacement>
        <LinearDisplacement name="y_u"><Variable ref="u" unit="m" axis="y"/></LinearDisplacement>
        <Torque name="turn_u"><Variable ref="u" unit="N" axis="x"/></Torque>
        <Force name="push_w"><Variable ref="w" unit="N" axis="x"/></Force>"""))
    root = ET.parse(write_osp(toy(d, s.connections), tmp_path / "b")[0]).getroot()
    assert not list(root.iter(q("VariableGroupConnection")))
    assert len(list(root.iter(q("VariableConnection")))) == 3


def test_readme_ports_table_matches_the_port_tables():
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, str(root / "scripts" / "contract_table.py"), "--ports"], check=True,
                         capture_output=True, text=True).stdout
    block = (root / "README.md").read_text().split("<!-- ports:begin -->\n", 1)[1].split("<!-- ports:end -->")[0]
    assert block.strip() == out.strip(), "README ports table is stale: paste scripts/contract_table.py --ports"
