"""Toy source FMU for the master's tests: ``y = offset + amplitude*sin(omega*t)``.

Outputs are computed at the end of each step (at ``t + h``) and, for ``t0``,
in ``exit_initialization_mode``.  ``count`` (Integer) is the number of steps
done and ``positive`` (Boolean) is ``y > 0``; they exercise the Integer and
Boolean paths of the master.  No inputs, so no output depends on an input.
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

_OUT = dict(causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
_PAR = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)


class ToySource(Fmi2Slave):
    description = "y = offset + amplitude*sin(omega*t) (toy for cosim tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.amplitude = 1.0
        self.omega = 1.0
        self.offset = 0.0
        self.y = 0.0
        self.count = 0
        self.positive = False
        self._t0 = 0.0
        self.register_variable(Real("amplitude", description="amplitude [1]", **_PAR))
        self.register_variable(Real("omega", description="angular frequency [rad/s]", **_PAR))
        self.register_variable(Real("offset", description="offset [1]", **_PAR))
        self.register_variable(Real("y", description="signal [1]", **_OUT))
        self.register_variable(Integer("count", description="steps done [1]",
                                       variability=Fmi2Variability.discrete, **_OUT))
        self.register_variable(Boolean("positive", description="y > 0",
                                       variability=Fmi2Variability.discrete, **_OUT))

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")  # no inputs at all
        return root

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t0 = start_time

    def _update(self, t):
        self.y = self.offset + self.amplitude * math.sin(self.omega * t)
        self.positive = self.y > 0.0

    def exit_initialization_mode(self):
        self._update(self._t0)

    def do_step(self, current_time, step_size):
        self.count += 1
        self._update(current_time + step_size)
        return True
