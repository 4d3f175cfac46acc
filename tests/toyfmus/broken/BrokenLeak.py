"""Broken: every instantiation keeps 2 MB alive in the module, never freed.
Caught by ``memory.lifecycles``."""
from checktoy import CheckToy

_KEPT = []


class BrokenLeak(CheckToy):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _KEPT.append([float(i) for i in range(65536)])  # about 2 MB of float objects and pointers
