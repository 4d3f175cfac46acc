"""Broken: fmi2DoStep is accepted right after fmi2Instantiate, before any
initialization.  Caught by ``sequence.dostep_before_init``."""
from checktoy import INSTANTIATED, CheckToy


class BrokenEarlyStep(CheckToy):
    def check_step(self, t, h):
        if self.phase == INSTANTIATED:
            return ""
        return super().check_step(t, h)
