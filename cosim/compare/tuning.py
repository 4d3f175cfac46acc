"""The tuning rules of the two controllers, one per controller, applied to every vehicle (docs/baseline.md).

:func:`lospid_rule` derives every LOS-PID design parameter (nominal model,
poles, limits) from the vehicle's own nominal model, linearized at the
mission's cruise speed through the water (for an actuated vehicle through
its wrench allocator, so the fins' authority is part of the model), with an
optional relative error on the nominal masses and dampings.
:func:`ppc_rule` derives PPC's gains from the actuator authority at cruise
speed and its funnels from the mission and the sensor noise.
:func:`mission_of` reads the inputs of both rules from a loaded system, and
:func:`lospid_parameters` is what ``cosim compare`` puts in LOS-PID's place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from auvppc.funnel import XI_SAT
from auvppc.paper import R0 as R0_DEFAULT   # the plants' default start rotation
from auvppc.lospid import LosPidParams

__all__ = ["Mission", "SensorNoise", "NominalModel", "nominal_model", "lospid_rule", "ppc_rule",
           "mission_of", "lospid_parameters", "actuator_authority", "REMUS_NOISE", "round_sig"]

#: 2 a tanh(a) = 1: the a = V/(2 k_d) at which PPC's distance-loop slope 4 k_d cosh^2(V/2k_d)/w is least
A_STAR = 0.7717525956


def round_sig(x: float, digits: int) -> float:
    """``x`` rounded to ``digits`` significant figures (0 stays 0)."""
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


# --------------------------------------------------------------------------- the mission

@dataclass(frozen=True)
class Mission:
    """What both rules read from a scenario (:func:`mission_of`).

    ``speed`` is the path speed over ground |p_d'| and ``speed_water`` the
    mean of |p_d' - v_c| over the mission (the cruise speed through the
    water); ``current`` is |v_c|; ``e0`` the start errors (e_d [m], e_o, e_t).
    """

    plant_model: str
    plant_params: Mapping[str, Any]
    allocated: bool
    speed: float
    speed_water: float
    current: float
    stop_time: float
    e0: tuple[float, float, float]


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the measurements PPC's funnels must tolerate (our choice for REMUS 100:
    a DVL-aided INS; docs/baseline.md)."""

    position: float = 0.3     # m, position estimate
    attitude: float = 0.01    # rad, heading and pitch
    speed: float = 0.02       # m/s, surge speed (DVL)
    rate: float = 0.005       # rad/s, angular rates (gyro)


REMUS_NOISE = SensorNoise()


def _reference_velocity(ref: Mapping[str, Any], t: float, h: float = 1e-3) -> np.ndarray:
    from auvppc.trajectory import Trajectory, TrajectoryParams

    tr = Trajectory(TrajectoryParams(**ref))
    return (np.array(tr(t + h)) - np.array(tr(max(t - h, 0.0)))) / (t + h - max(t - h, 0.0))


def mission_of(system: Any) -> Mission:
    """The inputs of both rules, from a loaded system (plant, allocator, reference, disturbance)."""
    from auvppc.control import errors

    from ..analysis.roles import by_model, roles

    found = roles(system, required=("plant", "reference"))
    plant = system.component(found["plant"])
    model = Path(str(plant.fmu)).stem
    ref = dict(system.component(found["reference"]).parameters)
    models = by_model(system)
    cur = np.zeros(3)
    if "OceanDisturbance" in models:
        dp = system.component(models["OceanDisturbance"]).parameters
        from auvppc.disturbance import DisturbanceParams

        d = DisturbanceParams()
        cur = np.array([float(dp.get(f"current_{c}", getattr(d, f"current_{c}"))) for c in "xyz"])
    T = float(system.stop_time)
    ts = np.linspace(0.0, T, 401)
    v = np.array([_reference_velocity(ref, t) for t in ts])
    speed = float(np.mean(np.linalg.norm(v, axis=1)))
    speed_water = float(np.mean(np.linalg.norm(v - cur, axis=1)))
    p = plant.parameters
    defaults = {"x0": -65.0, "y0": -15.0, "z0": 5.0}   # the plants' defaults (paper Sec. V)
    pos = [float(p.get(k, defaults[k])) for k in ("x0", "y0", "z0")]
    R = [float(p.get(f"R0_{i}{j}", R0_DEFAULT[3 * (i - 1) + j - 1])) for i in (1, 2, 3) for j in (1, 2, 3)]
    from auvppc.trajectory import Trajectory, TrajectoryParams

    pd = Trajectory(TrajectoryParams(**ref))(0.0)
    e_d, e_o, e_t, _ = errors(pos[0], pos[1], pos[2], R, pd[0], pd[1], pd[2])
    return Mission(model, dict(p), "WrenchAllocator" in models, speed, speed_water,
                   float(np.linalg.norm(cur)), T, (e_d, e_o, e_t))


# --------------------------------------------------------------------------- the nominal model

@dataclass(frozen=True)
class NominalModel:
    """The vehicle's nominal model, linearized on a straight level run at ``U`` [m/s] through the water.

    ``A`` (6 x 6) is d nu'/d nu and ``B`` (6 x 3) d nu'/d (X, M, N) (through the
    allocator for an actuated vehicle, which makes the fins' side force part of
    the N column); ``m_*`` = 1/B_ii and ``d_*`` = -A_ii/B_ii are the
    decoupled inertias [kg, kg m^2] and dampings [kg/s, kg m^2/s] of surge,
    pitch and yaw.
    """

    U: float
    A: np.ndarray
    B: np.ndarray

    def _md(self, i: int, j: int) -> tuple[float, float]:
        m = 1.0 / self.B[i, j]
        return m, -self.A[i, i] * m

    @property
    def surge(self) -> tuple[float, float]:
        return self._md(0, 0)

    @property
    def pitch(self) -> tuple[float, float]:
        return self._md(4, 1)

    @property
    def yaw(self) -> tuple[float, float]:
        return self._md(5, 2)


def _accelerations(mission: Mission) -> tuple[Callable[[np.ndarray, np.ndarray], np.ndarray], Any]:
    """``f(nu, tau) -> nu'`` of the nominal plant (level, no current, no waves), and its allocator (or None)."""
    if mission.plant_model == "AuvPlant":
        from auvppc import plant as core
        from auvppc.vehicle import MASS_NAMES, DAMPING_NAMES, VehicleParams

        vp = VehicleParams(**{k: float(v) for k, v in mission.plant_params.items()
                              if k in MASS_NAMES + DAMPING_NAMES})
        par = vp.as_tuple()

        def f(nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
            x = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) + tuple(nu)
            return np.array(core.rhs(0.0, x, (tau[0], tau[1], tau[2]) + (0.0,) * 9, par)[7:13])

        return f, None
    if mission.plant_model == "Remus100Plant":
        from auvppc import remus100 as core
        from auvppc.allocation import Allocator, AllocatorParams

        vp = core.Remus100Params(**{k: v for k, v in mission.plant_params.items() if k in core.PARAM_NAMES})
        c = vp.compile()
        alloc = Allocator(AllocatorParams(vehicle=vp))

        def f(nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
            a = alloc.allocate(tau[0], tau[1], tau[2], nu[0], nu[1], nu[2])
            x = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) + tuple(nu) + (a.n, a.delta_r, a.delta_s)
            return np.array(core.rhs(0.0, x, (a.n, a.delta_r, a.delta_s) + (0.0,) * 9, c)[7:13])

        return f, alloc
    raise ValueError(f"tuning rule: no nominal model for plant model {mission.plant_model!r}; "
                     f"use AuvPlant or Remus100Plant")


def nominal_model(mission: Mission, U: float) -> NominalModel:
    """Linearize the nominal plant (through its allocator, if any) at surge speed ``U`` [m/s].

    The operating point is trimmed in surge (X holds u' = 0, two Newton steps);
    derivatives are central differences (1e-4 in velocity, 1e-3 of the trim in force).
    """
    f, _ = _accelerations(mission)
    nu0 = np.array([U, 0, 0, 0, 0, 0], dtype=float)
    tau0 = np.zeros(3)
    for _ in range(2):
        a0 = f(nu0, tau0)[0]
        dX = 1e-2 + 1e-3 * abs(tau0[0])
        b = (f(nu0, tau0 + [dX, 0, 0])[0] - f(nu0, tau0 - [dX, 0, 0])[0]) / (2 * dX)
        tau0 = tau0 - [a0 / b, 0, 0]
    A = np.zeros((6, 6))
    for j in range(6):
        h = 1e-4
        e = np.zeros(6)
        e[j] = h
        A[:, j] = (f(nu0 + e, tau0) - f(nu0 - e, tau0)) / (2 * h)
    B = np.zeros((6, 3))
    for j in range(3):
        h = 1e-2 + 1e-3 * abs(tau0[j])
        e = np.zeros(3)
        e[j] = h
        B[:, j] = (f(nu0, tau0 + e) - f(nu0, tau0 - e)) / (2 * h)
    return NominalModel(U, A, B)


def actuator_authority(mission: Mission, U: float) -> tuple[float, float, float] | None:
    """(X, M, N) the actuators give at full command at speed ``U`` [m/s] through the water
    (thrust at n_max; fins at their angle limit), or None for a wrench-level plant."""
    _, alloc = _accelerations(mission)
    if alloc is None:
        return None
    return (alloc.allocate(1e6, 0.0, 0.0, U).X, alloc.allocate(0.0, 1e6, 0.0, U).M,
            alloc.allocate(0.0, 0.0, 1e6, U).N)


def _top_speed(mission: Mission) -> float | None:
    """Steady straight speed at full thrust through the allocator [m/s], or None (wrench-level plant)."""
    f, alloc = _accelerations(mission)
    if alloc is None:
        return None
    lo, hi = 0.1, 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if f(np.array([mid, 0, 0, 0, 0, 0.0]), np.array([1e6, 0, 0]))[0] > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- LOS-PID

def _scaled(nm: NominalModel, f: float) -> NominalModel:
    """The model with every mass and damping times ``f``: A unchanged, B / f."""
    return NominalModel(nm.U, nm.A, nm.B / f)


def _coupled_poles(nm: NominalModel, g: Any) -> np.ndarray:
    """Poles of the linear sway-yaw model with the yaw PID (states v, r, psi, int psi)."""
    A, B = nm.A, nm.B
    b = B[5, 2]
    bv = B[1, 2]   # sway force of a yaw demand (the rudder's side force through the allocator)
    M = np.array([[A[1, 1], A[1, 5] - bv * g.Kd_r, -bv * g.Kp_r, -bv * g.Ki_r],
                  [A[5, 1], A[5, 5] - b * g.Kd_r, -b * g.Kp_r, -b * g.Ki_r],
                  [0, 1, 0, 0], [0, 0, 1, 0]])
    return np.linalg.eigvals(M)


def _attitude_poles(nm: NominalModel, g: Any) -> np.ndarray:
    """The coupled poles without the sway mode (the one nearest A_vv)."""
    poles = _coupled_poles(nm, g)
    return np.array(sorted(poles, key=lambda p: abs(p - nm.A[1, 1]))[1:])


def lospid_rule(mission: Mission, model_error: float = 0.0, ppc: Mapping[str, Any] | None = None,
                wn_max: int = 30) -> dict[str, float]:
    """LOS-PID's design parameters on ``mission``'s vehicle (docs/baseline.md, "The LOS-PID rule").

    Parameters
    ----------
    mission : Mission
        :func:`mission_of` of the scenario (its nominal plant).
    model_error : float
        Relative error of the nominal model the gains are placed on: every
        mass and every damping times (1 + model_error) (0.2: 20 % too heavy
        and too damped).
    ppc : mapping, optional
        The scenario's PPC parameters: a wrench-level plant has no actuator
        limit, and the limits are then the largest wrench PPC's saturated law
        gives (k_u, k_q, k_r times T(XI_SAT)), so neither controller gets more.
    wn_max : int
        Largest attitude bandwidth tried [rad/s].

    Returns
    -------
    dict
        :class:`auvppc.lospid.LosPidParams` field -> value.

    Raises
    ------
    ValueError
        If no bandwidth up to ``wn_max`` damps the nominal coupled model.
    """
    if not (math.isfinite(model_error) and model_error > -1.0):
        raise ValueError(f"model error {model_error!r} must be a number > -1 (0.2: masses and dampings x1.2)")
    D = LosPidParams()
    f = 1.0 + model_error
    top = _top_speed(mission)
    u_max = D.u_max if top is None else round_sig(top, 2)
    U = mission.speed_water
    nm = nominal_model(mission, U)
    (m_u, d_u), (m_q, d_q), (m_r, d_r) = nm.surge, nm.pitch, nm.yaw
    base = dict(m_u=round_sig(m_u * f, 4), X_u=-round_sig(d_u * f, 4), m_q=round_sig(m_q * f, 4),
                M_q=-round_sig(d_q * f, 4), m_r=round_sig(m_r * f, 4), N_r=-round_sig(d_r * f, 4),
                u_max=u_max)
    # attitude bandwidth: the smallest integer wn that damps the coupled sway-yaw model (zeta >= 0.7)
    # at every speed from the lowest the fins answer at (0 for a wrench-level plant) to u_max
    # (an actuated vehicle: up to 95 % of its top speed, where the trim still leaves thrust to spare)
    lo, hi = (0.0, u_max) if top is None else (0.5, 0.95 * top)
    speeds = np.linspace(lo, hi, 61)
    # the design model: masses and dampings times f, so A is the same and B is B / f
    models = [_scaled(nominal_model(mission, float(s)), f) for s in speeds]
    wn_att = None
    for wn in range(1, wn_max + 1):
        P = replace(D, **base, wn_q=float(wn), wn_r=float(wn))
        if P.problems():
            continue
        g = P.gains()
        ok = all(min(-p.real / abs(p) for p in _attitude_poles(m, g)) >= 0.7 for m in models)
        if ok:
            wn_att = wn
            break
    if wn_att is None:
        raise ValueError(f"LOS-PID rule: no attitude bandwidth up to {wn_max} rad/s damps the nominal coupled "
                         f"sway-yaw model of {mission.plant_model} to zeta >= 0.7 on [{lo:g}, {hi:.3g}] m/s")
    P = replace(D, **base, wn_q=float(wn_att), wn_r=float(wn_att))
    slow = min(abs(p) for p in _attitude_poles(_scaled(nm, f), P.gains()))
    wn_p = round_sig(slow / 3.0, 1)
    # surge: between the two, and never slower than the open-loop surge pole d_u/m_u (Kp_u >= 0)
    wn_u = round_sig(max(math.sqrt(wn_att * wn_p), d_u / m_u), 1)
    auth = actuator_authority(mission, U)
    if auth is None:
        pp = dict(ppc or {})
        from auvppc.control import PpcParams

        d = PpcParams()
        T_sat = math.log((1.0 + XI_SAT) / (1.0 - XI_SAT))
        auth = tuple(float(pp.get(k, getattr(d, k))) * T_sat for k in ("k_u", "k_q", "k_r"))
    out = {**base, "wn_q": float(wn_att), "wn_r": float(wn_att), "wn_p": wn_p, "wn_u": wn_u,
           "X_max": round_sig(auth[0], 2), "M_max": round_sig(auth[1], 2), "N_max": round_sig(auth[2], 2)}
    out = {k: float(v) for k, v in out.items()}
    problems = LosPidParams(**out).problems()
    if problems:
        raise ValueError("LOS-PID rule gave inadmissible parameters: " + "; ".join(problems))
    return out


def lospid_parameters(system: Any, model_error: float = 0.0) -> dict[str, float]:
    """LOS-PID's parameters for ``system`` by :func:`lospid_rule` (the system's plant is the nominal one)."""
    from .runner import ppc_params

    mission = mission_of(system)
    params, _ = ppc_params(system)
    return lospid_rule(mission, model_error,
                       ppc={"k_u": params.k_u, "k_q": params.k_q, "k_r": params.k_r})


# --------------------------------------------------------------------------- PPC

def _full_rudder_turn_rate(mission: Mission, U: float, settle: float = 60.0) -> float:
    """Steady yaw rate [rad/s] at full rudder at speed ``U`` through the water (the core, no controller;
    the propeller held at the straight-run trim rpm of U)."""
    from auvppc import remus100 as core
    from auvppc.allocation import Allocator, AllocatorParams

    vp = core.Remus100Params(**{k: v for k, v in mission.plant_params.items() if k in core.PARAM_NAMES})
    c = vp.compile()
    nm = nominal_model(mission, U)
    f, _ = _accelerations(mission)
    drag = -f(np.array([U, 0, 0, 0, 0, 0.0]), np.zeros(3))[0] * nm.surge[0]
    n = Allocator(AllocatorParams(vehicle=vp)).allocate(drag, 0.0, 0.0, U).n
    x = core.initial_state((0, 0, 0), (1, 0, 0, 0, 1, 0, 0, 0, 1), (U, 0, 0, 0, 0, 0), (n, 0, 0))
    u_cmd = (n, vp.delta_max_r, 0.0) + (0.0,) * 9
    for _ in range(int(round(settle / 0.01))):
        x = core.advance(0.0, x, u_cmd, c, 0.01, 0.01)
    return abs(x[12])


def ppc_rule(mission: Mission, noise: SensorNoise = REMUS_NOISE, u0: float | None = None) -> dict[str, float]:
    """PPC's gains and funnels for an actuated vehicle (docs/baseline.md, "The PPC rule").

    Gains: every law tau = -k T(xi) (and the kinematic r_d = k_o T(xi_o))
    asks for the actuator's full authority at cruise speed at |xi| = tanh(1)
    = 0.76, where T = 2: k = authority / 2, with the thrust's authority the
    margin over the cruise drag and the heading's the full-rudder turn rate.
    k_d = V / (2 a*), 2 a* tanh a* = 1, the least distance-loop slope at the
    path speed V.  Funnels: rho_low from the position noise; the distance
    funnel's width makes the distance loop no faster than the propeller lag;
    the orientation and rate funnels from the noise that the errors carry
    and, for the rates, the full-rudder turn rate; start values 1.2 times the
    start errors, at least twice rho_inf (rho_d_0: at least 1.2 rho_d_inf); every funnel settles (e^-3) in a
    quarter (distance) or an eighth (the others) of the mission.

    Parameters
    ----------
    mission : Mission
        :func:`mission_of`; an actuated plant (Remus100Plant through a WrenchAllocator).
    noise : SensorNoise
        Standard deviations of the measurements.
    u0 : float, optional
        Start surge speed over ground [m/s] (for the start value of the speed funnel); default the path speed.

    Returns
    -------
    dict
        :class:`auvppc.control.PpcParams` field -> value (rounded to 2 significant figures).
    """
    from auvppc.control import PpcParams

    if not mission.allocated:
        raise ValueError("PPC rule: the gains come from the actuator authority; the plant "
                         f"{mission.plant_model} has no allocator (a wrench-level plant keeps its own gains)")
    V, Uw = mission.speed, mission.speed_water
    X_a, M_a, N_a = actuator_authority(mission, Uw)
    nm = nominal_model(mission, Uw)
    f, _ = _accelerations(mission)
    drag = -f(np.array([Uw, 0, 0, 0, 0, 0.0]), np.zeros(3))[0] * nm.surge[0]
    r_max = _full_rudder_turn_rate(mission, Uw)
    _, T_n = _lags(mission)
    k_d = V / (2.0 * A_STAR)
    k_o = r_max / 2.0
    k = {"k_d": k_d, "k_o": k_o, "k_t": k_o, "k_u": (X_a - drag) / 2.0, "k_q": M_a / 2.0, "k_r": N_a / 2.0}
    rho_low = 3.0 * noise.position
    width = 4.0 * k_d * math.cosh(A_STAR) ** 2 * T_n        # slope 4 k_d cosh^2(a*)/width = 1/T_n
    rho_d_inf = rho_low + width
    e_mid = rho_low + 0.5 * width                           # the middle of the steady distance funnel
    sig_o = math.hypot(noise.position / e_mid, noise.attitude)
    rho_o_inf = 3.0 * sig_o
    rho_u_inf = noise.position / T_n + 3.0 * noise.speed    # u_d moves by (du_d/de_d) sigma_p = sigma_p/T_n
    rho_w_inf = r_max + 2.0 * k_o / rho_o_inf * sig_o + 3.0 * noise.rate
    e_d0, e_o0, e_t0 = mission.e0
    l_d = 3.0 / (0.25 * mission.stop_time)
    l_w = 3.0 / (0.125 * mission.stop_time)

    def start(e0: float, inf: float) -> float:
        return max(1.2 * abs(e0), 2.0 * inf)

    out = {**k, "rho_d_0": max(1.2 * e_d0, rho_d_inf * 1.2), "rho_d_inf": rho_d_inf, "l_d": l_d,
           "rho_o_0": start(e_o0, rho_o_inf), "rho_o_inf": rho_o_inf, "l_o": l_w,
           "rho_t_0": start(e_t0, rho_o_inf), "rho_t_inf": rho_o_inf, "l_t": l_w,
           "rho_q_0": 2.0 * rho_w_inf, "rho_q_inf": rho_w_inf, "l_q": l_w,
           "rho_r_0": 2.0 * rho_w_inf, "rho_r_inf": rho_w_inf, "l_r": l_w,
           "rho_low": rho_low}
    out = {key: float(round_sig(v, 2)) for key, v in out.items()}
    # the speed funnel's start: the start surge error against the kinematic law's u_d(0)
    trial = PpcParams(**out, rho_u_0=10.0, rho_u_inf=round_sig(rho_u_inf, 2), l_u=out["l_o"])
    if trial.problems():
        raise ValueError("PPC rule gave inadmissible parameters: " + "; ".join(trial.problems()))
    # u_d(0) = k_d T(xi_d(0)) depends on e_d(0) only
    xi = (e_d0 - 0.5 * (out["rho_d_0"] + rho_low)) / (0.5 * (out["rho_d_0"] - rho_low))
    u_d0 = out["k_d"] * math.log((1 + xi) / (1 - xi))
    e_u0 = (V if u0 is None else u0) - u_d0
    out.update({"rho_u_0": float(round_sig(start(e_u0, rho_u_inf), 2)), "rho_u_inf": float(round_sig(rho_u_inf, 2)),
                "l_u": out["l_o"]})
    return out


def _lags(mission: Mission) -> tuple[float, float]:
    """(T_delta, T_n) [s] of the plant's actuators."""
    from auvppc import remus100 as core

    vp = core.Remus100Params(**{k: v for k, v in mission.plant_params.items() if k in core.PARAM_NAMES})
    return vp.T_delta, vp.T_n
