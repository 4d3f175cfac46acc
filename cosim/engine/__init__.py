"""``cosim.engine``: a generic fixed-step FMI 2.0 and 3.0 co-simulation engine.

It knows FMI, not physics, and imports nothing of the AUV project above it
(``tests/test_layers.py`` enforces that): the system as data
(:mod:`.system`: TOML, SSP 1.0 and OSP in, TOML out, validated against the
FMUs' model descriptions), the master (:mod:`.master`: Jacobi or Gauss-Seidel on fmpy,
recording into a numpy structured array) and export (:mod:`.export`: SSP,
OSP, container FMU, a libcosim runner) and the summary of any run
(:mod:`.summary`).  It runs anyone's FMI 2.0 and 3.0 co-simulation FMUs.
"""

from .errors import CosimError, LogMessage, SystemDescriptionError
from .master import Result, execution_order, initialization_order, loop_source, run
from .system import (Component, Connection, System, apply_overrides, dump_system, load_system,
                     unconnected_inputs, validate)

__all__ = [
    "Component", "Connection", "System", "load_system", "dump_system", "apply_overrides",
    "validate", "unconnected_inputs", "run", "Result", "CosimError", "SystemDescriptionError",
    "LogMessage", "execution_order", "initialization_order", "loop_source",
]
