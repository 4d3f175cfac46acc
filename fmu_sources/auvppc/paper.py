"""The initial state of the paper's Sec. V scenario, shared by the plant's
parameter defaults and the controller's input start values.

- position p(0) = (-65, -15, 5) m, at rest (paper Sec. V);
- R(0) = [[0,-1,0],[1,0,0],[0,0,1]] (yaw +90 deg, row-major): the paper's
  R(0) has determinant -1; this is the nearest proper rotation with the surge
  axis along +y (docs/facts.md §1);
- p_d(0) = (-50, 0, 0) m: the paper's helix (``trajectory.TrajectoryParams``
  defaults) at t = 0.
"""

from __future__ import annotations

from .trajectory import Trajectory, TrajectoryParams

#: p(0) [m], paper Sec. V.
P0: tuple[float, float, float] = (-65.0, -15.0, 5.0)
#: R(0), row-major [1]: yaw +90 deg (the paper's matrix is a reflection).
R0: tuple[float, ...] = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
#: (u, q, r)(0) [m/s, rad/s, rad/s]: at rest, paper Sec. V.
UQR0: tuple[float, float, float] = (0.0, 0.0, 0.0)
#: p_d(0) [m]: the paper's helix at t = 0, i.e. (-50, 0, 0).
REF0: tuple[float, float, float] = tuple(float(c) + 0.0 for c in Trajectory(TrajectoryParams())(0.0))
