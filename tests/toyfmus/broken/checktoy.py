"""A small FMI 2.0 co-simulation slave that passes every check of
``cosim.engine.check``: the base of the broken toys (each file beside this
one overrides exactly one behaviour, and its docstring names the check that
must catch it).

Model: ``x' = u`` by explicit Euler (``x`` an output with no direct
feedthrough) and ``z = k*u + w`` (direct feedthrough, recomputed whenever it
is read, declared to depend on ``u`` and ``w``); ``k`` is a fixed parameter.

It enforces the call sequence itself (pythonfmu 0.7.0 does not): a wrong
``doStep`` logs an error and returns False (fmi2Discard); other calls out of
order raise (fmi2Fatal).  Its FMU state holds the hidden variables too.
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Real

INSTANTIATED, INIT, STEP, TERMINATED = "instantiated", "initialization mode", "step mode", "terminated"


class CheckToy(Fmi2Slave):
    description = "x' = u, z = k*u + w: a compliant toy for the checker's tests"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.u = 1.0
        self.w = 0.0
        self.x = 0.0
        self.z = 0.0
        self.phase = INSTANTIATED
        self.t = 0.0
        self.stop = math.inf
        self.register_variable(Real("k", description="gain [1]", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", description="rate [1/s]", causality=Fmi2Causality.input))
        self.register_variable(Real("w", description="bias [1]", causality=Fmi2Causality.input))
        self.register_variable(Real("x", description="integral of u [1]", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("z", description="k*u + w [1]", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact, getter=lambda: self.k * self.u + self.w))

    # -- model structure
    DEPENDENCIES = {"x": (), "z": ("u", "w")}

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        names = [v.name for v in self.vars.values()]
        for unknown in root.iter("Unknown"):
            out = names[int(unknown.get("index")) - 1]
            unknown.set("dependencies", " ".join(str(names.index(d) + 1) for d in self.DEPENDENCIES[out]))
            unknown.set("dependenciesKind", " ".join("dependent" for _ in self.DEPENDENCIES[out]))
            if not self.DEPENDENCIES[out]:
                del unknown.attrib["dependenciesKind"]
        return root

    # -- call sequence
    def _require(self, call, *phases):
        if self.phase not in phases:
            raise RuntimeError(f"{call} is not allowed in {self.phase}")

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._require("fmi2SetupExperiment", INSTANTIATED)
        self.t = start_time
        self.stop = math.inf if stop_time is None else stop_time

    def enter_initialization_mode(self):
        self._require("fmi2EnterInitializationMode", INSTANTIATED)
        self.phase = INIT

    def exit_initialization_mode(self):
        self._require("fmi2ExitInitializationMode", INIT)
        self.init_state()
        self.phase = STEP

    def init_state(self):
        self.x = 0.0

    def terminate(self):
        self._require("fmi2Terminate", STEP)
        self.phase = TERMINATED

    def _reject(self, msg):
        self.log(f"{self.instance_name}: {msg}", Fmi2Status.error)
        return False

    def check_step(self, t, h):
        """'' if doStep(t, h) is legal now, else why not."""
        if self.phase != STEP:
            return f"fmi2DoStep is not allowed in {self.phase}"
        if not (math.isfinite(h) and h > 0):
            return f"communicationStepSize = {h!r} must be finite and > 0"
        if abs(t - self.t) > 1e-9 * max(1.0, abs(t)):
            return f"currentCommunicationPoint = {t!r} is not the current time {self.t!r}"
        if t + h > self.stop + 1e-9 * max(1.0, abs(self.stop)):
            return f"step [{t}, {t + h}] goes past stopTime = {self.stop!r}"
        if not (math.isfinite(self.u) and math.isfinite(self.w)):
            return f"inputs u = {self.u!r}, w = {self.w!r} must be finite"
        return ""

    def do_step(self, current_time, step_size):
        why = self.check_step(current_time, step_size)
        if why:
            return self._reject(why)
        self.advance(current_time, step_size)
        self.t = current_time + step_size
        return True

    def advance(self, t, h):
        self.x = self.x + h * self.u

    # -- values
    def set_real(self, vrs, values):
        if self.phase in (STEP, TERMINATED):
            for vr in vrs:
                if self.vars[vr].causality != Fmi2Causality.input:
                    raise RuntimeError(f"cannot set {self.vars[vr].name} in {self.phase}: only inputs")
        super().set_real(vrs, values)

    # -- FMU state: the registered variables and the hidden ones
    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state.pop("z", None)
        state.update(phase=self.phase, t=self.t, stop=self.stop if math.isfinite(self.stop) else None)
        return state

    def _set_fmu_state(self, state):
        state = dict(state)
        stop = state.pop("stop")
        self.stop = math.inf if stop is None else stop
        super()._set_fmu_state(state)
