"""Pure-Python core of the AUV prescribed-performance co-simulation.

Standard library only, no FMI imports: the same modules run inside the FMUs
(bundled as pythonfmu project files), in the ``cosim`` master and in the
tests.

Modules
-------
vehicle      vehicle parameters (masses, damping) with sources
so3          unit quaternions and rotation matrices
plant        6-DOF plant, eqs. (3)-(10) of the paper, and its RK4 integrator
funnel       performance functions and the transformation T, eqs. (15)-(18)
control      the PPC law, eqs. (15)-(16), and the admissibility checks of Sec. IV-A
disturbance  ocean current and wave generators
trajectory   desired trajectories (helix, straight line)
"""

__version__ = "0.1.0"
