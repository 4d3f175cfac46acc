"""Broken: from t = 0.1 s the output x is NaN while every call returns
fmi2OK.  Caught by ``run.start_values``."""
from checktoy import CheckToy


class BrokenNanOutput(CheckToy):
    def advance(self, t, h):
        super().advance(t, h)
        if t + h >= 0.1:
            self.x = float("nan")
