"""Compliant, not broken: integrates with an internal fixed step of 1 ms and
takes whatever communication step it is given, as a legacy C model would: a
step of h = 0 or h < 0 is accepted (nothing to integrate), and h = inf or
h = 1e300 never returns.  FMI leaves those step sizes to the importer (h > 0
is the importer's precondition), so no check may *fail* it: the step probes
warn, each within ``--probe-timeout``, and the exit status stays 0.  It also
accepts steps past stopTime (advisory ``run.stop_time``)."""
from checktoy import CheckToy

DT = 1e-3


class CheckToyFixedStep(CheckToy):
    def check_step(self, t, h):
        why = super().check_step(t, h)
        return "" if why.startswith(("communicationStepSize", "step [")) else why

    def advance(self, t, h):
        tt = t
        while tt < t + h - 1e-12:        # h = inf: never ends, as an internal fixed-step integrator does
            self.x = self.x + DT * self.u
            tt += DT
