"""Toy integrator FMU for the master's tests: ``x' = u`` by explicit Euler.

``x_{k+1} = x_k + h*u_k``: the output is a state, so it declares no dependency on
the input (no direct feedthrough).  ``xdot`` is a local variable.

Failure injection for the error-path tests:

- ``fail_at`` >= 0: the first ``do_step`` starting at ``t >= fail_at`` logs an
  error and returns False (pythonfmu reports fmi2Discard);
- ``fatal_at`` >= 0: the same, but raises (pythonfmu reports fmi2Fatal).
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Integer, Real

_PAR = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)


class ToyIntegrator(Fmi2Slave):
    description = "x' = u, explicit Euler (toy for cosim tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 0.0
        self.fail_at = -1.0
        self.fatal_at = -1.0
        self.n_param = 0
        self.u = 0.0
        self.x = 0.0
        self.xdot = 0.0
        self.register_variable(Real("x0", description="initial state [1]", **_PAR))
        self.register_variable(Real("fail_at", description="discard from this time [s]", **_PAR))
        self.register_variable(Real("fatal_at", description="raise from this time [s]", **_PAR))
        self.register_variable(Integer("n_param", description="unused integer parameter",
                                       causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", description="rate [1/s]", causality=Fmi2Causality.input))
        self.register_variable(Real("x", description="state [1]",
                                    causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Real("xdot", description="last rate used [1/s]",
                                    causality=Fmi2Causality.local))

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")  # x is a state: no direct feedthrough
        return root

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        if 0.0 <= self.fatal_at <= current_time:
            msg = f"fatal_at = {self.fatal_at} reached at t = {current_time}"
            self.log(msg, Fmi2Status.fatal)
            raise ValueError(msg)
        if 0.0 <= self.fail_at <= current_time:
            # the "%s" checks that a printf directive in a message cannot crash the host
            self.log(f"fail_at = {self.fail_at} reached at t = {current_time} (100%s sure)", Fmi2Status.error)
            return False
        self.xdot = self.u
        self.x = self.x + step_size * self.u
        return True
