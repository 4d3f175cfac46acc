"""The tuning rules (cosim.compare.tuning) and the shipped REMUS missions they tune.

Oracles: the torpedo's equations (5)-(10) written out by hand for its
linearization; the fin-lift closed form of docs/remus100.md
(N = 2.729 U^2 delta_r at 15 deg) for REMUS's yaw authority; Fossen's
pole placement for the gains; the scenario files for the PPC rule's output.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from auvppc.lospid import LosPidParams
from auvppc.remus100 import REMUS100
from auvppc.vehicle import TORPEDO_215
from cosim import scenarios
from cosim.compare import tuning as T

RULE_FIELDS = ("m_u", "X_u", "m_q", "M_q", "m_r", "N_r", "u_max", "wn_q", "wn_r", "wn_p", "wn_u",
               "X_max", "M_max", "N_max")


@pytest.fixture(scope="module")
def paper_mission():
    return T.mission_of(scenarios.load("paper", fmu_dir="/nonexistent"))


@pytest.fixture(scope="module")
def fins_mission():
    return T.mission_of(scenarios.load("remus100-fins", fmu_dir="/nonexistent"))


def test_paper_mission_is_the_helix_through_its_current(paper_mission):
    m = paper_mission
    # |p_d'| = pi sqrt(1 + 0.15^2); through the (0, -2.5, 0) current sqrt(pi^2 + (0.15 pi + 2.5)^2)
    assert m.speed == pytest.approx(math.pi * math.hypot(1.0, 0.15), rel=1e-5)
    assert m.speed_water == pytest.approx(math.hypot(math.pi, 0.15 * math.pi + 2.5), rel=1e-5)
    assert m.current == 2.5 and not m.allocated
    assert m.e0[0] == pytest.approx(21.7945, abs=1e-4) and abs(m.e0[1]) == pytest.approx(0.688, abs=1e-3)


def test_torpedo_linearization_is_equations_5_to_10(paper_mission):
    v = TORPEDO_215
    U = 4.32
    nm = T.nominal_model(paper_mission, U)
    assert nm.surge == pytest.approx((v.m_u, -v.X_u), rel=1e-6)
    assert nm.pitch == pytest.approx((v.m_q, -v.M_q), rel=1e-6)
    assert nm.yaw == pytest.approx((v.m_r, -v.N_r), rel=1e-6)
    # sway-yaw block: m_v v' = -m_u u r + Y_v v;  m_r r' = (m_u - m_v) u v + N_r r (the Munk moment)
    assert nm.A[1, 1] == pytest.approx(v.Y_v / v.m_v, rel=1e-6)
    assert nm.A[1, 5] == pytest.approx(-v.m_u * U / v.m_v, rel=1e-6)
    assert nm.A[5, 1] == pytest.approx((v.m_u - v.m_v) * U / v.m_r, rel=1e-6)
    assert nm.B[1, 2] == pytest.approx(0.0, abs=1e-12)


def test_lospid_rule_on_the_torpedo_gives_the_baselines_tuning(paper_mission):
    """The rule reproduces the tuning LOS-PID had on the paper (so its paper results do not move)."""
    out = T.lospid_rule(paper_mission, ppc={"k_u": 500.0, "k_q": 100.0, "k_r": 100.0})
    D = LosPidParams()
    assert set(out) == set(RULE_FIELDS)
    for k, v in out.items():
        assert v == getattr(D, k), k


def test_a_model_error_scales_the_nominal_model_and_keeps_the_poles(paper_mission, fins_mission):
    for m in (paper_mission, fins_mission):
        ok = T.lospid_rule(m, ppc={"k_u": 500.0, "k_q": 100.0, "k_r": 100.0})
        bad = T.lospid_rule(m, 0.2, ppc={"k_u": 500.0, "k_q": 100.0, "k_r": 100.0})
        for k in ("m_u", "X_u", "m_q", "M_q", "m_r", "N_r"):
            assert bad[k] == pytest.approx(1.2 * ok[k], rel=2e-3), k
        for k in ("wn_q", "wn_r", "wn_p", "wn_u", "X_max", "M_max", "N_max", "u_max"):
            assert bad[k] == ok[k], k
        g_ok, g_bad = LosPidParams(**ok).gains(), LosPidParams(**bad).gains()
        assert g_bad.Kp_r == pytest.approx(1.2 * g_ok.Kp_r, rel=2e-3)   # Kp = m wn^2: 20 % too stiff
    with pytest.raises(ValueError, match="model error -1.5 must be a number > -1"):
        T.lospid_rule(paper_mission, -1.5)


def test_remus_nominal_model_and_authority_through_the_allocator(fins_mission):
    p = REMUS100
    U = 1.5
    nm = T.nominal_model(fins_mission, U)
    M66 = p.Iz + p.MA_66
    assert nm.yaw[0] == pytest.approx(M66, rel=2e-3)
    assert nm.yaw[1] == pytest.approx(M66 / p.T_yaw, rel=2e-3)    # linear yaw damping; cross-flow is quadratic
    # the rudder's side force comes with every yaw demand: Y = N / x_r
    assert nm.B[1, 2] * (p.m + p.MA_22) == pytest.approx(1.0 / p.x_r, rel=0.05)
    X, M, N = T.actuator_authority(fins_mission, U)
    assert N == pytest.approx(2.729 * U * U * math.radians(15.0), rel=2e-3)
    assert M == pytest.approx(3.821 * U * U * math.radians(15.0), rel=2e-3)
    assert 41.2 / 0.9 * 0.9 < X < 104.6                          # between the thrust at 2.5 m/s and bollard


def test_lospid_rule_on_remus_is_placed_on_remus(fins_mission):
    out = T.lospid_rule(fins_mission)
    P = LosPidParams(**out)
    assert P.problems() == []
    assert out["m_r"] == pytest.approx(REMUS100.Iz + REMUS100.MA_66, rel=2e-3)
    # the limits are the actuators' at the cruise speed through the water, not the torpedo's 3800 N, 760 N m
    X, M, N = T.actuator_authority(fins_mission, fins_mission.speed_water)
    assert (out["X_max"], out["M_max"], out["N_max"]) == (T.round_sig(X, 2), T.round_sig(M, 2), T.round_sig(N, 2))
    assert T._top_speed(fins_mission) == pytest.approx(2.554, abs=2e-3)   # PVS: 2.554 m/s at 1525 rpm
    assert out["u_max"] == 2.6
    # Fossen's pole placement on the nominal yaw model puts the decoupled poles at wn_r
    g = P.gains()
    roots = np.roots([P.m_r, -P.N_r + g.Kd_r, g.Kp_r])
    assert np.allclose(np.abs(roots), P.wn_r, rtol=1e-9)
    # the bandwidth is the smallest integer that damps the coupled model: zeta >= 0.7 at the design speed
    nm = T.nominal_model(fins_mission, fins_mission.speed_water)
    assert min(-p.real / abs(p) for p in T._attitude_poles(nm, g)) >= 0.7


@pytest.mark.parametrize("name", ["remus100-fins", "remus100-fins-limit"])
def test_the_shipped_remus_missions_carry_the_ppc_rules_output(name):
    system = scenarios.load(name, fmu_dir="/nonexistent")
    ctl = dict(system.component("controller").parameters)
    rule = T.ppc_rule(T.mission_of(system), u0=float(system.component("plant").parameters["u0"]))
    assert {k: ctl[k] for k in rule} == pytest.approx(rule)
    assert set(ctl) - set(rule) == {"strict"}


def test_ppc_rule_refuses_a_wrench_level_plant(paper_mission):
    with pytest.raises(ValueError, match="has no allocator"):
        T.ppc_rule(paper_mission)


def test_round_sig():
    assert T.round_sig(0.7302, 1) == 0.7 and T.round_sig(3800.2, 2) == 3800.0 and T.round_sig(0.0, 2) == 0.0
    assert T.round_sig(-18.934, 4) == -18.93


@pytest.mark.slow
def test_remus100_fins_holds_every_funnel_over_the_whole_mission(fmu_dir):
    """The shipped mission, full duration, PPC tuned by its rule: no channel leaves its funnel."""
    from cosim.engine.master import run

    system = scenarios.load("remus100-fins", fmu_dir=fmu_dir)
    assert system.stop_time == 260.0
    d = run(system).data
    assert d["time"][-1] == pytest.approx(260.0)
    assert d["controller.funnel.violations"][-1] == 0
    peaks = [d[f"controller.xi_peak.{c}"][-1] for c in "dotuqr"]
    assert max(peaks) < 1.0
    assert max(peaks) > 0.3                                     # the funnels do work: not trivially wide
    assert d["disturbance.current.y"][0] == pytest.approx(-0.4)


def test_cosim_list_shows_both_remus_missions(capsys):
    from cosim.cli import main as cli_main

    assert cli_main(["list"]) == 0
    out = capsys.readouterr().out
    assert "remus100-fins-limit" in out and "rudder's limit" in out
    assert "\nremus100-fins " in out
