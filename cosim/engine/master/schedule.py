"""What one macro-step does, as data: the :class:`Schedule` of set, step and get
operations that both executors (:mod:`.codegen`, :mod:`.execute`) run, built by
:func:`jacobi` or :func:`gauss_seidel` (``docs/architecture.md``, "The schedule
and its observers", defines both, with per-component rates).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

__all__ = ["Op", "Schedule", "jacobi", "gauss_seidel", "BUILDERS", "build"]


@dataclass(frozen=True)
class Op:
    """One operation on one component, due at macro-steps ``n`` with ``n % every == phase``.

    Attributes
    ----------
    call
        ``"set"`` (copy the connected outputs into its inputs and set them),
        ``"step"`` (``fmi2DoStep`` over ``[t_n, t_n + every*h]``) or ``"get"``
        (read its connected outputs, and its recorded variables if it is
        multi-rate, into the buffers).
    unit
        Component name.
    every
        The component's rate: macro-steps per step of its own.
    phase
        ``0`` for set and step; ``every - 1`` for get (the outputs are read in
        the macro-step that ends where the component has advanced to).
    """

    call: str
    unit: str
    every: int = 1
    phase: int = 0

    def due(self, n: int) -> bool:
        """True if the operation runs in macro-step ``n`` (from ``t_n`` to ``t_{n+1}``)."""
        return self.every == 1 or n % self.every == self.phase


@dataclass(frozen=True)
class Schedule:
    """The operations of one macro-step, in order, and the rates they use.

    Attributes
    ----------
    algorithm
        The name of the builder that made it.
    ops
        In execution order; an op whose :meth:`Op.due` is false is skipped.
    rates
        Component name -> macro-steps per step of its own (1: every step).
    """

    algorithm: str
    ops: tuple[Op, ...]
    rates: Mapping[str, int]

    @property
    def period(self) -> int:
        """Macro-steps after which the pattern of due operations repeats."""
        import math

        return math.lcm(*self.rates.values()) if self.rates else 1

    def due(self, n: int) -> list[Op]:
        """The operations of macro-step ``n``."""
        return [op for op in self.ops if op.due(n)]


def _set(name: str, k: int) -> Op:
    return Op("set", name, k, 0)


def _step(name: str, k: int) -> Op:
    return Op("step", name, k, 0)


def _get(name: str, k: int) -> Op:
    return Op("get", name, k, k - 1)


def jacobi(components: Sequence[str], rates: Mapping[str, int]) -> Schedule:
    """Set all due inputs, then step all due components, then get all due outputs."""
    ops = [_set(c, rates[c]) for c in components] + [_step(c, rates[c]) for c in components] + \
        [_get(c, rates[c]) for c in components]
    return Schedule("jacobi", tuple(ops), dict(rates))


def gauss_seidel(order: Sequence[str], rates: Mapping[str, int]) -> Schedule:
    """Per component in ``order``: set its inputs, step it, get its outputs (each when due)."""
    ops = []
    for c in order:
        ops += [_set(c, rates[c]), _step(c, rates[c]), _get(c, rates[c])]
    return Schedule("gauss-seidel", tuple(ops), dict(rates))


#: Algorithm name -> builder taking (components, in stepping order for Gauss-Seidel; rates).
BUILDERS: dict[str, Callable[[Sequence[str], Mapping[str, int]], Schedule]] = {
    "jacobi": jacobi, "gauss-seidel": gauss_seidel}


def build(algorithm: str, components: Sequence[str], order: Sequence[str], rates: Mapping[str, int]) -> Schedule:
    """The schedule of ``algorithm``: Jacobi over ``components``, Gauss-Seidel over ``order``."""
    return BUILDERS[algorithm](order if algorithm == "gauss-seidel" else components, rates)
