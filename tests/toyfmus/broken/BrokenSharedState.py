"""Broken: the instances in a process share class-level state (the set of
initialized instances), and it leaks into the model: x integrates u times
the number of live instances.  Alone, every run is right; with a second
instance alive it integrates twice as fast.  Caught by every check that has
two instances alive in one process: ``instances.two`` (two stepped in
turn), ``state.serialize`` (the state restored into another instance) and
``reset.rerun`` (pythonfmu 0.7.0's fmi2Reset builds a new slave object and
leaves the old one registered)."""
from checktoy import CheckToy


class BrokenSharedState(CheckToy):
    LIVE = set()

    def init_state(self):
        super().init_state()
        BrokenSharedState.LIVE.add(id(self))

    def terminate(self):
        super().terminate()
        BrokenSharedState.LIVE.discard(id(self))

    def advance(self, t, h):
        self.x = self.x + h * self.u * len(BrokenSharedState.LIVE)
