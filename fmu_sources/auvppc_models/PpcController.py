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
(episodes), ``funnel.first_exit_time`` / ``funnel.first_exit_channel`` give
the first one (-1 s and 0 until then) and each episode is logged once, when it
starts (``auvppc.funnel.FunnelMonitor`` keeps the books).

Input start values: the paper scenario's start (p(0) = (-65, -15, 5) m,
R(0) = yaw +90 deg, at rest) and its reference at t = 0, (-50, 0, 0) m
(``auvppc.paper``), an admissible initial state: alone, with nothing set, the
controller runs and returns the paper's t = 0 wrench.  A connected run sets
the inputs before ``fmi2ExitInitializationMode``, so they change nothing there.

A finite but absurd input (``pose.x = 1e300``) that makes an output
non-finite is refused by the template: ``fmi2Discard`` with a message naming
the outputs and the inputs.
"""

from auvppc import paper
from auvppc.control import CHANNELS, PpcLaw, PpcParams, admissibility_problems
from auvppc.funnel import NO_EXIT_CHANNEL, NO_EXIT_TIME, FunnelMonitor
from auvppc_fmi import V, span, value_references
from auvppc_fmi.variables import controller_inputs
from auvppc_fmi import AuvFmuBase as Fmi2Slave  # the pythonfmu loader looks for "(Fmi2Slave)"
from pythonfmu.enums import Fmi2Status

_D = PpcParams()
_RHO_UNIT = {"d": "m", "o": "1", "t": "1", "u": "m/s", "q": "rad/s", "r": "rad/s"}
_K_UNIT = {"d": "m/s", "o": "rad/s", "t": "rad/s", "u": "N", "q": "N.m", "r": "N.m"}
_WHAT = {"d": "distance e_d", "o": "transverse orientation e_o", "t": "vertical orientation e_t",
         "u": "surge velocity u - u_d", "q": "pitch rate q - q_d", "r": "yaw rate r - r_d"}

_R_NAMES = tuple(f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))

VARIABLES = (
    *controller_inputs(paper.P0, paper.R0, paper.UQR0, paper.REF0),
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
    *(V(f"k_{c}", "Real", "parameter", _K_UNIT[c], f"gain k_{c} of eqs. (15)-(16) (> 0)", getattr(_D, f"k_{c}"),
        min=0.0) for c in CHANNELS),
    *(v for c in CHANNELS for v in (
        V(f"rho_{c}_0", "Real", "parameter", _RHO_UNIT[c], f"rho_{c}(0) of the {_WHAT[c]} funnel",
          getattr(_D, f"rho_{c}_0"), min=0.0, max=1.0 if c in "ot" else None),  # conditions b, c: < 1
        V(f"rho_{c}_inf", "Real", "parameter", _RHO_UNIT[c], f"steady-state rho_{c}",
          getattr(_D, f"rho_{c}_inf"), min=0.0),
        V(f"l_{c}", "Real", "parameter", "1/s", f"convergence rate of rho_{c}", getattr(_D, f"l_{c}"), min=0.0))),
    V("rho_low", "Real", "parameter", "m", "lower bound of e_d (underline rho_d of the paper, > 0)", _D.rho_low,
      min=0.0),
    V("strict", "Boolean", "parameter", None, "fail the step on a funnel exit instead of saturating", False),
    # added after the parameters, so that every earlier value reference stays what it was
    V("funnel.first_exit_time", "Real", "output", "s",
      f"time of the first funnel exit; {NO_EXIT_TIME:g} until one happens"),
    V("funnel.first_exit_channel", "Integer", "output", None,
      "channel of the first funnel exit: 0 = none yet, 1..6 = d, o, t, u, q, r"),
)

# Named value references (the Reference-FMUs' config.h), derived from the table above.
VR = value_references(VARIABLES)
_POSE = span(VARIABLES, ["pose.x", "pose.y", "pose.z"])
_ROT = span(VARIABLES, [f"pose.{n}" for n in _R_NAMES])
_UQR = span(VARIABLES, ["nu.u", "nu.q", "nu.r"])
_REF = span(VARIABLES, ["ref.x", "ref.y", "ref.z"])
#: the law's outputs in the order of PpcLaw.evaluate: tau, err, cmd, xi, rho
_LAW_OUT = span(VARIABLES, ["tau.X", "tau.M", "tau.N", "err.e_d", "err.e_o", "err.e_t", "cmd.u_d", "cmd.q_d",
                            "cmd.r_d", *(f"xi.{c}" for c in CHANNELS), *(f"rho.{c}" for c in CHANNELS)])
_PEAKS = span(VARIABLES, [f"xi_peak.{c}" for c in CHANNELS])
_OK = VR["funnel.ok"]
_VIOLATIONS = VR["funnel.violations"]
_FIRST_T = VR["funnel.first_exit_time"]
_FIRST_CH = VR["funnel.first_exit_channel"]
_STRICT = VR["strict"]
_X, _Y, _Z = (VR[f"pose.{c}"] for c in "xyz")
_U, _Q, _R = VR["nu.u"], VR["nu.q"], VR["nu.r"]
_XD, _YD, _ZD = (VR[f"ref.{c}"] for c in "xyz")
_PARAM_NAMES = tuple(f.name for f in PpcParams.__dataclass_fields__.values())


class PpcController(Fmi2Slave):
    """Model-free prescribed performance tracking controller, eqs. (15)-(16)."""

    VARIABLES = VARIABLES
    FEEDTHROUGH = True
    # the law's outputs; the funnel bookkeeping (finite by construction) is written at the commit
    STEP_OUTPUTS = _LAW_OUT

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._law = None
        self._strict = False
        self._mon = FunnelMonitor()
        self._pending = None
        v = self._v
        v[_FIRST_T] = NO_EXIT_TIME
        v[_FIRST_CH] = NO_EXIT_CHANNEL
        v[_OK] = True

    def _evaluate(self, t):
        v = self._v
        return self._law.evaluate(t - self._t_start, v[_X], v[_Y], v[_Z], v[_ROT], v[_U], v[_Q], v[_R],
                                  v[_XD], v[_YD], v[_ZD])

    def _write(self, out, track: bool = True):
        """Write the law's outputs; ``track`` also updates the running peaks."""
        tau, err, cmd, xi, rho, violated = out
        v = self._v
        v[_LAW_OUT] = tau + err + cmd + xi + rho
        mon = self._mon
        if track:
            mon.track_peaks(xi)
            v[_PEAKS] = mon.peaks
        v[_OK] = not violated
        v[_VIOLATIONS] = mon.violations
        v[_FIRST_T] = mon.first_exit_time
        v[_FIRST_CH] = mon.first_exit_channel

    def _refresh_outputs(self):
        # outputs read after a set: the law on the new inputs at the current time, no bookkeeping
        self._write(self._evaluate(self._t), track=False)

    def _init_outputs(self):
        try:
            P = PpcParams(**self.params(_PARAM_NAMES))
            if not P.problems():
                self._law = PpcLaw(P)
                self._mon = FunnelMonitor()
                self._write(self._evaluate(self._t))
        except Exception:
            pass  # provisional outputs only; exitInitializationMode reports problems

    def _init_model(self):
        P = PpcParams(**self.params(_PARAM_NAMES))
        v = self._v
        problems = admissibility_problems(P, v[_POSE], v[_ROT], v[_UQR], v[_REF])
        if problems:
            return problems
        self._law = PpcLaw(P)
        self._strict = bool(v[_STRICT])
        self._mon = FunnelMonitor()
        self._write(self._evaluate(self._t))
        return []

    def _step_model(self, t, h):
        v = self._v  # _evaluate inlined: this runs once per step
        tau, err, cmd, xi, rho, violated = self._law.evaluate(t - self._t_start, v[_X], v[_Y], v[_Z], v[_ROT], v[_U],
                                                              v[_Q], v[_R], v[_XD], v[_YD], v[_ZD])
        if violated and self._strict:
            self._error(f"funnel exit at t = {t!r} s: {_detail(xi, violated)} >= 1 (strict = true); "
                        f"widen the performance functions, lower the step size or set strict = false")
            return None
        self._pending = (t, xi, violated)
        return tau + err + cmd + xi + rho

    def _commit_step(self):
        # the funnel bookkeeping, once the template has accepted the law's outputs
        t, xi, violated = self._pending
        mon = self._mon
        change = mon.update(t, xi, violated)
        v = self._v
        v[_OK] = not violated  # every step: a feedthrough read in between may have written it
        v[_PEAKS] = mon.peaks
        if change:  # rare: an episode starts or ends
            self._episode(change, t, xi, violated)

    def _episode(self, change, t, xi, violated):
        """Log the start (``change`` > 0) or the end (< 0) of a funnel episode at ``t``; at a start,
        write the counters and the first exit, which change only then."""
        mon = self._mon
        if change > 0:
            self.log(f"{self.modelName} '{self.instance_name}': funnel exit #{mon.violations} at "
                     f"t = {t!r} s: {_detail(xi, violated)} >= 1; xi saturated at +-(1 - 1e-3) until it re-enters",
                     Fmi2Status.warning)
            v = self._v
            v[_VIOLATIONS] = mon.violations
            v[_FIRST_T] = mon.first_exit_time
            v[_FIRST_CH] = mon.first_exit_channel
        else:
            self.log(f"{self.modelName} '{self.instance_name}': back inside the funnel at t = {t!r} s",
                     Fmi2Status.ok)

    def _hidden_state(self):
        return {"monitor": self._mon.get_state(), "strict": self._strict,
                "params": None if self._law is None else self.params(_PARAM_NAMES)}

    def _restore_hidden(self, s):
        mon = FunnelMonitor()
        mon.set_state(s["monitor"])
        self._mon = mon
        self._strict = s["strict"]
        self._law = None if s["params"] is None else PpcLaw(PpcParams(**s["params"]))


def _detail(xi, violated) -> str:
    """``|xi_c| = ...`` of the channels outside their funnel."""
    return ", ".join(f"|xi_{c}| = {abs(xi[CHANNELS.index(c)]):.4g}" for c in violated)
