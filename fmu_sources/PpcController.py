"""PpcController: the model-free prescribed performance law, eqs. (15)-(16), as an FMU.

Inputs: the pose (position and R), the actuated velocities u, q, r only (no
sway, heave or roll: the paper's point) and the desired position only (no
derivative of the reference).  In ``doStep(t_k, h)`` it evaluates the law on
the inputs at t_k and holds the wrench over [t_k, t_k + h] (sample and hold);
under a Gauss-Seidel master that steps it before the plant, the plant
integrates [t_k, t_k + h] with the wrench of the state at t_k.  Outputs read
after new inputs are set (before the ``doStep``) are the law on those inputs
at t_k (direct feedthrough); the funnel bookkeeping happens in ``doStep``.

Funnel exit (|xi| >= 1 at a communication point): with ``strict`` the step is
discarded with an error; otherwise xi is saturated at +-(1 - 1e-3) for the
law, ``funnel.ok`` goes false, ``funnel.violations`` counts the exits
(episodes) and each episode is logged once, when it starts.
"""

from auvppc.control import CHANNELS, PpcLaw, PpcParams, admissibility_problems
from auvppc_fmi import V
from auvppc_fmi import AuvFmuBase as Fmi2Slave  # the pythonfmu loader looks for "(Fmi2Slave)"
from pythonfmu.enums import Fmi2Status

_D = PpcParams()
_RHO_UNIT = {"d": "m", "o": "1", "t": "1", "u": "m/s", "q": "rad/s", "r": "rad/s"}
_K_UNIT = {"d": "m/s", "o": "rad/s", "t": "rad/s", "u": "N", "q": "N.m", "r": "N.m"}
_WHAT = {"d": "distance e_d", "o": "transverse orientation e_o", "t": "vertical orientation e_t",
         "u": "surge velocity u - u_d", "q": "pitch rate q - q_d", "r": "yaw rate r - r_d"}

VARIABLES = (
    *(V(f"pose.{c}", "Real", "input", "m", f"vehicle position {c}, inertial", 0.0) for c in "xyz"),
    *(V(f"pose.R{i}{j}", "Real", "input", "1", f"rotation matrix R = [n o t], row {i}, column {j}",
        1.0 if i == j else 0.0) for i in (1, 2, 3) for j in (1, 2, 3)),
    V("nu.u", "Real", "input", "m/s", "surge velocity (actuated)", 0.0),
    V("nu.q", "Real", "input", "rad/s", "pitch rate (actuated)", 0.0),
    V("nu.r", "Real", "input", "rad/s", "yaw rate (actuated)", 0.0),
    *(V(f"ref.{c}", "Real", "input", "m", f"desired position {c}_d, inertial", 0.0) for c in "xyz"),
    V("tau.X", "Real", "output", "N", "surge force X, eq. (16)"),
    V("tau.M", "Real", "output", "N.m", "pitch torque M, eq. (16)"),
    V("tau.N", "Real", "output", "N.m", "yaw torque N, eq. (16)"),
    V("err.e_d", "Real", "output", "m", "distance error e_d = |p_d - p|, eq. (11)"),
    V("err.e_o", "Real", "output", "1", "transverse orientation error e_o, eq. (13)"),
    V("err.e_t", "Real", "output", "1", "vertical orientation error e_t, eq. (14)"),
    V("cmd.u_d", "Real", "output", "m/s", "desired surge velocity u_d, eq. (15)"),
    V("cmd.q_d", "Real", "output", "rad/s", "desired pitch rate q_d, eq. (15)"),
    V("cmd.r_d", "Real", "output", "rad/s", "desired yaw rate r_d, eq. (15)"),
    *(V(f"xi.{c}", "Real", "output", "1", f"normalized {_WHAT[c]} error xi_{c}, eqs. (17)-(18), before saturation")
      for c in CHANNELS),
    *(V(f"rho.{c}", "Real", "output", _RHO_UNIT[c], f"performance function rho_{c}(t) of the {_WHAT[c]}")
      for c in CHANNELS),
    *(V(f"xi_peak.{c}", "Real", "output", "1", f"peak |xi_{c}| over all communication points so far")
      for c in CHANNELS),
    V("funnel.ok", "Boolean", "output", None, "true while every |xi| < 1 at this communication point"),
    V("funnel.violations", "Integer", "output", None, "number of funnel exits (episodes) so far"),
    *(V(f"k_{c}", "Real", "parameter", _K_UNIT[c], f"gain k_{c} of eqs. (15)-(16) (> 0)", getattr(_D, f"k_{c}"))
      for c in CHANNELS),
    *(v for c in CHANNELS for v in (
        V(f"rho_{c}_0", "Real", "parameter", _RHO_UNIT[c], f"rho_{c}(0) of the {_WHAT[c]} funnel",
          getattr(_D, f"rho_{c}_0")),
        V(f"rho_{c}_inf", "Real", "parameter", _RHO_UNIT[c], f"steady-state rho_{c}",
          getattr(_D, f"rho_{c}_inf")),
        V(f"l_{c}", "Real", "parameter", "1/s", f"convergence rate of rho_{c}", getattr(_D, f"l_{c}")))),
    V("rho_low", "Real", "parameter", "m", "lower bound of e_d (underline rho_d of the paper, > 0)", _D.rho_low),
    V("strict", "Boolean", "parameter", None, "fail the step on a funnel exit instead of saturating", False),
)

_N_IN = 18
_OUT0 = 18
_PARAM_NAMES = tuple(f.name for f in PpcParams.__dataclass_fields__.values())


class PpcController(Fmi2Slave):
    """Model-free prescribed performance tracking controller, eqs. (15)-(16)."""

    VARIABLES = VARIABLES
    FEEDTHROUGH = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._law = None
        self._strict = False
        self._violations = 0
        self._in_episode = False
        self._peak = [0.0] * 6

    def _evaluate(self, t):
        v = self._v
        R = v[3:12]
        return self._law.evaluate(t - self._t_start, v[0], v[1], v[2], R, v[12], v[13], v[14],
                                  v[15], v[16], v[17])

    def _write(self, out, track: bool = True):
        """Write the law's outputs; ``track`` also updates the running peaks."""
        tau, err, cmd, xi, rho, violated = out
        v = self._v
        v[_OUT0:_OUT0 + 21] = tau + err + cmd + xi + rho
        if track:
            pk = self._peak
            for i in range(6):
                a = abs(xi[i])
                if a > pk[i]:
                    pk[i] = a
            v[_OUT0 + 21:_OUT0 + 27] = pk
        v[_OUT0 + 27] = not violated
        v[_OUT0 + 28] = self._violations

    def _refresh_outputs(self):
        # outputs read after a set: the law on the new inputs at the current time, no bookkeeping
        self._write(self._evaluate(self._t), track=False)

    def _init_outputs(self):
        try:
            P = PpcParams(**self.params(_PARAM_NAMES))
            if not P.problems():
                self._law = PpcLaw(P)
                self._peak = [0.0] * 6
                self._write(self._evaluate(self._t))
        except Exception:
            pass  # provisional outputs only; exitInitializationMode reports problems

    def _init_model(self):
        P = PpcParams(**self.params(_PARAM_NAMES))
        v = self._v
        problems = admissibility_problems(P, v[0:3], v[3:12], (v[12], v[13], v[14]), v[15:18])
        if problems:
            return problems
        self._law = PpcLaw(P)
        self._strict = bool(v[self.vr("strict")])
        self._violations = 0
        self._in_episode = False
        self._peak = [0.0] * 6
        self._write(self._evaluate(self._t))
        return []

    def _step_model(self, t, h):
        out = self._evaluate(t)
        violated = out[5]
        if violated:
            xi = out[3]
            detail = ", ".join(f"|xi_{c}| = {abs(xi[CHANNELS.index(c)]):.4g}" for c in violated)
            if self._strict:
                self._error(f"funnel exit at t = {t!r} s: {detail} >= 1 (strict = true); "
                            f"widen the performance functions, lower the step size or set strict = false")
                return False
            if not self._in_episode:
                self._violations += 1
                self._in_episode = True
                self.log(f"{self.modelName} '{self.instance_name}': funnel exit #{self._violations} at "
                         f"t = {t!r} s: {detail} >= 1; xi saturated at +-(1 - 1e-3) until it re-enters",
                         Fmi2Status.warning)
        elif self._in_episode:
            self._in_episode = False
            self.log(f"{self.modelName} '{self.instance_name}': back inside the funnel at t = {t!r} s",
                     Fmi2Status.ok)
        self._write(out)
        return True

    def _hidden_state(self):
        return {"violations": self._violations, "episode": self._in_episode, "strict": self._strict,
                "peak": list(self._peak),
                "params": None if self._law is None else self.params(_PARAM_NAMES)}

    def _restore_hidden(self, s):
        self._violations = s["violations"]
        self._in_episode = s["episode"]
        self._strict = s["strict"]
        self._peak = list(s["peak"])
        self._law = None if s["params"] is None else PpcLaw(PpcParams(**s["params"]))
