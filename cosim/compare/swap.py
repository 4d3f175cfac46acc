"""Put another controller in a loaded system's controller place.

Both controllers of the project (``PpcController``, ``LosPidController``)
read the same inputs (``pose.*``, ``nu.u/q/r``, ``ref.*``) and write the same
``tau.*``, so a swap changes one component and keeps every connection.
What changes with it:

- the component's ``fmu``: the other model, in the same FMU directory (a
  bare name stays bare; a path is replaced by its sibling file);
- its parameters: only those the new model declares are kept (PPC and
  LOS-PID share none), and ``parameters`` are added: for LOS-PID, those of
  its tuning rule on the scenario's nominal plant (:func:`cosim.compare.tuning.lospid_parameters`,
  which :func:`.runner.compare` passes);
- the recording: patterns on the controller that match nothing in the new
  model are dropped (the master rejects them), and the columns the
  comparison needs are added (plant pose, reference, ``tau.*``, the
  controller's ``err.*`` and ``sat.*``, the allocator's ``sat.*`` and ``alloc.*``).
"""

from __future__ import annotations

import fnmatch
from pathlib import Path
from typing import Mapping

from ..engine.system import Component, System, model_description
from ..analysis.roles import Roles

__all__ = ["CONTROLLERS", "CONTROLLER_MODELS", "roles_of", "controller_component", "swap_controller"]

#: Controller keys of ``--controllers`` -> model identifier.
CONTROLLERS: Mapping[str, str] = {"ppc": "PpcController", "los-pid": "LosPidController"}
#: Models that can stand in a controller's place (same inputs, same ``tau.*``).
CONTROLLER_MODELS = frozenset(CONTROLLERS.values())


def _model(c: Component) -> str:
    return Path(str(c.fmu)).stem


def controller_component(system: System) -> Component:
    """The system's controller: the component whose model is one of :data:`CONTROLLER_MODELS`.

    Raises
    ------
    ValueError
        If there is none, or more than one.
    """
    found = [c for c in system.components if _model(c) in CONTROLLER_MODELS]
    if len(found) != 1:
        what = "no component" if not found else f"{len(found)} components ({', '.join(c.name for c in found)})"
        raise ValueError(f"system {system.name!r}: {what} with a controller model "
                         f"({', '.join(sorted(CONTROLLER_MODELS))}); a comparison needs exactly one")
    return found[0]


def roles_of(system: System) -> Roles:
    """Who is the controller, the plant, the reference and the allocator, by model."""
    from ..analysis.roles import loop_roles

    return loop_roles(system, controller=controller_component(system).name)


def _variables(path: Path) -> tuple[set[str], set[str]]:
    """(names a recording pattern can match, parameter names) of the FMU at ``path``."""
    md = model_description(path)
    recordable = {v.name for v in md.modelVariables if v.causality in ("output", "local", "input")}
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    return recordable, params


def swap_controller(system: System, model: str, parameters: Mapping[str, float] | None = None) -> System:
    """``system`` with ``model`` in its controller's place (module docstring).

    Parameters
    ----------
    system : System
        A loaded system with one controller (:func:`controller_component`).
    model : str
        A model of :data:`CONTROLLER_MODELS`; its FMU must exist beside the
        current controller's (``ensure_built`` builds both).

    Returns
    -------
    System
        A copy named ``<name>+<model>``; the same system if the model is
        already in place (and no ``parameters`` are given).
    parameters : mapping, optional
        Parameters of the new model (its tuning); they override those kept.
    """
    if model not in CONTROLLER_MODELS:
        raise ValueError(f"cannot swap in {model!r}: not a controller model; use one of "
                         f"{', '.join(sorted(CONTROLLER_MODELS))}")
    old = controller_component(system)
    if _model(old) == model and not parameters:
        return system
    fmu = model if old.is_bare else str(Path(str(old.fmu)).with_name(f"{model}.fmu"))
    new = Component(old.name, fmu, {})
    path = system.resolve_fmu(new)
    if not path.exists():
        raise FileNotFoundError(f"cannot swap in {model}: no FMU at {path}; build it first "
                                f"(cosim.build.ensure_built)")
    names, params = _variables(path)
    unknown = sorted(set(parameters or {}) - params)
    if unknown:
        raise ValueError(f"cannot give {model} the parameters {', '.join(unknown)}: it does not declare them")
    new = Component(old.name, fmu, {**{k: v for k, v in old.parameters.items() if k in params},
                                    **dict(parameters or {})})
    roles = roles_of(system)
    c = old.name + "."
    record = [p for p in system.record
              if not (p.startswith(c) and not any(fnmatch.fnmatchcase(n, p[len(c):]) for n in names))]
    wanted = [f"{roles.plant}.pose.*", f"{roles.reference}.ref.*", f"{c}tau.*"]
    wanted += [f"{c}{g}.*" for g in ("err", "sat") if any(n.startswith(f"{g}.") for n in names)]
    if roles.allocator:
        wanted += [f"{roles.allocator}.sat.*", f"{roles.allocator}.alloc.*"]
    record += [w for w in wanted if w not in record]
    comps = [new if x.name == old.name else x for x in system.components]
    return system.replace(name=f"{system.name}+{model}", components=comps, record=tuple(record))
