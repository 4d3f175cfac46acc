"""Broken: claims canHandleVariableCommunicationStepSize but integrates every
step with the size of the first one.  Caught by ``steps.variable``.  (The
remembered size is part of its FMU state, so that state restores stay exact
and the step handling is the only defect.)"""
from checktoy import CheckToy


class BrokenIgnoresStep(CheckToy):
    h0 = None

    def advance(self, t, h):
        if self.h0 is None:
            self.h0 = h
        self.x = self.x + self.h0 * self.u

    def _get_fmu_state(self):
        return {**super()._get_fmu_state(), "h0": self.h0}
