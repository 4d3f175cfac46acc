"""Typed ports of the project's FMUs, as data (OSP Interface Specification groups).

Each FMU's ports are a tuple of :class:`Port` under its model identifier in
:data:`PORTS`.  A port is an OSP-IS variable group (OspModelDescription 1.0.1):
a ``kind`` (``"Force"``, ``"Torque"``, ``"LinearVelocity"``,
``"AngularVelocity"``, ``"LinearDisplacement"``, ``"AngularDisplacement"`` or
``"Generic"``), a ``name`` unique in the FMU, and members: :class:`Member`
(an FMU variable name and an optional axis ``"x"``, ``"y"``, ``"z"``) or, in
a Generic group, nested ports.  A typed group holds at most 3 variables.

The build (:func:`cosim.build.build_one`) turns these tables into
``<modelIdentifier>_OspModelDescription.xml`` beside each FMU, taking every
member's unit from the FMU's own model description, so units are declared
once (in the slave's variable table).  Adding an FMU is one entry here.

Conventions (our choice, after the OSP-IS use cases of DNV and SINTEF, e.g.
``ThMPC_OspModelDescription.xml``: a wrench is a Generic group of a Force and a
Torque):

- wrench ``<p>`` (``tau``, ``wave``): Generic ``<p>`` of Force ``<p>.force``
  (X, Y, Z on axes x, y, z) and Torque ``<p>.torque`` (K, M, N on x, y, z),
  body frame, with the components the FMU has;
- velocities ``nu``: Generic ``nu`` of LinearVelocity ``nu.linear`` (u, v, w)
  and AngularVelocity ``nu.angular`` (p, q, r), body frame;
- pose: Generic ``pose`` of Generic ``pose.R`` (the 9 entries of R = [n o t],
  row by row; a rotation matrix has no OSP-IS type) and LinearDisplacement
  ``pose.position`` (x, y, z, inertial).  The Euler angles are a separate
  AngularDisplacement ``euler`` (roll, pitch, yaw on x, y, z): they are
  display-only outputs derived from R, which no consumer needs;
- current: LinearVelocity ``current`` (x, y, z, inertial);
- reference: LinearDisplacement ``ref`` (x, y, z, inertial).

The underactuated controllers read only the actuated velocities u, q, r, so
their ``nu`` has three members; the plant offers the same three as
``nu.actuated`` beside the full ``nu``.

Actuator level (REMUS 100 and its allocator): propeller speed [rpm] and fin
angles [rad] have no OSP-IS type, so the commands are a Generic ``cmd``
(``cmd.n``, ``cmd.delta_r``, ``cmd.delta_s``, no axes), the same group on the
allocator's output and on the plant's input.  The plant's actuator state is a
Generic ``act`` of the same three (``act.*``) and, nested, the wrench they
produce (Force ``act.force``, Torque ``act.torque``).  The velocity through
the water ``nu_r`` (u, v, w) is a Generic of one LinearVelocity, like the
allocator's input ``nu``, so ``plant.nu_r -> allocator.nu`` connects as ports.
"""

from __future__ import annotations

from typing import NamedTuple, Union

__all__ = ["Member", "Port", "PORTS", "wrench", "velocities", "pose", "euler", "vector", "actuators", "ports_of"]

#: Axis of each SNAME symbol: forces X Y Z and torques K M N; velocities u v w and p q r.
AXIS = {"X": "x", "Y": "y", "Z": "z", "K": "x", "M": "y", "N": "z",
        "u": "x", "v": "y", "w": "z", "p": "x", "q": "y", "r": "z"}


class Member(NamedTuple):
    """One variable of a port: the FMU variable name and its axis (or None)."""

    ref: str
    axis: str | None = None


class Port(NamedTuple):
    """An OSP-IS variable group: its type, its name and its members in order."""

    kind: str
    name: str
    members: tuple[Union[Member, "Port"], ...]


def vector(kind: str, name: str, refs: tuple[str, ...] | list[str], axes: str = "xyz") -> Port:
    """A typed group of up to 3 variables on the given axes (``"xyz"`` by default)."""
    return Port(kind, name, tuple(Member(r, a) for r, a in zip(refs, axes)))


def wrench(prefix: str, components: str) -> Port:
    """Generic ``prefix`` of Force (X, Y, Z present) and Torque (K, M, N present).

    ``wrench("tau", "XMN")``: Force ``tau.force`` [tau.X on x], Torque
    ``tau.torque`` [tau.M on y, tau.N on z].
    """
    parts = []
    for kind, sub, letters in (("Force", "force", "XYZ"), ("Torque", "torque", "KMN")):
        mine = [c for c in components if c in letters]
        if mine:
            parts.append(Port(kind, f"{prefix}.{sub}", tuple(Member(f"{prefix}.{c}", AXIS[c]) for c in mine)))
    return Port("Generic", prefix, tuple(parts))


def velocities(name: str, refs: dict[str, str]) -> Port:
    """Generic ``name`` of LinearVelocity (u, v, w present) and AngularVelocity (p, q, r).

    ``refs`` maps SNAME symbols to FMU variables: ``{"u": "nu.u", "q": "nu.q"}``.
    """
    parts = []
    for kind, sub, letters in (("LinearVelocity", "linear", "uvw"), ("AngularVelocity", "angular", "pqr")):
        mine = [c for c in letters if c in refs]
        if mine:
            parts.append(Port(kind, f"{name}.{sub}", tuple(Member(refs[c], AXIS[c]) for c in mine)))
    return Port("Generic", name, tuple(parts))


def pose(prefix: str = "pose") -> Port:
    """Generic ``pose``: Generic ``pose.R`` (R11..R33) and LinearDisplacement ``pose.position``."""
    rot = Port("Generic", f"{prefix}.R", tuple(Member(f"{prefix}.R{i}{j}") for i in (1, 2, 3) for j in (1, 2, 3)))
    return Port("Generic", prefix, (rot, vector("LinearDisplacement", f"{prefix}.position",
                                                [f"{prefix}.{c}" for c in "xyz"])))


def euler(prefix: str = "pose") -> Port:
    """AngularDisplacement ``euler``: the ZYX angles roll, pitch, yaw on x, y, z."""
    return vector("AngularDisplacement", "euler", [f"{prefix}.roll", f"{prefix}.pitch", f"{prefix}.yaw"])


def actuators(prefix: str, wrench_too: bool = False) -> Port:
    """Generic ``prefix`` of the propeller speed and fin angles ``<prefix>.n``,
    ``<prefix>.delta_r``, ``<prefix>.delta_s`` (no OSP-IS type, no axes) and,
    with ``wrench_too``, the wrench they produce (``<prefix>.X``, ``.M``, ``.N``)
    as Force ``<prefix>.force`` and Torque ``<prefix>.torque``."""
    own = tuple(Member(f"{prefix}.{n}") for n in ("n", "delta_r", "delta_s"))
    nested = wrench(prefix, "XMN").members if wrench_too else ()
    return Port("Generic", prefix, own + nested)


_NU_ALL = {c: f"nu.{c}" for c in "uvwpqr"}
_NU_ACTUATED = {c: f"nu.{c}" for c in "uqr"}
_CONTROLLER_IN = (
    pose(),
    velocities("nu", _NU_ACTUATED),
    vector("LinearDisplacement", "ref", ["ref.x", "ref.y", "ref.z"]),
)

#: Ports of every FMU, by model identifier.
PORTS: dict[str, tuple[Port, ...]] = {
    "AuvPlant": (
        wrench("tau", "XMN"),
        wrench("wave", "XYZKMN"),
        vector("LinearVelocity", "current", ["current.x", "current.y", "current.z"]),
        pose(),
        euler(),
        velocities("nu", _NU_ALL),
        velocities("nu.actuated", _NU_ACTUATED),
    ),
    "PpcController": (
        *_CONTROLLER_IN,
        wrench("tau", "XMN"),
        velocities("cmd", {"u": "cmd.u_d", "q": "cmd.q_d", "r": "cmd.r_d"}),
    ),
    # the baseline: PpcController's inputs and wrench, so a system swaps one for the other
    # without touching a port connection (its cmd.u_d alone is no velocity group: no cmd port)
    "LosPidController": (
        *_CONTROLLER_IN,
        wrench("tau", "XMN"),
    ),
    "OceanDisturbance": (
        vector("LinearVelocity", "current", ["current.x", "current.y", "current.z"]),
        wrench("wave", "XYZKMN"),
    ),
    "ReferenceTrajectory": (
        vector("LinearDisplacement", "ref", ["ref.x", "ref.y", "ref.z"]),
    ),
    "Remus100Plant": (
        actuators("cmd"),
        wrench("wave", "XYZKMN"),
        vector("LinearVelocity", "current", ["current.x", "current.y", "current.z"]),
        pose(),
        euler(),
        velocities("nu", _NU_ALL),
        velocities("nu.actuated", _NU_ACTUATED),
        velocities("nu_r", {c: f"nu_r.{c}" for c in "uvw"}),
        actuators("act", wrench_too=True),
    ),
    "WrenchAllocator": (
        wrench("tau", "XMN"),
        velocities("nu", {c: f"nu.{c}" for c in "uvw"}),
        actuators("cmd"),
        wrench("alloc", "XMN"),
    ),
}


def ports_of(model: str) -> tuple[Port, ...]:
    """The ports of ``model`` (empty if it declares none)."""
    return PORTS.get(model, ())
