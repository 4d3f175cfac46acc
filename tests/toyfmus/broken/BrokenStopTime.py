"""Broken: steps past the stopTime set in fmi2SetupExperiment are accepted.
Caught by ``run.stop_time``."""
from checktoy import CheckToy


class BrokenStopTime(CheckToy):
    def check_step(self, t, h):
        why = super().check_step(t, h)
        return "" if why.startswith("step [") else why
