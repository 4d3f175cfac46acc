"""The compliant toy itself: every check passes (the control of tests/test_check.py).

(Its class body defines a method on purpose: pythonfmu 0.7.0 does not find,
on a second fmi2Instantiate in one process, a slave class whose body defines
no function; the first instantiation works.)
"""
from checktoy import CheckToy


class CheckToyGood(CheckToy):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
