"""``cosim``: the AUV PPC project on a generic FMI 2.0 co-simulation engine.

:mod:`cosim.engine` is the engine (system as data, master, export; no AUV
knowledge); the modules beside it are the project layer: the build of the
project's FMUs (:mod:`.build`), its scenarios (:mod:`.scenarios`), where it
writes (:mod:`.paths`), oracles, metrics, figures, studies, campaigns and the
command line.  The engine's public names are re-exported here.
"""

from .engine import (Component, Connection, CosimError, LogMessage, Result, System, SystemDescriptionError,
                     apply_overrides, dump_system, execution_order, initialization_order, load_system,
                     loop_source, run, unconnected_inputs, validate)

__all__ = [
    "Component", "Connection", "System", "load_system", "dump_system", "apply_overrides",
    "validate", "unconnected_inputs", "run", "Result", "CosimError", "SystemDescriptionError",
    "LogMessage", "execution_order", "initialization_order", "loop_source",
]
