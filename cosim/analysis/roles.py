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

The first component (in declaration order) of a model of a role takes it.  :class:`Roles`
holds the names a closed-loop study needs (controller, plant, reference, allocator);
verify, campaign, compare, the study runner and the CLI all look roles up here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

__all__ = ["MODEL_ROLES", "LOOP_ROLES", "RoleError", "Roles", "model_of", "by_model", "roles", "loop_roles",
           "controller_params"]

#: Role of each of our models (our choice of names; the paper's blocks).
MODEL_ROLES: dict[str, str] = {"AuvPlant": "plant", "PpcController": "controller",
                               "OceanDisturbance": "disturbance", "ReferenceTrajectory": "reference",
                               "Remus100Plant": "plant", "LosPidController": "controller",
                               "WrenchAllocator": "allocator"}


#: The roles of the paper's closed loop: what verification needs in a scenario.
LOOP_ROLES = ("plant", "controller", "disturbance", "reference")


class RoleError(ValueError):
    """A system lacks a component that a study needs."""


@dataclass(frozen=True)
class Roles:
    """Component names of a closed loop, by the part they play.

    Parameters
    ----------
    controller, plant, reference
        Instance names of the controller (``tau.*`` out), the plant
        (``pose.*`` out) and the reference (``ref.*`` out).
    allocator
        Instance name of a wrench allocator (``sat.*`` flags), or None.
    """

    controller: str = "controller"
    plant: str = "plant"
    reference: str = "reference"
    allocator: str | None = None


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


def loop_roles(system: Any, controller: str | None = None) -> Roles:
    """The :class:`Roles` of ``system``: each role's component (:func:`roles`), the usual
    instance name where the role is missing; ``controller`` overrides the controller's name."""
    found = roles(system)
    return Roles(controller=controller or found.get("controller", "controller"),
                 plant=found.get("plant", "plant"), reference=found.get("reference", "reference"),
                 allocator=found.get("allocator"))


def controller_params(system: Any) -> tuple[str, dict[str, Any]]:
    """Name and explicit parameters of the first PpcController component
    (``("controller", {})`` if there is none)."""
    name = by_model(system).get("PpcController")
    if name is None:
        return "controller", {}
    return name, dict(system.component(name).parameters)
