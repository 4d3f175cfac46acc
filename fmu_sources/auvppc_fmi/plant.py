"""What the plant slaves share: a core state vector integrated over each step by the core's
``advance`` with the inputs held, a cost bound on one step (``MAX_SUBSTEPS`` RK4 substeps of
``h_int``), the refusal of a step whose state would not be finite, and the hidden state (state
vector, parameters, ``h_int``) saved with the FMU state."""

from __future__ import annotations

from typing import Any, Callable, ClassVar, Sequence

from .sequence import AuvFmuBase

__all__ = ["PlantSlave"]


class PlantSlave(AuvFmuBase):
    """Template of a plant slave: the state ``x`` of the core, advanced by
    ``_advance(t, x, U, arg, h, h_int)`` with ``U`` the Real inputs (in table order) and
    ``arg`` what :meth:`_compiled` makes of the parameters.

    A subclass sets ``_advance`` and ``_substeps`` (the core's, as static methods), ``H_INT``
    (the default ``h_int``) and ``STEP_COST`` (what ``MAX_SUBSTEPS`` substeps cost, for the
    refusal), and defines :meth:`_outputs_of`; its ``_init_model`` ends with
    :meth:`_set_plant`.
    """

    #: Most RK4 substeps one doStep may take (our choice: a second or a few of pure-Python RK4).
    MAX_SUBSTEPS: ClassVar[int] = 100_000
    H_INT: ClassVar[float] = 0.001
    STEP_COST: ClassVar[str] = "seconds of computation"
    HINT = "a smaller h_int, or inputs of a physical magnitude"
    _HOT = AuvFmuBase._HOT + ("_in_slice", "_advance")
    __slots__ = ("_x", "_x_next", "_par", "_arg", "_h_int", "_h_max")  # as the template's (AuvFmuBase)
    _advance: ClassVar[Callable[..., tuple]]
    _substeps: ClassVar[Callable[[float, float], int]]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._x: tuple | None = None
        self._x_next: tuple | None = None
        self._par: Any = None
        self._arg: Any = None
        self._h_int = self.H_INT
        self._h_max = self.MAX_SUBSTEPS * self.H_INT

    def _set_plant(self, x: Sequence[float] | None, par: Any, h_int: float) -> None:
        """The state vector, the parameters (JSON-serializable) and ``h_int``: what a step
        integrates with, and what the FMU state saves."""
        self._x = None if x is None else tuple(x)
        self._par = par
        self._arg = None if par is None else self._compiled(par)
        self._h_int = float(h_int)
        self._h_max = self.MAX_SUBSTEPS * self._h_int

    def _compiled(self, par: Any) -> Any:
        """What ``_advance`` takes for the parameters ``par`` (default: ``par`` itself)."""
        return par

    def _outputs_of(self, x: Sequence[float], U: Sequence[float]) -> Sequence[float]:
        """The outputs (``STEP_OUTPUTS``) at state ``x`` with the inputs ``U`` (the Real inputs in
        table order); a list or a tuple (the template copies it into the buffer)."""
        raise NotImplementedError

    def _step_model(self, t: float, h: float) -> Sequence | None:
        """The outputs at ``t + h``.  The new state is checked only when the outputs are not
        finite (or computing them raised): every state component is an output or enters one
        (``_outputs_of``), so a non-finite state gives non-finite outputs, which the template
        refuses through :meth:`_accept_step`, which names the state."""
        if h > self._h_max and self._refuse_costly_step(h):
            return None
        U = self._v[self._in_slice]
        advance = self._advance  # an instance attribute (``_HOT``): read as one, not looked up as a method
        x = advance(t, self._x, U, self._arg, h, self._h_int)
        self._x_next = x
        try:
            return self._outputs_of(x, U)
        except Exception:
            # some core functions raise on inf: a non-finite state is refused as such
            if self._refuse_non_finite_state(x, t, h):
                return None
            raise

    def _accept_step(self, y: Sequence, t: float, h: float) -> bool:
        """The template's, after the refusal of a non-finite state (which the outputs show)."""
        if self._refuse_non_finite_state(self._x_next, t, h):
            return False
        return super()._accept_step(y, t, h)

    def _refuse_non_finite_state(self, x: Sequence[float], t: float, h: float) -> bool:
        """True, after logging why, if the state ``x`` at ``t + h`` is not finite."""
        s = sum(x)
        if s - s == 0.0:
            return False
        groups = ", ".join(dict.fromkeys(f"{v.name.split('.')[0]}.*" for v in self.VARIABLES
                                         if v.causality == "output"))
        self._error(f"doStep({t!r}, {h!r}) refused: the state, and so the outputs ({groups}), would not be "
                    f"finite at t = {t + h!r} s for the finite {self._largest_inputs()}; reduce h_int or use "
                    f"inputs of a physical magnitude (the state and the outputs stay those of t = {t!r} s)")
        return True

    def _commit_step(self) -> None:
        self._x = self._x_next

    def _refuse_costly_step(self, h: float) -> bool:
        """True, after logging why, if ``doStep(h)`` needs more than ``MAX_SUBSTEPS`` substeps."""
        n = self._substeps(h, self._h_int)
        if n <= self.MAX_SUBSTEPS:
            return False
        m, h_int = self.MAX_SUBSTEPS, self._h_int
        self._error(f"step h = {h!r} s needs {n} RK4 substeps of h_int = {h_int!r} s, more than "
                    f"MAX_SUBSTEPS = {m} per doStep ({self.STEP_COST}); split the step into steps of at "
                    f"most {m * h_int!r} s or raise h_int")
        return True

    def _hidden_state(self) -> dict[str, Any]:
        return {"x": self._x, "par": self._par, "h_int": self._h_int}

    def _restore_hidden(self, s: dict[str, Any]) -> None:
        par = s["par"]
        # a JSON round trip makes tuples lists
        self._set_plant(s["x"], tuple(par) if isinstance(par, list) else par, s["h_int"])
