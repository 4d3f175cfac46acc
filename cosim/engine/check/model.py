"""What the checker knows of an FMU before running it: the archive, its
extraction and its model description (FMI 2.0.4 §2.2), read with fmpy.

Used on both sides of the process boundary: the parent reads the model once
(static checks, applicability of the dynamic ones); each child reads it again
from the extracted directory (cheap: about 10 ms).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional

from ..fmi import FmuUnreadable, extract, read_description

__all__ = ["FmuUnreadable", "Model", "read_model", "Options"]


@dataclass(frozen=True)
class Options:
    """How the dynamic checks run (all times in s).

    Parameters
    ----------
    stop_time, step
        The experiment of every run: ``None`` takes the FMU's
        DefaultExperiment (our choice: shortened to ``max_steps`` steps; a
        missing step is ``(stop - start) / 500``).
    inputs
        Optional CSV (``time`` column, then input names): inputs applied at
        every communication point, interpolated linearly for Real inputs and
        held for Integer/Boolean ones (FMI cross-check convention).
    ref
        Optional ``<Model>_ref.csv``; with ``<Model>_ref.opt`` beside it (or
        the experiment above) it enables ``crosscheck.reference``.
    parameters
        ``(name, value)`` pairs (or a mapping) set in initialization mode of
        every run, before the inputs (CLI ``--set NAME=VALUE``); each name
        must be a parameter of every FMU checked, each value of its type
        (Boolean: true/false/1/0).  Default: none, start values only.
    timeout
        Wall-clock limit of one child process [s] (our choice: 120 s).
    jobs
        Child processes run at the same time (our choice: 2).
    max_steps
        Largest number of steps of a default experiment (our choice: 2000).
    lifecycles, warmup
        ``memory.lifecycles``: measured and warm-up lifecycles (our choice:
        40 and 5).
    memory_kb_per_lifecycle
        Allowed RSS growth per lifecycle [kB] (our choice: 64 kB; pythonfmu
        0.7.0 itself leaks 13-25 kB per fmi2Instantiate).
    """

    stop_time: Optional[float] = None
    step: Optional[float] = None
    inputs: Optional[str] = None
    ref: Optional[str] = None
    timeout: float = 120.0
    jobs: int = 2
    max_steps: int = 2000
    lifecycles: int = 40
    warmup: int = 5
    memory_kb_per_lifecycle: float = 64.0
    parameters: tuple = ()

    def __post_init__(self):
        p = self.parameters
        pairs = p.items() if isinstance(p, Mapping) else p
        object.__setattr__(self, "parameters", tuple((str(k), v) for k, v in pairs))

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["parameters"] = [list(kv) for kv in self.parameters]
        return d


@dataclass
class Model:
    """An FMI 2.0 co-simulation FMU, extracted, with its model description.

    Attributes
    ----------
    md
        fmpy's ``ModelDescription``.
    flags
        The CoSimulation capability flags (FMI 2.0.4 §4.3.1) as Python values,
        with their defaults when absent.
    """

    path: Path
    unzip_dir: Path
    md: Any
    flags: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.md.modelName

    @property
    def identifier(self) -> str:
        return self.md.coSimulation.modelIdentifier

    def variables(self, causality: str | None = None, types: tuple[str, ...] | None = None) -> list:
        return [v for v in self.md.modelVariables
                if (causality is None or v.causality == causality) and (types is None or v.type in types)]

    @property
    def inputs(self) -> list:
        return self.variables("input", ("Real", "Integer", "Boolean", "Enumeration"))

    @property
    def outputs(self) -> list:
        """Outputs the checker records (String outputs are not compared)."""
        return self.variables("output", ("Real", "Integer", "Boolean", "Enumeration"))

    @property
    def is_pythonfmu(self) -> bool:
        return (self.md.generationTool or "").startswith("PythonFMU")

    def experiment(self, opts: Options) -> tuple[float, float, float, str]:
        """``(start, stop, step, note)`` of the runs; the note says what was chosen and why."""
        de = self.md.defaultExperiment
        start = float(de.startTime) if de is not None and de.startTime is not None else 0.0
        notes = []
        stop = opts.stop_time
        step = opts.step
        if stop is None:
            stop = float(de.stopTime) if de is not None and de.stopTime is not None else start + 1.0
        if step is None:
            step = float(de.stepSize) if de is not None and de.stepSize is not None else (stop - start) / 500.0
        if not (step > 0.0) or not (stop > start):
            raise FmuUnreadable(f"{self.path}: the experiment [{start}, {stop}] with step {step} is empty; "
                                f"give --stop-time T > {start} and --step H > 0")
        if opts.stop_time is None and (stop - start) / step > opts.max_steps:
            notes.append(f"the DefaultExperiment's stop time {stop:g} s was shortened to {opts.max_steps} "
                         f"steps (use --stop-time to check more)")
            stop = start + opts.max_steps * step
        return start, stop, step, "; ".join(notes)


def _flags(cs) -> dict:
    names = ("needsExecutionTool", "canHandleVariableCommunicationStepSize", "canInterpolateInputs",
             "canRunAsynchronuously", "canBeInstantiatedOnlyOncePerProcess", "canNotUseMemoryManagementFunctions",
             "canGetAndSetFMUstate", "canSerializeFMUstate", "providesDirectionalDerivative")
    out = {n: bool(getattr(cs, n, False)) for n in names}
    out["maxOutputDerivativeOrder"] = int(getattr(cs, "maxOutputDerivativeOrder", 0) or 0)
    return out


def read_model(path: str | Path, unzip_dir: str | Path | None = None) -> Model:
    """Read (and, without ``unzip_dir`` holding it already, extract) an FMU.

    Parameters
    ----------
    path
        The ``.fmu`` archive.
    unzip_dir
        Where it is (or is to be) extracted; default: a new temporary
        directory.

    Raises
    ------
    FmuUnreadable
        What :func:`cosim.engine.fmi.read_description` refuses (not a regular
        zip file, over the archive limits, no ``modelDescription.xml``, FMI
        1.0, no co-simulation, a modelIdentifier that is no C identifier), or
        an FMU that is not FMI 2.0.
    """
    import tempfile

    p = Path(path)
    md = read_description(p, validate=False)
    if md.fmiVersion != "2.0":
        raise FmuUnreadable(f"{p}: fmiVersion is {md.fmiVersion!r}; this checker tests FMI 2.0 only")
    if unzip_dir is None:
        unzip_dir = Path(tempfile.mkdtemp(prefix=f"fmucheck-{p.stem}-"))
    unzip_dir = Path(unzip_dir)
    if not (unzip_dir / "modelDescription.xml").exists():
        unzip_dir.mkdir(parents=True, exist_ok=True)
        extract(p, unzip_dir)
    return Model(p.resolve(), unzip_dir.resolve(), md, _flags(md.coSimulation))
