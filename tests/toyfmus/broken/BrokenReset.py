"""Broken: a "warm start" that survives fmi2Reset: the integrator is kept per
instance name in the module, and initialization does not reset it.  Caught
by ``reset.rerun``."""
from checktoy import CheckToy

_WARM = {}


class BrokenReset(CheckToy):
    def init_state(self):
        self.x = _WARM.get(self.instance_name, 0.0)

    def advance(self, t, h):
        super().advance(t, h)
        _WARM[self.instance_name] = self.x
