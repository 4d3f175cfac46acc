"""Broken: ModelStructure declares that z depends on u only, but z = k*u + w
responds to w at once.  Caught by ``structure.feedthrough``."""
from checktoy import CheckToy


class BrokenDependency(CheckToy):
    DEPENDENCIES = {"x": (), "z": ("u",)}

    def __init__(self, **kwargs):  # see CheckToyGood.py
        super().__init__(**kwargs)
