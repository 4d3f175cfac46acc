"""Toy FMU with declared bounds, for the system's parameter range checks: ``y = gain*level``.

Parameters ``level`` (Integer, ``min = 0``, ``max = 10``), ``gain`` (Real,
``min = -1``, ``max = 1``), ``seed`` (Integer, no bounds) and ``flag``
(Boolean).  pythonfmu 0.7.0 writes no ``min``/``max``, so ``to_xml`` adds them.
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

_PAR = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
BOUNDS = {"level": ("0", "10"), "gain": ("-1.0", "1.0")}


class ToyBounded(Fmi2Slave):
    description = "y = gain*level with bounded parameters (toy for cosim tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.level = 1
        self.gain = 0.5
        self.seed = 1
        self.flag = False
        self.y = 0.0
        self.register_variable(Integer("level", description="level in [0, 10]", **_PAR))
        self.register_variable(Real("gain", description="gain in [-1, 1]", **_PAR))
        self.register_variable(Integer("seed", description="unbounded integer", **_PAR))
        self.register_variable(Boolean("flag", description="a flag", **_PAR))
        self.register_variable(Real("y", description="gain*level", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") in BOUNDS:
                lo, hi = BOUNDS[sv.get("name")]
                sv[0].set("min", lo)
                sv[0].set("max", hi)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        self.y = self.gain * self.level

    def do_step(self, current_time, step_size):
        self.y = self.gain * self.level
        return True
