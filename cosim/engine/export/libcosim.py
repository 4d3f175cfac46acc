"""Running an exported system in libcosim (libcosimpy)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Sequence, Union

from .common import OSP_NS, SSD_FILE, _q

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
