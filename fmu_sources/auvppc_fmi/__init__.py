"""The shared FMI 2.0 slave template of the project's pythonfmu FMUs, in the manner of the
Reference-FMUs' template: a model file (``AuvPlant.py`` ...) holds only its variable table and the
calls into the pure core (:mod:`auvppc`); :mod:`.variables` derives the value references, units and
model-description entries from the table, :mod:`.sequence` enforces the FMI call sequence and the
status policy (no exception ever leaves a callback), :mod:`.state` saves and restores the FMU state,
and :mod:`.plant` adds what the two plants share.  Slaves name value references with
:func:`value_references` and :func:`span` (the Reference-FMUs' ``config.h`` style), never by offset."""

from pythonfmu.default_experiment import DefaultExperiment

from .plant import PlantSlave
from .sequence import AuvFmuBase, CallError, escape_log
from .variables import FMI_INTEGER_MAX, FMI_INTEGER_MIN, UNITS, V, span, value_references

__all__ = ["AuvFmuBase", "PlantSlave", "CallError", "V", "DefaultExperiment", "UNITS", "FMI_INTEGER_MIN",
           "FMI_INTEGER_MAX", "value_references", "span", "escape_log"]
