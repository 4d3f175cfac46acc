"""``cosim``: a fixed-step FMI 2.0 co-simulation master (fmpy, pythonfmu FMUs).

The system is data (:mod:`cosim.system`: TOML in, TOML out, validated against
the FMUs' model descriptions); :func:`run` (:mod:`cosim.master`) steps it with
Jacobi or Gauss-Seidel and records into a numpy structured array.  The master
knows FMI, not physics.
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
