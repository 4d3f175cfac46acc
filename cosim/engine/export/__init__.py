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
from pathlib import Path
from typing import Union

from ..errors import SystemDescriptionError
from ..system import System
from .common import (FMU_MIME, FORMATS, LIBCOSIM_WORKER_THREADS, NS, OSP_FILE, OSP_NS, PARAMETER_SET_MIME, SSD_FILE,
                     copy_sidecars, format_value, sidecars, step_nanoseconds)
from .container import write_container
from .libcosim import exported_experiment, run_libcosim
from .osp import GroupConnection, group_connections, osp_document, validate_osp, write_osp
from .ssp import ssd_document, ssp_schema_dir, validate_ssd, write_ssp

__all__ = [
    "FORMATS", "NS", "OSP_NS", "export_system", "write_ssp", "write_osp", "write_container",
    "ssd_document", "osp_document", "validate_ssd", "validate_osp", "ssp_schema_dir", "format_value",
    "step_nanoseconds", "exported_experiment", "run_libcosim", "group_connections", "sidecars",
    "copy_sidecars", "GroupConnection",
]

log = logging.getLogger(__name__)

def export_system(system: System, format: str, out_dir: Union[str, Path]) -> list[Path]:
    """Export a loaded system; return the files written (the main one first)."""
    if format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}; use one of {', '.join(FORMATS)}")
    rated = [c.name for c in system.components if c.step is not None]
    if rated:
        # refused rather than exported at the system step, which would give other results
        raise SystemDescriptionError([f"{system.location}: [components.{rated[0]}] step: per-component steps "
                                      f"are not exported yet ({', '.join(rated)}); remove them to export"])
    if system.algorithm == "gauss-seidel" and format in ("ssp", "osp"):
        log.warning("%s: the scenario uses Gauss-Seidel; libcosim's fixedStep algorithm is Jacobi (one more step "
                    "of delay in the loop). Its results equal our master's with algorithm = 'jacobi'.",
                    system.location)
    if format == "ssp":
        return [write_ssp(system, out_dir)]
    if format == "osp":
        return write_osp(system, out_dir)
    return [write_container(system, out_dir)]
