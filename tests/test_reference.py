"""Tests of the continuous-time reference ``cosim.oracles.reference``.

Oracles: analytic solutions of the plant (surge step, pure roll), the
pure-Python core ``auvppc`` (waves, control law, plant, trajectory) as an
independent second writing of the same equations, and the paper's own
expressions for the helix.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

REPO = Path(__file__).resolve().parents[1]
try:
    import cosim.oracles.reference  # noqa: F401
except ImportError:
    sys.path.insert(0, str(REPO))
try:
    import auvppc  # noqa: F401
except ImportError:
    sys.path.insert(0, str(REPO / "fmu_sources"))

from auvppc.control import PpcLaw, PpcParams  # noqa: E402
from auvppc.disturbance import DisturbanceParams  # noqa: E402
from auvppc.disturbance import draw_waves as core_draw_waves  # noqa: E402
from auvppc.disturbance import waves as core_waves  # noqa: E402
from auvppc.plant import rhs as core_plant_rhs  # noqa: E402
from auvppc.so3 import quat_to_rot, rot_to_quat  # noqa: E402
from auvppc.trajectory import Trajectory, TrajectoryParams  # noqa: E402
from auvppc.vehicle import VehicleParams  # noqa: E402

from cosim.oracles import reference as ref  # noqa: E402
from cosim.oracles.reference import (  # noqa: E402
    CHANNELS,
    CONTROLLER_DEFAULTS,
    DISTURBANCE_DEFAULTS,
    PLANT_DEFAULTS,
    REFERENCE_DEFAULTS,
    XI_STOP,
    FunnelViolation,
    ReferenceConfig,
    controller,
    desired_position,
    draw_waves,
    plant_rhs,
    simulate,
    wave_wrench,
)

ZERO3 = np.zeros(3)
ZERO6 = np.zeros(6)


def rest_state(R: np.ndarray | None = None, nu=(0.0,) * 6, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    R = np.eye(3) if R is None else np.asarray(R)
    return np.concatenate([np.asarray(p, float), R.ravel(), np.asarray(nu, float)])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def ortho_error(Rs: np.ndarray) -> float:
    return float(np.max(np.abs(np.einsum("...ki,...kj->...ij", Rs, Rs) - np.eye(3))))


@pytest.fixture(scope="module")
def paper20():
    """The paper scenario (defaults) over its first 20 s."""
    return simulate(ReferenceConfig.from_overrides(), 20.0)


# ---------------------------------------------------------------------------
# Plant
# ---------------------------------------------------------------------------

def test_surge_step_matches_analytic_exponential():
    X = 350.0
    m_u, X_u = PLANT_DEFAULTS["m_u"], PLANT_DEFAULTS["X_u"]
    U = -X / X_u                                   # 5 m/s steady state
    res = solve_ivp(lambda t, y: plant_rhs(t, y, (X, 0.0, 0.0), ZERO6, ZERO3, PLANT_DEFAULTS),
                    (0.0, 60.0), rest_state(), method="DOP853", rtol=1e-10, atol=1e-10,
                    dense_output=True)
    assert res.success
    t = np.array([0.5, 1.0, 3.0, 10.0, 30.0, 60.0])
    Y = res.sol(t).T
    u_exact = U * (1.0 - np.exp(X_u * t / m_u))
    x_exact = U * (t + m_u / X_u * (1.0 - np.exp(X_u * t / m_u)))
    assert_allclose(Y[:, 12], u_exact, rtol=0, atol=1e-9)
    assert_allclose(Y[:, 0], x_exact, rtol=0, atol=1e-8)
    assert abs(Y[-1, 12] - U) < 1e-6              # 19.5 time constants
    assert np.all(Y[:, 1:3] == 0.0) and np.all(Y[:, 13:18] == 0.0)
    assert_allclose(Y[:, 3:12], np.tile(np.eye(3).ravel(), (len(t), 1)), atol=0)


def test_pure_roll_matches_analytic_rotation():
    """nu = (0, 0, 0, p, 0, 0): p decays exponentially and R(t) = R0 Rx(theta(t))."""
    p0, m_p, K_p = 1.3, PLANT_DEFAULTS["m_p"], PLANT_DEFAULTS["K_p"]
    R0 = random_rotation(np.random.default_rng(3))
    res = solve_ivp(lambda t, y: plant_rhs(t, y, ZERO3, ZERO6, ZERO3, PLANT_DEFAULTS),
                    (0.0, 5.0), rest_state(R0, nu=(0, 0, 0, p0, 0, 0)), method="DOP853",
                    rtol=1e-11, atol=1e-11, dense_output=True)
    for t in (0.3, 1.0, 2.5, 5.0):
        y = res.sol(t)
        th = p0 * m_p / -K_p * (1.0 - math.exp(K_p * t / m_p))
        c, s = math.cos(th), math.sin(th)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        assert_allclose(y[3:12].reshape(3, 3), R0 @ Rx, atol=1e-9)
        assert_allclose(y[15], p0 * math.exp(K_p * t / m_p), atol=1e-10)


def test_tumbling_plant_keeps_R_orthonormal():
    rng = np.random.default_rng(7)
    wave = np.array([3.0, -2.0, 1.0, 4.0, -6.0, 5.0])
    tau = np.array([200.0, 40.0, -30.0])
    y0 = rest_state(random_rotation(rng), nu=(0.5, -0.2, 0.1, 2.0, -1.5, 1.0))
    res = solve_ivp(lambda t, y: plant_rhs(t, y, tau, wave * math.sin(0.3 * t), (0.1, -0.5, 0.0),
                                           PLANT_DEFAULTS),
                    (0.0, 100.0), y0, method="DOP853", rtol=1e-10, atol=1e-10)
    assert res.success
    Rs = res.y[3:12].T.reshape(-1, 3, 3)
    assert ortho_error(Rs) < 1e-8
    assert np.max(np.abs(np.linalg.det(Rs) - 1.0)) < 1e-8
    # it really tumbled: the surge axis visited very different directions
    n = Rs[:, :, 0]
    assert np.min(n @ n[0]) < 0.0


def test_plant_rhs_matches_core_quaternion_plant():
    """p' and nu' agree with the core plant; R' = R S(w) agrees with the
    derivative of the core's quaternion-to-matrix map along q' (finite
    differences)."""
    rng = np.random.default_rng(11)
    veh = VehicleParams(**{k: PLANT_DEFAULTS[k] for k in ref._MASSES + ref._DAMPINGS})
    for _ in range(10):
        R = random_rotation(rng)
        nu = rng.normal(size=6) * np.array([2.0, 0.5, 0.5, 1.0, 1.0, 1.0])
        y = rest_state(R, nu=nu, p=rng.normal(size=3) * 10)
        tau, wave, cur = rng.normal(size=3) * 100, rng.normal(size=6), rng.normal(size=3)
        mine = plant_rhs(0.0, y, tau, wave, cur, PLANT_DEFAULTS)
        q = rot_to_quat(tuple(R.ravel()))
        xq = tuple(y[0:3]) + q + tuple(nu)
        U = (tau[0], tau[1], tau[2], *wave, *cur)
        core = np.array(core_plant_rhs(0.0, xq, U, veh.as_tuple()))
        assert_allclose(mine[0:3], core[0:3], rtol=1e-12, atol=1e-12)
        assert_allclose(mine[12:18], core[7:13], rtol=1e-12, atol=1e-12)
        h = 1e-6
        qp = np.array(q) + h * core[3:7]
        qm = np.array(q) - h * core[3:7]
        dR = (np.array(quat_to_rot(*qp)) - np.array(quat_to_rot(*qm))) / (2 * h)
        assert_allclose(mine[3:12], dR, atol=1e-8)


# ---------------------------------------------------------------------------
# Disturbances and trajectory
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("over", [
    {},
    {"seed": 2},
    {"seed": 42, "n_sines": 5, "gain_M": 3.0, "gain_Y": 0.0},
    {"seed": 12345, "amp_min": 0.5, "amp_max": 4.0, "freq_min": 0.2, "freq_max": 1.5},
    {"seed": 7, "n_sines": 0},
])
def test_waves_match_core_draws(over):
    dist = dict(DISTURBANCE_DEFAULTS, **over)
    table = draw_waves(dist)
    core = core_draw_waves(DisturbanceParams(**over))
    n = dist["n_sines"]
    core_arr = np.array(core, dtype=float).reshape(6, n, 3)
    assert_allclose(table.amplitude, core_arr[..., 0], rtol=1e-15, atol=0)
    assert_allclose(table.omega, core_arr[..., 1], rtol=1e-15, atol=0)
    assert_allclose(table.phase, core_arr[..., 2], rtol=1e-15, atol=0)
    times = np.array([0.0, 0.37, 12.5, 199.9, 1234.5])
    mine = wave_wrench(times, table)
    assert mine.shape == (5, 6)
    for t, row in zip(times, mine):
        assert_allclose(row, core_waves(float(t), core), rtol=0, atol=1e-12)
        assert_allclose(wave_wrench(float(t), table), row, rtol=0, atol=0)


def test_helix_is_the_papers_trajectory():
    t = np.linspace(0.0, 200.0, 101)
    pd = desired_position(t, REFERENCE_DEFAULTS)
    w = 0.02 * math.pi
    expected = np.stack([-50 * np.cos(w * t), 0.15 * math.pi * t, 50 * np.sin(w * t)], axis=-1)
    assert_allclose(pd, expected, rtol=0, atol=1e-11)


@pytest.mark.parametrize("over", [
    {"axis_x": 1.0, "axis_y": 2.0, "axis_z": -0.5, "start_x": 0.3, "start_y": -1.0, "start_z": 2.0,
     "center_x": 4.0, "phase": 0.7, "radius": 20.0, "omega": 0.1, "axial_speed": -0.3},
    {"shape": 1, "axis_x": 1.0, "axis_y": 1.0, "axis_z": 1.0, "center_z": -10.0, "axial_speed": 1.5},
])
def test_trajectory_matches_core(over):
    params = dict(REFERENCE_DEFAULTS, **over)
    core = Trajectory(TrajectoryParams(**over))
    for t in (0.0, 3.3, 77.7):
        assert_allclose(desired_position(t, params), core(t), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------
# Controller
# ---------------------------------------------------------------------------

def _random_admissible_states(rng: np.random.Generator, ctrl, n: int):
    """(t, state, p_d) triples with every |xi| < 1 (rejection sampling)."""
    out = []
    while len(out) < n:
        t = rng.uniform(0.0, 3.0)
        p_d = rng.normal(size=3) * 30
        R = random_rotation(rng)
        # put the error mostly along the surge axis so that e_o, e_t are small
        dist = rng.uniform(0.1, 20.0)
        e = dist * (R[:, 0] + 0.2 * rng.normal(size=3))
        y = rest_state(R, nu=rng.normal(size=6) * 0.3, p=p_d - e)
        try:
            controller(t, y, p_d, ctrl)
        except FunnelViolation:
            continue
        out.append((t, y, p_d))
    return out


@pytest.mark.parametrize("over", [{}, {"k_d": 2.0, "k_o": 0.7, "k_t": 1.9, "k_u": 300.0, "rho_low": 0.02,
                                       "rho_q_0": 3.0, "l_o": 0.4, "l_r": 2.0}])
def test_controller_matches_core_ppc_law(over):
    ctrl = dict(CONTROLLER_DEFAULTS, **over)
    law = PpcLaw(PpcParams(**ctrl))
    rng = np.random.default_rng(2024)
    for t, y, p_d in _random_admissible_states(rng, ctrl, 25):
        mine = controller(t, y, p_d, ctrl)
        tau, err, cmd, xi, rho, violated = law.evaluate(t, y[0], y[1], y[2], tuple(y[3:12]),
                                                         y[12], y[16], y[17], *p_d)
        assert violated == ()
        got = [mine[k] for k in ("X", "M", "N", "e_d", "e_o", "e_t", "u_d", "q_d", "r_d")]
        assert_allclose(got, list(tau) + list(err) + list(cmd), rtol=1e-12, atol=1e-12)
        assert_allclose([mine[f"xi_{c}"] for c in CHANNELS], xi, rtol=1e-12, atol=1e-12)
        assert_allclose([mine[f"rho_{c}"] for c in CHANNELS], rho, rtol=1e-14, atol=0)


def test_controller_is_vectorized():
    rng = np.random.default_rng(5)
    samples = _random_admissible_states(rng, CONTROLLER_DEFAULTS, 8)
    t = np.array([s[0] for s in samples])
    Y = np.stack([s[1] for s in samples])
    P = np.stack([s[2] for s in samples])
    batch = controller(t, Y, P, CONTROLLER_DEFAULTS)
    for i, (ti, yi, pi) in enumerate(samples):
        one = controller(ti, yi, pi, CONTROLLER_DEFAULTS)
        for k in ("X", "M", "N", "xi_d", "xi_r", "e_o"):
            assert batch[k][i] == pytest.approx(float(one[k]), rel=1e-14, abs=1e-14)


def test_controller_raises_outside_funnel_not_nan():
    y = rest_state(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), p=(-65.0, -15.0, 5.0))
    with pytest.raises(FunnelViolation, match="channel o"):
        controller(0.0, y, (-50.0, 0.0, 0.0), dict(CONTROLLER_DEFAULTS, rho_o_0=0.45))


def test_fast_closed_loop_rhs_matches_public_functions():
    """The float-only law inside the RHS equals controller() + plant_rhs()."""
    cfg = ReferenceConfig.from_overrides(disturbance={"seed": 3})
    loop = ref._ClosedLoop(cfg)
    rng = np.random.default_rng(99)
    for _ in range(20):
        t = rng.uniform(0.0, 3.0)
        p_d = desired_position(t, cfg.reference)
        R = random_rotation(rng)
        e = rng.uniform(0.5, 15.0) * (R[:, 0] + 0.2 * rng.normal(size=3))
        y = rest_state(R, nu=rng.normal(size=6) * 0.3, p=p_d - e)
        try:
            c = controller(t, y, p_d, cfg.controller)
        except FunnelViolation:
            continue
        cur = [cfg.disturbance[f"current_{a}"] for a in "xyz"]
        expected = plant_rhs(t, y, (c["X"], c["M"], c["N"]), wave_wrench(t, loop.waves), cur, cfg.plant)
        assert_allclose(loop.rhs(t, y), expected, rtol=1e-12, atol=1e-12)
        worst = max(float(c[f"xi_{ch}"]) ** 2 for ch in CHANNELS)
        assert loop.margin(t, y) == pytest.approx(1.0 - worst, abs=1e-13)


def test_defaults_agree_with_core():
    """Same default scenario as the FMU core (shared names only)."""
    for name, val in VehicleParams().__dict__.items():
        assert PLANT_DEFAULTS[name] == val, name
    for name, val in PpcParams().__dict__.items():
        assert CONTROLLER_DEFAULTS[name] == val, name
    for name, val in DisturbanceParams().__dict__.items():
        assert DISTURBANCE_DEFAULTS[name] == val, name
    for name, val in TrajectoryParams().__dict__.items():
        assert REFERENCE_DEFAULTS[name] == val, name


# ---------------------------------------------------------------------------
# Closed loop
# ---------------------------------------------------------------------------

def test_closed_loop_first_20s_prescribed_performance(paper20):
    sol = paper20
    t = np.linspace(0.0, 20.0, 4001)
    sig = sol.errors(t)                    # raises FunnelViolation if any |xi| >= 1
    for ch in CHANNELS:
        assert np.max(np.abs(sig[f"xi_{ch}"])) < 1.0, ch
        assert sol.peak_xi[ch] < 1.0
    e_d = sig["e_d"]
    assert e_d[0] == pytest.approx(math.sqrt(15 ** 2 + 15 ** 2 + 5 ** 2), rel=1e-12)
    assert np.all((e_d > 0.05) & (e_d < sig["rho_d"]))
    assert e_d[-1] < 0.25 * e_d[0]         # about 3.98 m from 21.79 m
    checkpoints = e_d[::800]               # every 4 s
    assert np.all(np.diff(checkpoints) < 0.0)
    assert sol.t[0] == 0.0 and sol.t[-1] == 20.0


def test_closed_loop_R_orthonormal(paper20):
    sol = paper20
    assert sol.max_orthonormality_error < 1e-9
    assert sol.max_det_error < 1e-9
    Rs = sol.rotation(np.linspace(0.0, 20.0, 2001))
    assert Rs.shape == (2001, 3, 3)
    assert ortho_error(Rs) < 1e-9
    # the vehicle turned: the surge axis is far from its initial +y
    assert Rs[-1, 1, 0] < 0.9


def test_solution_accessors(paper20):
    sol = paper20
    assert sol.state(5.0).shape == (18,)
    assert sol.position(np.zeros((2, 3))).shape == (2, 3, 3)
    assert_allclose(sol.position(0.0), [-65.0, -15.0, 5.0], atol=0)
    assert_allclose(sol.state(sol.t[::50]), sol.y[::50], rtol=0, atol=1e-12)
    assert sol.nfev > 0
    with pytest.raises(ValueError, match="must lie in"):
        sol.state(21.0)


def test_closed_loop_uses_the_controller_it_reports(paper20):
    """d u / dt from the dense solution equals the surge equation (5) with
    the X reported by errors(): the reported torques are the applied ones."""
    sol = paper20
    cfg = sol.config
    loop = ref._ClosedLoop(cfg)
    for t in (0.5, 3.0, 11.0):
        y = sol.state(t)
        X = float(sol.errors(t)["X"])
        f = plant_rhs(t, y, (X, float(sol.errors(t)["M"]), float(sol.errors(t)["N"])),
                      wave_wrench(t, loop.waves), [0.0, -2.5, 0.0], cfg.plant)
        assert_allclose(f, loop.rhs(t, y), rtol=1e-10, atol=1e-10)


def test_funnel_exit_at_start_names_channel_and_fix():
    cfg = ReferenceConfig.from_overrides(controller={"rho_o_0": 0.45})   # the paper's value
    with pytest.raises(FunnelViolation, match=r"channel o.*t = 0 s.*rho_o_0 > \|e_o\(0\)\| = 0.688") as exc:
        simulate(cfg, 1.0)
    assert exc.value.channel == "o" and exc.value.t == 0.0
    cfg = ReferenceConfig.from_overrides(controller={"rho_r_0": 2.0})    # the paper's value
    with pytest.raises(FunnelViolation, match=r"channel r.*rho_r_0 > \|r\(0\) - r_d\(0\)\| = 2.589"):
        simulate(cfg, 1.0)


def test_funnel_exit_during_run_stops_with_channel_and_time():
    cfg = ReferenceConfig.from_overrides(controller={"rho_r_0": 6.0})   # too little initial yaw torque
    with pytest.raises(FunnelViolation, match="channel r") as exc:
        simulate(cfg, 5.0)
    assert exc.value.channel == "r" and exc.value.limit == XI_STOP
    assert 0.1 < exc.value.t < 0.3
    assert abs(exc.value.xi) == pytest.approx(XI_STOP, abs=1e-9)
    with pytest.raises(FunnelViolation, match="channel r.*>= 1 at") as literal:
        simulate(cfg, 5.0, xi_stop=1.0)
    assert abs(literal.value.xi) == pytest.approx(1.0, abs=1e-9)
    assert exc.value.t <= literal.value.t < exc.value.t + 1e-3


# ---------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("group,key", [("plant", "m_x"), ("controller", "k_z"),
                                       ("disturbance", "seeds"), ("reference", "radius_m")])
def test_unknown_parameter_names_raise(group, key):
    with pytest.raises(ValueError, match=f"unknown {group} parameter '{key}'"):
        ReferenceConfig.from_overrides(**{group: {key: 1.0}})


@pytest.mark.parametrize("key", ["gm_speed_sigma", "gm_dir_sigma"])
def test_gauss_markov_drift_is_rejected(key):
    with pytest.raises(ValueError, match=f"{key}.*Gauss-Markov current drift is not supported"):
        ReferenceConfig.from_overrides(disturbance={key: 0.1})


def test_ignored_parameters_are_accepted_and_recorded():
    cfg = ReferenceConfig.from_overrides(plant={"h_int": 1e-3}, controller={"strict": 1})
    assert cfg.ignored == ("plant.h_int", "controller.strict")
    assert "h_int" not in cfg.plant


def test_overrides_are_merged_and_config_is_read_only():
    cfg = ReferenceConfig.from_overrides(plant={"m_u": 300.0}, disturbance={"seed": 5.0})
    assert cfg.plant["m_u"] == 300.0 and cfg.plant["m_v"] == PLANT_DEFAULTS["m_v"]
    assert cfg.disturbance["seed"] == 5 and isinstance(cfg.disturbance["seed"], int)
    with pytest.raises(TypeError):
        cfg.plant["m_u"] = 1.0                                    # type: ignore[index]


@pytest.mark.parametrize("group,over,match", [
    ("plant", {"R0_11": 0.0, "R0_12": 1.0, "R0_21": 1.0, "R0_22": 0.0}, "det R0 = -1"),
    ("plant", {"m_q": 0.0}, "m_q"),
    ("plant", {"x0": float("nan")}, "x0"),
    ("controller", {"rho_d_inf": 0.04}, "condition a"),
    ("disturbance", {"n_sines": 2.5}, "integer"),
    ("reference", {"shape": 2}, "shape"),
])
def test_invalid_values_raise(group, over, match):
    with pytest.raises(ValueError, match=match):
        ReferenceConfig.from_overrides(**{group: over})


def test_reference_has_no_core_imports():
    """An independent oracle: cosim/oracles/reference.py imports nothing of the core."""
    import ast
    tree = ast.parse(Path(ref.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert names and not [m for m in names if m.split(".")[0] in ("auvppc", "auvppc_fmi", "fmu_sources")]
