"""FMI status codes and names, and the refusal of any call after ``fmi2Fatal``/``fmi3Fatal``."""

from __future__ import annotations

from ..errors import STATUS_NAMES, status_name

__all__ = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING", "STATUS_NAMES", "STATUS3_NAMES", "status_name",
           "AfterFatal"]

#: fmi2Status / fmi3Status values (the same numbers in both versions; PENDING is 2.0 only).
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = 0, 1, 2, 3, 4, 5
#: fmi3Status names, by value.
STATUS3_NAMES = ("fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal")


class AfterFatal(RuntimeError):
    """A call on an instance that returned fatal; nothing was called in the FMU.

    FMI 2.0.4 §2.1.3 and FMI 3.0 §2.2.3: after ``fatal`` "it is not possible to
    call any other function" of the FMU.  pythonfmu 0.7.0 frees the slave's
    Python objects on an exception, so a call after it reads freed memory.
    """
