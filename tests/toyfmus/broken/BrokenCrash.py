"""Broken: doStep reads an invalid address (SIGSEGV) when an input is not
finite, as a C model indexing a table with it would.  Caught by
``robust.nonfinite_inputs``, with the signal."""
import ctypes
import math

from checktoy import CheckToy


class BrokenCrash(CheckToy):
    def do_step(self, current_time, step_size):
        if not (math.isfinite(self.u) and math.isfinite(self.w)):
            ctypes.string_at(8, 1)  # an invalid address: SIGSEGV
        return super().do_step(current_time, step_size)
