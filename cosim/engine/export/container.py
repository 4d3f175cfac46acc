"""The whole system as one FMI 2.0 co-simulation FMU (fmu-manipulation-toolbox's container)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Union

from .. import ospis
from ..system import Resolution, System
from .common import _parameters, _resolved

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
      after the other in our master's :func:`cosim.engine.master.execution_order`,
      each with the outputs just computed: Gauss-Seidel in the same order.
      Otherwise they step in parallel from the values of the previous step
      (Jacobi);
    - every scenario parameter is a start value of its embedded FMU
      (``container.txt``, set before ``fmi2EnterInitializationMode``), written
      with :func:`repr`, so the values are the scenario's to the last bit;
    - the embedded FMUs leave initialization mode in our master's
      :func:`cosim.engine.master.initialization_order` (sources before the FMUs
      whose outputs depend on them, from ``ModelStructure``), so the
      controller sees the plant's real initial pose.  The toolbox's own order
      ignores feedthrough and cuts the plant-controller loop before the first
      FMU of the configuration; in sequential mode that is the controller,
      which would then see zeros and refuse to start (condition a of Sec.
      IV-A);
    - every output of every component is a container output named
      ``<component>.<variable>``, the column names of :class:`cosim.engine.master.Result`.

    Right after initialization the container's runtime sets every embedded
    FMU's inputs and reads its outputs without ``fmi2DoStep``; the project's
    controller (direct feedthrough) answers with the law on those inputs at
    the current communication point, so this is harmless.

    Beside the container, :func:`container_ports` writes its own OSP model
    description: the components' output ports as the container's ports.

    Returns
    -------
    Path
        The container FMU.
    """
    from fmu_manipulation_toolbox.container import FMUContainer

    from ..master import execution_order, initialization_order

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
    container_ports(res, target)
    return target


def _renamed(g: "ospis.VariableGroup", comp: str) -> "ospis.VariableGroup":
    return ospis.VariableGroup(g.type, f"{comp}.{g.name}",
                               tuple(ospis.GroupVariable(f"{comp}.{v.ref}", v.unit, v.axis) for v in g.variables),
                               tuple(_renamed(x, comp) for x in g.groups))


def container_ports(res: Resolution, fmu: Path) -> Path | None:
    """Write the container's own OSP model description beside it; return it (None if no ports).

    The container's variables are the components' outputs, named
    ``<component>.<variable>``; so its ports are every component's output
    ports, renamed ``<component>.<port>`` (members ``<component>.<variable>``),
    with units (the container's model description has none) and the unit
    definitions of the components' files.
    """
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    names = {v.name for v in md.modelVariables if v.causality == "output"}
    groups, units = [], {}
    for c in res.system.components:
        omd = res.ports.get(c.name)
        if omd is None:
            continue
        for g in omd.groups:
            e = ospis.effective(g, res.variables[c.name])
            if all(f"{c.name}.{v.ref}" in names for v in e.flat()):
                groups.append(_renamed(e, c.name))
                for v in e.flat():
                    sig = omd.units.get(v.unit) if v.unit else None
                    if v.unit and sig is None:
                        sig = ospis.unit_signature(res.descriptions[c.name].unitDefinitions, v.unit)
                    if v.unit and sig is not None:
                        units.setdefault(v.unit, sig)
    if not groups:
        return None
    return ospis.write(ospis.OspModelDescription(tuple(groups), units),
                       fmu.parent / ospis.sidecar_name(md.modelName))
