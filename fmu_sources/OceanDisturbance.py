"""OceanDisturbance: ocean current and wave wrenches for the AUV plant, as an FMU.

Current: a constant inertial vector plus an optional first-order
Gauss-Markov drift of speed and direction (off by default).  Waves: per DOF,
``n_sines`` sinusoids with seeded random amplitude, frequency (rad/s) and
phase, scaled by a per-DOF gain.  Outputs after ``doStep(t, h)`` are the
values at t + h.  The same ``seed`` gives bitwise the same outputs.
"""

from auvppc import disturbance as dist
from auvppc.disturbance import WAVE_DOFS, DisturbanceParams
from auvppc_fmi import V
from auvppc_fmi import AuvFmuBase as Fmi2Slave  # the pythonfmu loader looks for "(Fmi2Slave)"

_D = DisturbanceParams()
_DOF_UNIT = {"X": "N", "Y": "N", "Z": "N", "K": "N.m", "M": "N.m", "N": "N.m"}
_DOF_WHAT = {"X": "surge force", "Y": "sway force", "Z": "heave force", "K": "roll torque",
             "M": "pitch torque", "N": "yaw torque"}

VARIABLES = (
    *(V(f"current.{c}", "Real", "output", "m/s", f"ocean current, inertial {c}") for c in "xyz"),
    *(V(f"wave.{d}", "Real", "output", _DOF_UNIT[d], f"wave {_DOF_WHAT[d]}, body frame") for d in WAVE_DOFS),
    V("current_x", "Real", "parameter", "m/s", "constant current, inertial x (paper: 0)", _D.current_x),
    V("current_y", "Real", "parameter", "m/s", "constant current, inertial y (paper: -2.5)", _D.current_y),
    V("current_z", "Real", "parameter", "m/s", "constant current, inertial z (paper: 0)", _D.current_z),
    V("gm_speed_sigma", "Real", "parameter", "m/s",
      "stationary std of the Gauss-Markov current-speed drift (0 = off)", _D.gm_speed_sigma),
    V("gm_dir_sigma", "Real", "parameter", "rad",
      "stationary std of the Gauss-Markov current-direction drift about z (0 = off)", _D.gm_dir_sigma),
    V("gm_tau", "Real", "parameter", "s", "correlation time of the Gauss-Markov drifts (> 0)", _D.gm_tau),
    V("n_sines", "Integer", "parameter", None, "number of sinusoids per DOF (paper: 3)", _D.n_sines),
    V("amp_min", "Real", "parameter", "1", "smallest sinusoid amplitude, in N or N.m before the gain "
      "(paper: 0.1)", _D.amp_min),
    V("amp_max", "Real", "parameter", "1", "largest sinusoid amplitude, in N or N.m before the gain "
      "(paper: 1, >= amp_min)", _D.amp_max),
    V("freq_min", "Real", "parameter", "rad/s", "smallest sinusoid frequency (paper: 0.01, unit not stated; "
      "read as rad/s)", _D.freq_min),
    V("freq_max", "Real", "parameter", "rad/s", "largest sinusoid frequency (paper: 0.1, >= freq_min)",
      _D.freq_max),
    *(V(f"gain_{d}", "Real", "parameter", "1", f"gain on the wave {_DOF_WHAT[d]} (scale to the vehicle)", 1.0)
      for d in WAVE_DOFS),
    V("seed", "Integer", "parameter", None, "seed of the random draws (same seed, same outputs)", _D.seed),
)

_PARAM_NAMES = tuple(DisturbanceParams.__dataclass_fields__)


class OceanDisturbance(Fmi2Slave):
    """Ocean current (constant plus optional Gauss-Markov drift) and wave wrenches."""

    VARIABLES = VARIABLES

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._table = None
        self._drift = None

    def _params(self):
        p = self.params(_PARAM_NAMES)
        p["n_sines"] = int(p["n_sines"])
        p["seed"] = int(p["seed"])
        return DisturbanceParams(**p)

    def _write(self, t):
        self._v[0:9] = self._drift.current() + dist.waves(t, self._table)

    def _init_outputs(self):
        P = self._params()
        if not P.problems():
            self._table = dist.draw_waves(P)
            self._drift = dist.CurrentDrift(P)
            self._write(self._t)

    def _init_model(self):
        P = self._params()
        problems = P.problems()
        if problems:
            return problems
        self._table = dist.draw_waves(P)
        self._drift = dist.CurrentDrift(P)
        self._write(self._t)
        return []

    def _step_model(self, t, h):
        self._drift.advance(h)
        self._write(t + h)
        return True

    def _hidden_state(self):
        return None if self._drift is None else {"drift": self._drift.get_state()}

    def _restore_hidden(self, s):
        if s is None:
            self._table = self._drift = None
            return
        P = self._params()
        self._table = dist.draw_waves(P)
        self._drift = dist.CurrentDrift(P)
        dV, dpsi, (version, internal, gauss_next) = s["drift"]
        self._drift.set_state((dV, dpsi, (version, tuple(internal), gauss_next)))
