"""FMI 2.0 co-simulation test harness shared by ``tests/test_fmus.py`` and
``tests/compliance/``.

What it gives a test
--------------------
- :class:`Model`: one FMU, extracted once, with its model description and
  variables by name.
- :class:`Instance`: one FMI 2.0 instance of the engine's FMI host layer
  (:mod:`cosim.engine.fmi`) whose calls return the status (0 ok ... 4 fatal)
  instead of raising, and whose log messages are collected per instance
  (``inst.messages``, ``inst.errors``).
- :func:`run`: drive an instance over a partition of time with inputs given
  as a function of time; returns an ``(n + 1, m)`` float array of outputs.
- :data:`SCENARIOS`: for each FMU, parameters and inputs of a deterministic
  run that exercises it (used by the parametrized compliance suite).
- :func:`run_child`: run a snippet in a fresh interpreter, so that a crash of
  the FMU shows up as a failed test and not as a dead pytest.

Pitfalls handled here (measured with fmpy 0.3.32 and pythonfmu 0.7.0)
----------------------------------------------------------------------
- The logger: the host layer's (:mod:`cosim.engine.fmi.logger`), one
  callback for the life of the process, routing messages by instance name
  into one :class:`~cosim.engine.fmi.LogSink`.  Tests never pass
  ``logger=`` to ``simulate_fmu`` (fmpy's printf proxy keeps one global
  pointer to the last logger it wrapped).
- A Python exception in any slave callback comes back as ``fmi2Fatal``.
  After a fatal, even ``fmi2FreeInstance`` is unsafe in the same process:
  pythonfmu 0.7.0's exception handler DECREFs the slave's class, instance and
  log queue (``cleanPyObject``) without clearing the pointers, and the
  destructor run by ``fmi2FreeInstance`` DECREFs them again; the next
  ``fmi2Instantiate`` of ANY pythonfmu FMU in the process then segfaults
  (reproduced: fatal, free, instantiate -> SIGSEGV; without the free: fine).
  So tests provoke fatals only in child processes (:func:`run_child`), and
  :meth:`Instance.free` refuses to free an instance that returned fatal.
- pythonfmu 0.7.0 binaries read freed memory in their ELF destructor at
  process exit (valgrind: ``finalizePythonInterpreter`` after the static
  ``pyState`` was destroyed); it rarely aborts the process.  Child processes
  therefore report their result on stdout and leave with ``os._exit``.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
import textwrap
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from cosim.engine.fmi import AfterFatal, Library2, LogSink, extract, fmi2_callbacks, read_description

HERE = Path(__file__).resolve().parent
#: the project's FMUs (cosim.build.MODELS): the paper's four, the REMUS 100 at actuator level and its
#: allocator, the LOS/PID baseline
MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

# --------------------------------------------------------------------------- logging

#: every instance's log, by instance name (the host layer's logger fills it)
SINK = LogSink(keep=100_000)


def make_callbacks(allocate=None, free_memory=None):
    """Fresh ``fmi2CallbackFunctions`` logging into :data:`SINK` through fmpy's printf proxy;
    ``allocate`` / ``free_memory`` replace the memory callbacks."""
    return fmi2_callbacks(SINK, proxy=True, allocate=allocate, free_memory=free_memory)


# --------------------------------------------------------------------------- models

class Model:
    """One FMU: the archive, its extraction and its model description."""

    def __init__(self, fmu: Path | str, unzip_dir: Path | str | None = None):
        self.fmu = Path(fmu)
        self.name = self.fmu.stem
        if unzip_dir is None:
            self.unzip_dir = self.fmu.with_suffix("")
        else:
            self.unzip_dir = Path(unzip_dir)
        self.md = read_description(self.fmu)
        if not (self.unzip_dir / "modelDescription.xml").exists():
            self.unzip_dir.mkdir(parents=True, exist_ok=True)
            extract(self.fmu, self.unzip_dir)
        self._lib: Library2 | None = None
        self.cs = self.md.coSimulation
        self.identifier = self.cs.modelIdentifier
        self.vars = {v.name: v for v in self.md.modelVariables}

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    @property
    def inputs(self) -> list[str]:
        return self.names("input")

    @property
    def outputs(self) -> list[str]:
        return self.names("output")

    @property
    def parameters(self) -> list[str]:
        return self.names("parameter")

    def start(self, name: str):
        v = self.vars[name]
        return {"Real": float, "Integer": int, "Boolean": lambda s: s in (True, "true", "1", 1)}[v.type](v.start)


_counter = itertools.count()


class Instance:
    """A host-layer FMI 2.0 instance whose calls return a status and whose log is collected.

    ``inst.call("doStep", t, h)`` (fmpy's friendly method names) returns the FMI status; typed
    helpers :meth:`set` and :meth:`get` work by variable name.  After a status of fatal, only
    :meth:`free` may be called (it then calls nothing).
    """

    def __init__(self, model: Model, name: str | None = None, callbacks=None, logging_on: bool = True,
                 resource_uri: str | None = None):
        """``resource_uri``: pass this fmuResourceLocation instead of the host layer's."""
        self.model = model
        self.name = name or f"{model.name}#{next(_counter)}"
        if model._lib is None:
            model._lib = Library2(model.unzip_dir, model.md)
        self.host = model._lib.instantiate(self.name, SINK, logging_on=logging_on, callbacks=callbacks,
                                           resource=resource_uri)

    @property
    def fmu(self):
        """fmpy's ``FMU2Slave``, pointed at this instance (its methods raise on an error status)."""
        self.host.slave.component = self.host.handle.value
        self.host.slave.callbacks = self.host.callbacks
        return self.host.slave

    @property
    def fatal(self) -> bool:
        return self.host.fatal

    @property
    def freed(self) -> bool:
        return self.host.freed

    # -- status-returning calls ---------------------------------------------
    def call(self, fname: str, *args) -> int:
        try:
            return self.host.fmpy_call(fname, *args)
        except AfterFatal:
            raise AssertionError(f"{self.name}: {fname} called after a fatal status (only free is allowed)") \
                from None

    def setup(self, start: float = 0.0, stop: float | None = None) -> int:
        return self.call("setupExperiment", None, start, stop)

    def init(self, params: Mapping | None = None, inputs: Mapping | None = None, start: float = 0.0,
             stop: float | None = None) -> int:
        """setupExperiment, enterInitializationMode, set, exitInitializationMode."""
        for step in (lambda: self.setup(start, stop), lambda: self.call("enterInitializationMode"),
                     lambda: self.set({**(params or {}), **(inputs or {})}),
                     lambda: self.call("exitInitializationMode")):
            status = step()
            if status > WARNING:
                return status
        return OK

    def step(self, t: float, h: float) -> int:
        return self.call("doStep", t, h)

    def set(self, values: Mapping) -> int:
        """Set variables by name (Real, Integer, Boolean); first bad status wins."""
        by_type = defaultdict(lambda: ([], []))
        for name, value in values.items():
            v = self.model.vars[name]
            vrs, vals = by_type[v.type]
            vrs.append(v.valueReference)
            vals.append(value)
        for kind, (vrs, vals) in by_type.items():
            status = self.call(f"set{kind}", vrs, vals)
            if status > WARNING:
                return status
        return OK

    def get(self, names: Sequence[str]) -> list:
        """Values by name, in order; raises RuntimeError on an error status."""
        groups = defaultdict(list)
        for i, name in enumerate(names):
            v = self.model.vars[name]
            groups[v.type].append((i, v.valueReference))
        out = [None] * len(names)
        getters = {"Real": self.host.get_real, "Integer": self.host.get_integer, "Boolean": self.host.get_boolean}
        for kind, items in groups.items():
            try:
                status, values = getters[kind]([vr for _, vr in items])
            except AfterFatal:
                raise AssertionError(f"{self.name}: get after a fatal status (only free is allowed)") from None
            if status > WARNING:
                raise RuntimeError(f"{self.name}: fmi2Get{kind} returned status {status}: {self.errors[-3:]}")
            for (i, _), val in zip(items, values):
                out[i] = bool(val) if kind == "Boolean" else val
        return out

    def get1(self, name: str):
        return self.get([name])[0]

    # -- log --------------------------------------------------------------
    @property
    def messages(self) -> list[tuple[int, str, str]]:
        return SINK.of(self.name)

    @property
    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s >= ERROR]

    @property
    def warnings(self) -> list[str]:
        return [m for s, _, m in self.messages if s == WARNING]

    # -- end ----------------------------------------------------------------
    def free(self) -> None:
        """fmi2FreeInstance, except after a fatal (then the instance is leaked:
        freeing it corrupts the interpreter, see the module docstring)."""
        self.host.free()

    def terminate_and_free(self) -> None:
        if not self.fatal and not self.freed:
            self.call("terminate")
        self.free()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.terminate_and_free()
        return False


# --------------------------------------------------------------------------- runs

def grid(stop: float, h: float, start: float = 0.0) -> np.ndarray:
    """Communication points start + k*h (integer counter, no running sum)."""
    n = int(round((stop - start) / h))
    return start + h * np.arange(n + 1)


def random_partition(stop: float, n: int, seed: int, start: float = 0.0, spread: float = 4.0) -> np.ndarray:
    """``n`` steps from start to stop with sizes varying by a factor ``spread``;
    the last point is ``stop`` exactly."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(1.0, spread, n)
    t = start + (stop - start) * np.concatenate(([0.0], np.cumsum(w) / w.sum()))
    t[-1] = stop
    return t


def run(inst: Instance, points: Sequence[float], outputs: Sequence[str],
        inputs: Callable[[float], Mapping] | None = None, check: bool = True) -> np.ndarray:
    """Step ``inst`` through ``points`` (already initialized at ``points[0]``).

    Before ``doStep(t_k, t_{k+1} - t_k)`` the inputs are set to
    ``inputs(t_k)``; after it the outputs are read.  Row 0 holds the outputs
    after initialization.  With ``check``, a non-OK status raises.
    """
    rows = [list(map(float, inst.get(outputs)))]
    for t0, t1 in zip(points[:-1], points[1:]):
        if inputs is not None:
            s = inst.set(inputs(float(t0)))
            if check and s != OK:
                raise AssertionError(f"{inst.name}: set at t = {t0} -> status {s}: {inst.errors}")
        s = inst.step(float(t0), float(t1) - float(t0))
        if check and s != OK:
            raise AssertionError(f"{inst.name}: doStep({t0}, {t1 - t0}) -> status {s}: {inst.errors}")
        rows.append(list(map(float, inst.get(outputs))))
    return np.array(rows)


# --------------------------------------------------------------------------- scenarios

#: A proper rotation close to the paper's R(0) (yaw +90 deg; findings.md sec. 1).
R_YAW90 = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
R_NAMES = tuple(f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))


def helix(t: float) -> tuple[float, float, float]:
    """The paper's desired trajectory, Sec. V."""
    return (-50.0 * math.cos(0.02 * math.pi * t), 0.15 * math.pi * t, 50.0 * math.sin(0.02 * math.pi * t))


def controller_inputs(p=(-65.0, -15.0, 5.0), R=R_YAW90, nu=(0.0, 0.0, 0.0), ref=(-50.0, 0.0, 0.0)) -> dict:
    d = {f"pose.{c}": float(x) for c, x in zip("xyz", p)}
    d.update({f"pose.{n}": float(x) for n, x in zip(R_NAMES, R)})
    d.update({"nu.u": float(nu[0]), "nu.q": float(nu[1]), "nu.r": float(nu[2])})
    d.update({f"ref.{c}": float(x) for c, x in zip("xyz", ref)})
    return d


#: the paper's start (Sec. V, with the proper R(0)): the controller's inputs at t = 0
PAPER_INPUTS = controller_inputs()


def plant_inputs(t: float) -> dict:
    """Smooth, deterministic wrench, waves and current (all inputs of AuvPlant)."""
    d = {"tau.X": 150.0 + 50.0 * math.sin(0.7 * t), "tau.M": 5.0 * math.sin(0.5 * t),
         "tau.N": 8.0 * math.cos(0.3 * t)}
    for j, dof in enumerate("XYZKMN"):
        d[f"wave.{dof}"] = 0.5 * math.sin(0.1 * t + j)
    d.update({"current.x": 0.1 * math.sin(0.2 * t), "current.y": -2.5, "current.z": 0.0})
    return d


def ppc_inputs(t: float) -> dict:
    """The vehicle held at the paper's start pose, slowly drifting, while the
    helix reference moves: the funnels shrink around a fixed error, so the
    controller leaves them (at about 0.04 s, via xi_r) and saturates."""
    return controller_inputs(p=(-65.0 + 0.5 * t, -15.0 + 0.2 * t, 5.0), nu=(0.5, 0.01 * math.sin(t), 0.1 * math.cos(t)),
                             ref=helix(t))


def remus_inputs(t: float) -> dict:
    """Under way (with u0 = 1.5 m/s, n0 = 1195 rpm): propeller command about its start, slow fin
    sinusoids, waves scaled to a 31-kg vehicle, a small current (all inputs of Remus100Plant)."""
    d = {"cmd.n": 1195.0 + 50.0 * math.sin(0.3 * t), "cmd.delta_r": 0.05 * math.sin(0.5 * t),
         "cmd.delta_s": 0.03 * math.cos(0.4 * t)}
    for j, dof in enumerate("XYZKMN"):
        d[f"wave.{dof}"] = 0.05 * math.sin(0.1 * t + j)
    d.update({"current.x": 0.1 * math.sin(0.2 * t), "current.y": 0.2, "current.z": 0.0})
    return d


def allocator_inputs(t: float) -> dict:
    """A REMUS-size wrench at about 1.5 m/s through the water (all inputs of WrenchAllocator); the yaw
    moment exceeds what the rudder gives at times, so the saturation flags switch."""
    return {"tau.X": 10.0 + 5.0 * math.sin(0.7 * t), "tau.M": 0.5 * math.sin(0.5 * t),
            "tau.N": 3.0 * math.cos(0.3 * t), "nu.u": 1.5 + 0.2 * math.sin(0.2 * t),
            "nu.v": 0.05 * math.sin(0.3 * t), "nu.w": 0.02 * math.cos(0.4 * t)}


@dataclass(frozen=True)
class Scenario:
    params: Mapping
    init_inputs: Mapping
    inputs: Callable[[float], Mapping] | None

    def start(self, inst: Instance, start: float = 0.0, stop: float | None = None, **params) -> int:
        ins = self.inputs(start) if self.inputs else {}
        return inst.init({**self.params, **params}, {**self.init_inputs, **ins}, start=start, stop=stop)


SCENARIOS: dict[str, Scenario] = {
    "AuvPlant": Scenario({}, {}, plant_inputs),
    "PpcController": Scenario({}, {}, ppc_inputs),
    # the Gauss-Markov drift on, so that the RNG state matters
    "OceanDisturbance": Scenario({"gm_speed_sigma": 0.1, "gm_dir_sigma": 0.1, "gm_tau": 5.0}, {}, None),
    "ReferenceTrajectory": Scenario({}, {}, None),
    # the authors' notes: u0 > 0 and n0 for a meaningful run (the fins act only with speed through the water)
    "Remus100Plant": Scenario({"u0": 1.5, "n0": 1195.0}, {}, remus_inputs),
    "WrenchAllocator": Scenario({}, {}, allocator_inputs),
    # exactly PpcController's inputs (its default input start values initialise fine too)
    "LosPidController": Scenario({}, {}, ppc_inputs),
}


def scenario_run(model: Model, points: Sequence[float], **params) -> np.ndarray:
    """A fresh instance through the model's scenario; outputs as an array."""
    sc = SCENARIOS[model.name]
    with Instance(model) as inst:
        assert sc.start(inst, float(points[0]), **params) == OK, inst.errors
        return run(inst, points, model.outputs, sc.inputs)


# --------------------------------------------------------------------------- child processes

_CHILD_PRELUDE = """\
import json, os, sys, traceback
sys.path.insert(0, {here!r})
from fmi_harness import *
ARGS = json.loads({args!r})
RESULT = {{}}
try:
{body}
except BaseException:
    traceback.print_exc()
    sys.stderr.flush()
    os._exit(1)
sys.stdout.write("@@RESULT@@" + json.dumps(RESULT) + "\\n")
sys.stdout.flush()
os._exit(0)
"""


@dataclass
class ChildResult:
    returncode: int
    result: dict | None
    stdout: str
    stderr: str

    def describe(self) -> str:
        tail = "\n".join(self.stderr.strip().splitlines()[-15:])
        return f"child exited with {self.returncode}; stderr tail:\n{tail}"


def run_child(body: str, args: Mapping | None = None, timeout: float = 120.0,
              cwd: str | None = None) -> ChildResult:
    """Run ``body`` (Python, may use the harness, ``ARGS`` and must fill the
    dict ``RESULT``) in a fresh interpreter.  A crash gives ``result=None``
    and a non-zero (or negative: signal) return code."""
    code = _CHILD_PRELUDE.format(here=str(HERE), args=json.dumps(args or {}),
                                 body=textwrap.indent(textwrap.dedent(body), "    "))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=cwd)
    result = None
    for line in p.stdout.splitlines():
        if line.startswith("@@RESULT@@"):
            result = json.loads(line[len("@@RESULT@@"):])
    return ChildResult(p.returncode, result, p.stdout, p.stderr)


def run_children(jobs: Mapping[str, tuple[str, Mapping]], workers: int = 2, timeout: float = 120.0
                 ) -> dict[str, ChildResult]:
    """Run several :func:`run_child` jobs, ``workers`` at a time."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=workers) as pool:
        futs = {k: pool.submit(run_child, body, args, timeout) for k, (body, args) in jobs.items()}
        return {k: f.result() for k, f in futs.items()}


def assert_bitwise_equal(a: np.ndarray, b: np.ndarray, what: str = "") -> None:
    """Equal bit for bit (NaN payloads included), with a readable failure."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    diff = a.view(np.uint64) != b.view(np.uint64)
    if diff.any():
        i, j = np.argwhere(diff)[0]
        raise AssertionError(f"{what}: {int(diff.sum())} values differ; first at row {i}, column {j}: "
                             f"{a[i, j]!r} != {b[i, j]!r}")


def run_pair(model: "Model", pts, a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Two instances of ``model`` in one process, interleaved call by call
    (B's set and step before A's at every point).  ``a`` and ``b`` are
    ``(params, inputs)`` with ``inputs`` a function of t or None.  Returns the
    outputs of each at every point of ``pts``, as float arrays."""
    (pa, fa), (pb, fb) = a, b
    ia, ib = Instance(model), Instance(model)
    try:
        assert ia.init(pa, fa(pts[0]) if fa else {}) == OK, ia.errors
        assert ib.init(pb, fb(pts[0]) if fb else {}) == OK, ib.errors
        ra, rb = [ia.get(model.outputs)], [ib.get(model.outputs)]
        for t0, t1 in zip(pts[:-1], pts[1:]):
            for inst, f in ((ib, fb), (ia, fa)):
                if f:
                    inst.set(f(t0))
            assert ib.step(t0, t1 - t0) == OK and ia.step(t0, t1 - t0) == OK
            rb.append(ib.get(model.outputs))
            ra.append(ia.get(model.outputs))
    finally:
        ia.terminate_and_free()
        ib.terminate_and_free()
    return np.array(ra, dtype=float), np.array(rb, dtype=float)
