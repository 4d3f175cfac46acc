"""Toy gain FMU for the master's tests: ``y = k*u + w``, ``n_out = n_in``.

Like the project's controller, the output is computed in ``do_step`` from the
inputs at the communication point ``t_k`` and then held; and in
``exit_initialization_mode`` from the inputs set during initialization.  ``y``
declares direct feedthrough from ``u`` and ``w``.

With ``strict = true`` (default) it enforces the project rule: once an input has
been set in step mode, reading ``y`` or ``n_out`` before the next ``do_step`` is
an error (logged, then raised, which pythonfmu 0.7.0 reports as fmi2Fatal).
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real

_OUT = dict(causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
_IN = dict(causality=Fmi2Causality.input)
_PAR = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)


class ToyGain(Fmi2Slave):
    description = "y = k*u + w computed in do_step and held (toy for cosim tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.strict = True
        self.u = 0.0
        self.w = 0.0
        self.n_in = 0
        self.y = 0.0
        self.n_out = 0
        self._stepping = False
        self._dirty = False
        self.register_variable(Real("k", description="gain [1]", **_PAR))
        self.register_variable(Boolean("strict", description="reject reads after sets",
                                       causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", description="input [1]", **_IN))
        self.register_variable(Real("w", description="bias input [1]", **_IN))
        self.register_variable(Integer("n_in", description="integer input [1]",
                                       variability=Fmi2Variability.discrete, **_IN))
        self.register_variable(Real("y", description="k*u + w [1]", **_OUT))
        self.register_variable(Integer("n_out", description="held copy of n_in [1]",
                                       variability=Fmi2Variability.discrete, **_OUT))

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        index = {v.name: str(i + 1) for i, v in enumerate(self.vars.values())}
        deps = {index["y"]: f"{index['u']} {index['w']}", index["n_out"]: index["n_in"]}
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", deps[unknown.get("index")])
        return root

    def _compute(self):
        self.y = self.k * self.u + self.w
        self.n_out = self.n_in

    def exit_initialization_mode(self):
        self._compute()
        self._stepping = True

    def do_step(self, current_time, step_size):
        self._compute()
        self._dirty = False
        return True

    def set_real(self, vrs, values):
        super().set_real(vrs, values)
        self._dirty = self._stepping

    def set_integer(self, vrs, values):
        super().set_integer(vrs, values)
        self._dirty = self._stepping

    def _check_read(self, vrs):
        if self.strict and self._dirty:
            names = [self.vars[vr].name for vr in vrs]
            if "y" in names or "n_out" in names:
                msg = f"{self.instance_name}: outputs read after inputs were set, before do_step"
                self.log(msg, Fmi2Status.error)
                raise RuntimeError(msg)

    def get_real(self, vrs):
        self._check_read(vrs)
        return super().get_real(vrs)

    def get_integer(self, vrs):
        self._check_read(vrs)
        return super().get_integer(vrs)
