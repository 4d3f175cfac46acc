"""Broken: fmi2SetFMUstate restores the time but not the integrator x.
Caught by ``state.get_set`` (built with canGetAndSetFMUstate only)."""
from checktoy import CheckToy


class BrokenStateRestore(CheckToy):
    def _set_fmu_state(self, state):
        state = {k: v for k, v in state.items() if k != "x"}
        super()._set_fmu_state(state)
