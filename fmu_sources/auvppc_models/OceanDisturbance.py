"""OceanDisturbance: ocean current and wave wrenches for the AUV plant, as an FMU.

Current: a constant inertial vector plus an optional first-order
Gauss-Markov drift of speed and direction (off by default).  Waves: per DOF,
``n_sines`` sinusoids with seeded random amplitude, frequency (rad/s) and
phase, scaled by a per-DOF gain.  Outputs after ``doStep(t, h)`` are the
values at t + h.  The same ``seed`` gives bitwise the same outputs.
"""

from auvppc import disturbance as dist
from auvppc.disturbance import N_SINES_MAX, SEED_MAX, SEED_MIN, WAVE_DOFS, DisturbanceParams
from auvppc_fmi import V, span, value_references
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
      "stationary std of the Gauss-Markov current-speed drift (0 = off)", _D.gm_speed_sigma, min=0.0),
    V("gm_dir_sigma", "Real", "parameter", "rad",
      "stationary std of the Gauss-Markov current-direction drift about z (0 = off)", _D.gm_dir_sigma, min=0.0),
    V("gm_tau", "Real", "parameter", "s", "correlation time of the Gauss-Markov drifts (> 0)", _D.gm_tau, min=0.0),
    V("n_sines", "Integer", "parameter", None, f"number of sinusoids per DOF (paper: 3; at most {N_SINES_MAX})",
      _D.n_sines, min=0, max=N_SINES_MAX),
    V("amp_min", "Real", "parameter", "1", "smallest sinusoid amplitude, in N or N.m before the gain "
      "(paper: 0.1)", _D.amp_min),
    V("amp_max", "Real", "parameter", "1", "largest sinusoid amplitude, in N or N.m before the gain "
      "(paper: 1, >= amp_min)", _D.amp_max),
    V("freq_min", "Real", "parameter", "rad/s", "smallest sinusoid frequency (paper: 0.01, unit not stated; "
      "read as rad/s)", _D.freq_min, min=0.0),
    V("freq_max", "Real", "parameter", "rad/s", "largest sinusoid frequency (paper: 0.1, >= freq_min)",
      _D.freq_max, min=0.0),
    *(V(f"gain_{d}", "Real", "parameter", "1", f"gain on the wave {_DOF_WHAT[d]} (scale to the vehicle)", 1.0)
      for d in WAVE_DOFS),
    V("seed", "Integer", "parameter", None, "seed of the random draws (same seed, same outputs)", _D.seed,
      min=SEED_MIN, max=SEED_MAX),
)

_PARAM_NAMES = tuple(DisturbanceParams.__dataclass_fields__)
# Named value references (the Reference-FMUs' config.h), derived from the table above.
VR = value_references(VARIABLES)
#: current (3) then waves (6): the order of CurrentDrift.current() + waves()
_OUT = span(VARIABLES, [*(f"current.{c}" for c in "xyz"), *(f"wave.{d}" for d in WAVE_DOFS)])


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
        self._v[_OUT] = self._drift.current() + dist.waves(t, self._table)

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
        bound = P.n_sines * max(abs(P.amp_min), abs(P.amp_max)) * max(abs(g) for g in P.gains())
        if not bound < 1e300:
            return [f"the wave wrench could overflow: n_sines * max|amp| * max|gain| = {bound!r}; use "
                    f"physical amplitudes and gains"]
        self._table = dist.draw_waves(P)
        self._drift = dist.CurrentDrift(P)
        self._write(self._t)
        return []

    def _step_model(self, t, h):
        # the drift advances here, not in a commit: were the template to refuse the outputs (only
        # parameters of absurd size can make them non-finite), the drift would stay advanced
        self._drift.advance(h)
        return self._drift.current() + dist.waves(t + h, self._table)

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
