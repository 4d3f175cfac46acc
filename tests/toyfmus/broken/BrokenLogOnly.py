"""Broken: setting a variable that is not an input in step mode logs an
fmi2Error message, returns fmi2OK and carries on as if nothing happened (the
next doStep is accepted).  An error in the log alone is no refusal: caught
by ``sequence.set_output`` and ``sequence.set_fixed_parameter``."""
from pythonfmu import Fmi2Causality
from pythonfmu.enums import Fmi2Status

from checktoy import STEP, TERMINATED, CheckToy


class BrokenLogOnly(CheckToy):
    def set_real(self, vrs, values):
        if self.phase in (STEP, TERMINATED) and any(self.vars[vr].causality != Fmi2Causality.input for vr in vrs):
            self.log(f"{self.instance_name}: only inputs can be set in {self.phase}", Fmi2Status.error)
            return
        super().set_real(vrs, values)
