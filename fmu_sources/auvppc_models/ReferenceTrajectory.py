"""ReferenceTrajectory: the desired position p_d(t) as an FMU (no derivatives).

A helix (the paper's by default: x = -50 cos(0.02 pi t), y = 0.15 pi t,
z = 50 sin(0.02 pi t)) with centre, radius, angular rate, phase, axial speed,
axis and start direction as parameters, or a straight line (shape = 1).
Outputs after ``doStep(t, h)`` are the values at t + h (absolute time).
"""

from auvppc.trajectory import Trajectory, TrajectoryParams
from auvppc_fmi import V, span, value_references
from auvppc_fmi import AuvFmuBase as Fmi2Slave  # the pythonfmu loader looks for "(Fmi2Slave)"

_D = TrajectoryParams()

VARIABLES = (
    *(V(f"ref.{c}", "Real", "output", "m", f"desired position {c}_d, inertial") for c in "xyz"),
    V("shape", "Integer", "parameter", None, "0 = helix, 1 = straight line", _D.shape, min=0, max=1),
    V("center_x", "Real", "parameter", "m", "helix centre (line start), x", _D.center_x),
    V("center_y", "Real", "parameter", "m", "helix centre (line start), y", _D.center_y),
    V("center_z", "Real", "parameter", "m", "helix centre (line start), z", _D.center_z),
    V("radius", "Real", "parameter", "m", "helix radius (paper: 50, >= 0)", _D.radius, min=0.0),
    V("omega", "Real", "parameter", "rad/s", "helix angular rate (paper: 0.02 pi)", _D.omega),
    V("phase", "Real", "parameter", "rad", "helix phase at t = 0", _D.phase),
    V("axial_speed", "Real", "parameter", "m/s", "speed along the axis (paper: 0.15 pi)", _D.axial_speed),
    V("axis_x", "Real", "parameter", "1", "axis (line direction), x component", _D.axis_x),
    V("axis_y", "Real", "parameter", "1", "axis (line direction), y component (paper: +y)", _D.axis_y),
    V("axis_z", "Real", "parameter", "1", "axis (line direction), z component", _D.axis_z),
    V("start_x", "Real", "parameter", "1", "direction of the radius at t = 0, x (paper: -x)", _D.start_x),
    V("start_y", "Real", "parameter", "1", "direction of the radius at t = 0, y", _D.start_y),
    V("start_z", "Real", "parameter", "1", "direction of the radius at t = 0, z", _D.start_z),
)

_PARAM_NAMES = tuple(TrajectoryParams.__dataclass_fields__)
# Named value references (the Reference-FMUs' config.h), derived from the table above.
VR = value_references(VARIABLES)
_REF = span(VARIABLES, ["ref.x", "ref.y", "ref.z"])


class ReferenceTrajectory(Fmi2Slave):
    """Desired trajectory p_d(t): helix or straight line, position only."""

    VARIABLES = VARIABLES

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._traj = None

    def _params(self):
        p = self.params(_PARAM_NAMES)
        p["shape"] = int(p["shape"])
        return TrajectoryParams(**p)

    def _init_outputs(self):
        P = self._params()
        if not P.problems():
            self._traj = Trajectory(P)
            self._v[_REF] = self._traj(self._t)

    def _init_model(self):
        P = self._params()
        problems = P.problems()
        if problems:
            return problems
        self._traj = Trajectory(P)
        self._v[_REF] = self._traj(self._t)
        return []

    def _step_model(self, t, h):
        return self._traj(t + h)   # the template refuses the step if p_d is not finite

    def _restore_hidden(self, s):
        P = self._params()
        self._traj = Trajectory(P) if not P.problems() else None
