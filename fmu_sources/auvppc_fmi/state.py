"""The saved FMU state of a slave: every variable, the call-sequence phase and clock, and the
model's hidden state (``_hidden_state`` / ``_restore_hidden``), as a JSON-serializable dict;
``fmi2SetFMUstate`` restores all of it or nothing, and the byte conversions never raise."""

from __future__ import annotations

import copy
import json
from typing import Any

__all__ = ["StateMixin", "INVALID_STATE"]

#: Key of the state object that marks it invalid (its value says why).
INVALID_STATE = "__invalid_fmu_state__"


class StateMixin:
    """``fmi2GetFMUstate``, ``fmi2SetFMUstate`` and their serialization, mixed into the template
    (:class:`auvppc_fmi.sequence.AuvFmuBase`), whose call sequence provides the phase constants
    (``_PHASES``, ``_ERROR``), the clock helpers and the failure policy (``_fail``, ``_refuse``)."""

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {"v": list(self._v), "phase": self._phase, "dirty": self._dirty, "t": self._t,
                    "t_start": self._t_start, "t_stop": self._t_stop, "failed": self._failed,
                    "hidden": copy.deepcopy(self._hidden_state())}
        except Exception as exc:
            self._fail("fmi2GetFMUstate", exc)
            return {INVALID_STATE: f"fmi2GetFMUstate failed in {self.modelName}"}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if self._phase is self._ERROR:
                self._refuse_in_error("fmi2SetFMUstate")
            if not isinstance(state, dict) or INVALID_STATE in state:
                why = state.get(INVALID_STATE) if isinstance(state, dict) else f"a {type(state).__name__}"
                self._refuse(f"fmi2SetFMUstate: invalid FMU state ({why}); pass a state from "
                             f"fmi2GetFMUstate or fmi2DeSerializeFMUstate of this model")
            v = state["v"]
            if not (isinstance(v, list) and len(v) == len(self.VARIABLES)) or state["phase"] not in self._PHASES:
                self._refuse(f"fmi2SetFMUstate: the state is not one of {self.modelName} "
                             f"({len(self.VARIABLES)} variables)")
            backup = self._get_fmu_state()
            try:
                self._restore_plain(state, strict=True)
            except Exception:
                self._restore_plain(backup, strict=False)
                raise
        except Exception as exc:
            self._fail("fmi2SetFMUstate", exc)

    def _restore_plain(self, s: dict, strict: bool) -> None:
        """Every field of state ``s``; a failure of the model's hidden state raises if ``strict``."""
        self._v[:] = s["v"]
        # the canonical constant, not the (equal) string a deserialized state
        # carries: the fast paths test ``self._phase is STEP``
        self._phase = self._PHASES[s["phase"]]
        self._dirty, self._t = s["dirty"], s["t"]
        self._inputs_ok = self._inputs_finite()  # the restored inputs, checked once here
        self._t_start, self._t_stop, self._failed = s["t_start"], s["t_stop"], s["failed"]
        self._t_stop_eff = self._stop_bound(self._t_stop)
        try:
            self._restore_hidden(copy.deepcopy(s["hidden"]))
        except Exception:
            if strict:
                raise

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        """JSON bytes of a state; never raises (an unserializable state gives
        the bytes of an invalid state, refused by ``fmi2SetFMUstate``)."""
        try:
            return json.dumps(state).encode("utf-8")
        except Exception as exc:
            return json.dumps({INVALID_STATE: f"unserializable FMU state: {type(exc).__name__}: {exc}"}
                              ).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> Any:
        """The state of JSON bytes; never raises (malformed bytes give an
        invalid state, refused with a message by ``fmi2SetFMUstate``)."""
        try:
            out = json.loads(bytes(state).decode("utf-8"))
            if isinstance(out, dict):
                return out
            raise ValueError(f"a JSON {type(out).__name__}, not an object")
        except Exception as exc:
            try:
                n = len(state)
            except Exception:
                n = "?"
            return {INVALID_STATE: f"malformed serialized FMU state ({n} bytes): {type(exc).__name__}: {exc}"}

    # -- hooks of the model ----------------------------------------------------
    def _hidden_state(self) -> Any:
        """The model's state beyond its variables, JSON-serializable (None: nothing)."""
        return None

    def _restore_hidden(self, state: Any) -> None:
        """Restore what :meth:`_hidden_state` returned (after a JSON round trip)."""
