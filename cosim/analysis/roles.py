"""Which component of a system plays which part: the roles lookup, once.

A role is found by the FMU's model name (the file stem of the component's
FMU, which is the model identifier of our FMUs: one slave class per file, named as its FMU):

=====================  ===============
model                  role
=====================  ===============
``AuvPlant``           ``plant``
``PpcController``      ``controller``
``OceanDisturbance``   ``disturbance``
``ReferenceTrajectory`` ``reference``
``Remus100Plant``      ``plant``
``LosPidController``   ``controller``
``WrenchAllocator``    ``allocator``
=====================  ===============

The first component (in declaration order) of a model of a role takes it.  Used by the studies
(:mod:`cosim.verify`, :mod:`cosim.campaign`) and the CLI.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

__all__ = ["MODEL_ROLES", "RoleError", "model_of", "by_model", "roles", "controller_params"]

#: Role of each of our models (our choice of names; the paper's blocks).
MODEL_ROLES: dict[str, str] = {"AuvPlant": "plant", "PpcController": "controller",
                               "OceanDisturbance": "disturbance", "ReferenceTrajectory": "reference",
                               "Remus100Plant": "plant", "LosPidController": "controller",
                               "WrenchAllocator": "allocator"}


class RoleError(ValueError):
    """A system lacks a component that a study needs."""


def model_of(component: Any) -> str:
    """The model name of a component: the stem of its FMU name or path."""
    return Path(str(component.fmu)).stem


def by_model(system: Any) -> dict[str, str]:
    """Component names by model name, ``{"AuvPlant": "plant", ...}`` (first component of each model)."""
    out: dict[str, str] = {}
    for c in system.components:
        out.setdefault(model_of(c), c.name)
    return out


def roles(system: Any, required: Iterable[str] = ()) -> dict[str, str]:
    """Component names by role, ``{"plant": ..., "controller": ..., ...}``.

    Parameters
    ----------
    system
        A :class:`cosim.engine.system.System`.
    required
        Roles that must be present.

    Raises
    ------
    RoleError
        Naming the missing roles, the FMU each expects and the system's location.
    """
    out: dict[str, str] = {}
    for c in system.components:
        role = MODEL_ROLES.get(model_of(c))
        if role is not None:
            out.setdefault(role, c.name)
    missing = [r for r in required if r not in out]
    if missing:
        want: dict[str, str] = {}
        for model, role in MODEL_ROLES.items():
            want[role] = f"{want[role]} or {model}" if role in want else model
        where = getattr(system, "location", None) or getattr(system, "name", "system")
        raise RoleError(f"{where}: no component for {', '.join(missing)} (expected a component whose FMU is "
                        + ", ".join(want.get(m, m) for m in missing)
                        + f"; components: {', '.join(c.name for c in system.components)})")
    return out


def controller_params(system: Any) -> tuple[str, dict[str, Any]]:
    """Name and explicit parameters of the first PpcController component
    (``("controller", {})`` if there is none)."""
    name = by_model(system).get("PpcController")
    if name is None:
        return "controller", {}
    return name, dict(system.component(name).parameters)
