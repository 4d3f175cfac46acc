"""``python -m cosim compare``: controller swap, metrics, and the files it writes.

Oracles: a second implementation of every figure in ``comparison.json``,
written here with plain Python loops over the rows of each run's
``results.csv`` (read back with fmpy, not taken from the run in memory);
analytic values on hand-built recordings (a sine wrench, a pose with a
known error); the scenario files for what a swap must keep.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fmpy.util import read_csv

from auvppc.control import PpcParams
from cosim import scenarios
from cosim.cli import main as cli_main
from cosim.analysis import metrics as M
from cosim.compare.swap import controller_component, roles_of, swap_controller
from cosim.engine.system import validate

PAPER_STOP = 3.0
FINS_STOP = 4.0


@pytest.fixture(scope="module")
def fmus(session_fmus):
    """The session's FMUs as the CLI's FMU directory (``ensure_built`` then finds them up to date)."""
    return session_fmus


@pytest.fixture(scope="module")
def paper_out(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp_paper")
    assert cli_main(["compare", "paper", "--stop-time", str(PAPER_STOP), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def fins_out(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp_fins")
    code = cli_main(["compare", "remus100-fins", "--stop-time", str(FINS_STOP), "--out", str(out)])
    return out, code


# --------------------------------------------------------------------------- the oracle

def _trap(y, t) -> float:
    s = 0.0
    for k in range(1, len(t)):
        s += 0.5 * (y[k] + y[k - 1]) * (t[k] - t[k - 1])
    return s


def _rho(f0: float, finf: float, lam: float, t: float) -> float:
    return (f0 - finf) * math.exp(-lam * t) + finf


def _episodes(flags) -> int:
    n, prev = 0, False
    for f in flags:
        if f and not prev:
            n += 1
        prev = f
    return n


def _settle(t, inside):
    if not inside[-1]:
        return None
    k = len(t) - 1
    while k > 0 and inside[k - 1]:
        k -= 1
    return t[k]


def _effort(tau, t, ss) -> dict:
    return {"int_abs": _trap([abs(x) for x in tau], t), "int_sq": _trap([x * x for x in tau], t),
            "total_variation": sum(abs(tau[k] - tau[k - 1]) for k in range(1, len(tau))),
            "total_variation_ss": sum(abs(tau[k] - tau[k - 1]) for k in ss[1:]),
            "peak_abs": max(abs(x) for x in tau)}


def recompute(rows: np.ndarray, funnels: dict, steady_from: float, roles: dict) -> dict:
    """The figures of one run, row by row, from the CSV (see docs/metrics.md for the definitions)."""
    p, ref, c, alloc = roles["plant"], roles["reference"], roles["controller"], roles["allocator"]
    t = [float(x) for x in rows["time"]]
    e_d, e_o, e_t = [], [], []
    for r in rows:
        e = [r[f"{ref}.ref.{a}"] - r[f"{p}.pose.{a}"] for a in "xyz"]
        d = math.sqrt(sum(x * x for x in e))
        o = [r[f"{p}.pose.R{i}2"] for i in (1, 2, 3)]
        n3 = [r[f"{p}.pose.R{i}3"] for i in (1, 2, 3)]
        e_d.append(d)
        e_o.append(sum(a * b for a, b in zip(e, o)) / d if d else 0.0)
        e_t.append(sum(a * b for a, b in zip(e, n3)) / d if d else 0.0)
    F = funnels
    low = F["rho_low"]
    out_d, out_o, out_t, xi_d, xi_o, xi_t = [], [], [], [], [], []
    for k, tk in enumerate(t):
        rd = _rho(F["rho_d_0"], F["rho_d_inf"], F["l_d"], tk)
        ro = _rho(F["rho_o_0"], F["rho_o_inf"], F["l_o"], tk)
        rt = _rho(F["rho_t_0"], F["rho_t_inf"], F["l_t"], tk)
        # outside the funnel: e_d not in (rho_low, rho_d); |e_o| >= rho_o; |e_t| >= rho_t
        out_d.append(not (low < e_d[k] < rd))
        out_o.append(abs(e_o[k]) >= ro)
        out_t.append(abs(e_t[k]) >= rt)
        xi_d.append(abs(e_d[k] - 0.5 * (rd + low)) / (0.5 * (rd - low)))
        xi_o.append(abs(e_o[k]) / ro)
        xi_t.append(abs(e_t[k]) / rt)
    ss = [k for k, tk in enumerate(t) if tk >= steady_from]

    def rms_peak(x):
        v = [abs(x[k]) for k in ss]
        return math.sqrt(sum(a * a for a in v) / len(v)), max(v)

    res = {"errors": {n: rms_peak(x) for n, x in (("e_d", e_d), ("e_o", e_o), ("e_t", e_t))},
           "iae_e_d": _trap(e_d, t),
           "settling_time": {"d": _settle(t, [x <= F["rho_d_inf"] for x in e_d]),
                             "o": _settle(t, [abs(x) <= F["rho_o_inf"] for x in e_o]),
                             "t": _settle(t, [abs(x) <= F["rho_t_inf"] for x in e_t])},
           "exits": {"d": _episodes(out_d), "o": _episodes(out_o), "t": _episodes(out_t)},
           "exits_below_rho_low": _episodes([x <= low for x in e_d]),
           "exits_above_rho_d": _episodes([x >= _rho(F["rho_d_0"], F["rho_d_inf"], F["l_d"], tk)
                                           for x, tk in zip(e_d, t)]),
           "peak_abs_xi": {"d": max(xi_d), "o": max(xi_o), "t": max(xi_t)},
           "effort": {}, "saturation_time": {}}
    for group, prefix in (("effort", f"{c}.tau."), ("effort_allocated", f"{alloc}.alloc.")):
        if prefix + "X" in rows.dtype.names:
            res[group] = {w: _effort([float(x) for x in rows[prefix + w]], t, ss) for w in "XMN"}
    for name in rows.dtype.names:
        if name.startswith(f"{c}.sat.") or (alloc and name.startswith(f"{alloc}.sat.")):
            res["saturation_time"][name] = sum(t[k] - t[k - 1] for k in range(1, len(t)) if rows[name][k])
    return res


def _check_recomputed(out, expect_keys):
    rec = json.loads((out / "comparison.json").read_text())
    assert list(rec["controllers"]) == expect_keys
    for key, c in rec["controllers"].items():
        rows = read_csv(str(out / c["run_dir"] / "results.csv"))
        m = c["metrics"]
        assert m["samples"] == len(rows)
        o = recompute(rows, rec["funnels"], rec["steady_from"], c["roles"])
        for n in ("e_d", "e_o", "e_t"):
            np.testing.assert_allclose([m["errors"][n]["rms_ss"], m["errors"][n]["peak_ss"]], o["errors"][n],
                                       rtol=1e-10, atol=1e-14, err_msg=f"{key} {n}")
        np.testing.assert_allclose(m["iae_e_d"], o["iae_e_d"], rtol=1e-10)
        assert m["settling_time"] == o["settling_time"], key
        assert m["funnel"]["exits"] == o["exits"], key
        assert m["funnel"]["exits_below_rho_low"] == o["exits_below_rho_low"]
        assert m["funnel"]["exits_above_rho_d"] == o["exits_above_rho_d"]
        assert m["funnel"]["held"] == (sum(o["exits"].values()) == 0)
        for ch in "dot":
            np.testing.assert_allclose(m["funnel"]["peak_abs_xi"][ch], o["peak_abs_xi"][ch], rtol=1e-10)
        assert ("effort_allocated" in m) == ("effort_allocated" in o)
        for group in ("effort", "effort_allocated"):
            for w, fig in o.get(group, {}).items():
                for k, v in fig.items():
                    np.testing.assert_allclose(m[group][w][k], v, rtol=1e-10, atol=1e-12,
                                               err_msg=f"{key} {group} {w} {k}")
        assert set(m["saturation_time"]) == set(o["saturation_time"])
        for k, v in o["saturation_time"].items():
            np.testing.assert_allclose(m["saturation_time"][k], v, rtol=1e-10, atol=1e-12, err_msg=k)
    return rec


# --------------------------------------------------------------------------- tests

def test_comparison_json_is_recomputed_from_the_recorded_rows(paper_out):
    rec = _check_recomputed(paper_out, ["ppc", "los-pid"])
    assert rec["stop_time"] == PAPER_STOP
    ppc, los = rec["controllers"]["ppc"], rec["controllers"]["los-pid"]
    assert ppc["completed"] and los["completed"]
    # LOS-PID tuned by its rule on the nominal torpedo: the tuning it always had (LosPidParams' defaults)
    from auvppc.lospid import LosPidParams

    assert los["parameters"] and all(v == getattr(LosPidParams(), k) for k, v in los["parameters"].items())
    assert rec["model_error"] == 0.0
    assert ppc["parameters"]["rho_o_0"] == 0.8            # PPC on the scenario's
    assert rec["funnels"]["rho_o_0"] == 0.8 and rec["funnels"]["rho_low"] == 0.05
    # both start from the same state, so the same t = 0 errors
    assert ppc["metrics"]["funnel"]["peak_abs_xi"]["o"] >= 0.688 / 0.8 - 1e-9
    assert los["metrics"]["saturation_time"]              # its own limit flags were recorded
    assert ppc["own_funnel_violations"] == 0 and "own_funnel_violations" not in los


def test_the_cli_writes_the_report_and_the_figures(paper_out):
    for name in ("comparison.json", "comparison.md", "compare_errors.png", "compare_effort.png",
                 "ppc/results.csv", "ppc/system.toml", "los-pid/results.csv", "los-pid/system.toml"):
        assert (paper_out / name).stat().st_size > 0, name
    md = (paper_out / "comparison.md").read_text()
    assert "| ppc | yes |" in md and "| los-pid | yes |" in md
    toml = (paper_out / "los-pid" / "system.toml").read_text()
    assert 'fmu = "LosPidController"' in toml and "k_d" not in toml


def test_actuator_level_comparison_reports_time_in_saturation(fins_out):
    out, code = fins_out
    rec = _check_recomputed(out, ["ppc", "los-pid"])
    assert code == (0 if all(c["completed"] for c in rec["controllers"].values()) else 1)
    for c in rec["controllers"].values():
        assert c["roles"]["allocator"] == "allocator"
        sat = c["metrics"]["saturation_time"]
        assert {"allocator.sat.n", "allocator.sat.delta_r", "allocator.sat.delta_s"} <= set(sat)
        assert set(c["metrics"]["effort_allocated"]) == {"X", "M", "N"}
    assert rec["step"] == 0.01


def test_swap_keeps_every_connection_and_drops_ppc_only_parameters(fmu_dir):
    system = scenarios.load("paper", fmu_dir=fmu_dir)
    los = swap_controller(system, "LosPidController")
    assert los.connections == system.connections and los.order == system.order
    c = controller_component(los)
    assert (c.name, c.fmu, c.parameters) == ("controller", "LosPidController", {})
    assert validate(los) == []                         # the recording was adapted: nothing unmatched
    assert "controller.xi.*" not in los.record and "controller.sat.*" in los.record
    others = {x.name: x for x in system.components if x.name != "controller"}
    assert {x.name: x for x in los.components if x.name != "controller"} == others
    assert swap_controller(system, "PpcController") is system
    assert roles_of(los) == M.Roles("controller", "plant", "reference", None)
    fins = scenarios.load("remus100-fins", fmu_dir=fmu_dir)
    assert roles_of(fins).allocator == "allocator" and roles_of(fins).plant == "plant"
    with pytest.raises(ValueError, match="not a controller model"):
        swap_controller(system, "AuvPlant")


def test_metrics_on_a_hand_built_recording_match_closed_forms():
    """tau = A sin(t) on [0, pi]: int |tau| = 2A, int tau^2 = A^2 pi / 2, variation 2A;
    a fixed pose with e = (3, 4, 0) in body axes rotated by yaw 90 deg."""
    n = 20001
    t = np.linspace(0.0, math.pi, n)
    names = ["time"] + [f"plant.pose.{c}" for c in ("x", "y", "z", "R11", "R12", "R13", "R21", "R22", "R23",
                                                      "R31", "R32", "R33")]
    names += [f"reference.ref.{c}" for c in "xyz"] + [f"controller.tau.{w}" for w in "XMN"] + ["controller.sat.X"]
    d = np.zeros(n, dtype=[(k, np.bool_ if k.endswith("sat.X") else np.float64) for k in names])
    d["time"] = t
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # n = +y, o = -x, t = +z
    for i in range(3):
        for j in range(3):
            d[f"plant.pose.R{i + 1}{j + 1}"] = R[i, j]
    d["reference.ref.x"], d["reference.ref.y"], d["reference.ref.z"] = -3.0, 4.0, 0.0  # e = (-3, 4, 0)
    for w, A in zip("XMN", (10.0, 2.0, -3.0)):
        d[f"controller.tau.{w}"] = A * np.sin(t)
    d["controller.sat.X"] = t >= math.pi / 2
    P = PpcParams()
    m = M.controller_metrics(d, P, steady_from=0.0)
    assert m["errors"]["e_d"]["rms_ss"] == pytest.approx(5.0)
    assert m["errors"]["e_o"]["peak_ss"] == pytest.approx(3.0 / 5.0)   # e . o = (-3)(-1) = 3
    assert m["errors"]["e_t"]["peak_ss"] == pytest.approx(0.0)
    assert m["iae_e_d"] == pytest.approx(5.0 * math.pi)
    for w, A in zip("XMN", (10.0, 2.0, -3.0)):
        e = m["effort"][w]
        assert e["int_abs"] == pytest.approx(2 * abs(A), rel=1e-7)
        assert e["int_sq"] == pytest.approx(A * A * math.pi / 2, rel=1e-7)
        assert e["total_variation"] == pytest.approx(2 * abs(A), rel=1e-9)
        assert e["peak_abs"] == pytest.approx(abs(A))
    assert m["saturation_time"]["controller.sat.X"] == pytest.approx(math.pi / 2, abs=2 * math.pi / n)
    # e_o = 0.6 leaves rho_o(t) = 0.79 exp(-t) + 0.01 once, at ln(0.79 / 0.59) s, and never comes back
    fu = m["funnel"]
    assert fu["exits"] == {"d": 0, "o": 1, "t": 0} and not fu["held"]
    assert fu["first_exit_time"]["o"] == pytest.approx(math.log(0.79 / 0.59), abs=1e-3)
    assert m["settling_time"] == {"d": None, "o": None, "t": 0.0}


def test_exit_and_settling_counters():
    assert M.exits(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == 3
    assert M.exits(np.array([1, 1], bool)) == 1 and M.exits(np.zeros(4, bool)) == 0
    t = np.arange(6.0)
    assert M.settling_time_into_band(t, np.array([1, 0, 1, 0, 1, 1], bool)) == 4.0
    assert M.settling_time_into_band(t, np.ones(6, bool)) == 0.0
    assert M.settling_time_into_band(t, np.array([1, 1, 1, 1, 1, 0], bool)) is None


def test_bad_controller_list_is_a_usage_error(capsys):
    assert cli_main(["compare", "paper", "--controllers", "ppc,mpc"]) == 2
    assert "choose from ppc, los-pid" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_bad_model_error_is_a_usage_error(capsys, value):
    assert cli_main(["compare", "paper", "--model-error", value]) == 2
    assert "--model-error" in capsys.readouterr().err


def test_swap_with_a_tuning_sets_it_and_refuses_unknown_parameters(fmu_dir):
    from cosim.compare.tuning import lospid_parameters

    system = scenarios.load("remus100-fins", fmu_dir=fmu_dir)
    tuned = lospid_parameters(system, 0.2)
    los = swap_controller(system, "LosPidController", tuned)
    assert controller_component(los).parameters == tuned
    assert tuned["N_max"] < 5.0 and tuned["m_r"] > 8.0       # REMUS's fins; 20 % over its 7.45 kg m^2
    with pytest.raises(ValueError, match="does not declare them"):
        swap_controller(system, "LosPidController", {"k_d": 1.0})


def test_perturbed_plants_are_the_slender_ones_of_the_campaigns_factors():
    """24 single scalings and 4 group corners of the 215-kg torpedo (m_u = 215, m_v = m_w = 265):
    only m_u x2 (430 > 265) and m_v, m_w x0.5 (132.5 < 215) leave the slender class."""
    from cosim.compare.plants import plant_cases

    cases, dropped = plant_cases()
    assert dropped == ["m_u x2", "m_v x0.5", "m_w x0.5"]
    assert len(cases) == 1 + 24 + 4 - 3 and cases[0] == ("nominal", {})
    corners = dict(cases)["masses x2, dampings x0.5"]
    assert corners["m_u"] == 430.0 and corners["m_v"] == 530.0 and corners["X_u"] == -35.0
    assert dict(cases)["N_r x2"] == {"N_r": -100.0}


def test_plants_table_reports_time_saturated_and_the_model_error():
    from cosim.compare.plants import markdown, row

    m = {"t_end": 120.0, "samples": 10,
         "funnel": {"held": False, "exits": {"d": 0, "o": 2, "t": 1}, "exits_above_rho_d": 0,
                    "first_exit_time": {"d": None, "o": 3.0, "t": 1.5}},
         "errors": {"e_d": {"rms_ss": 0.05, "peak_ss": 0.06}}, "iae_e_d": 100.0,
         "effort": {w: {"int_abs": 1.0, "peak_abs": 2.0} for w in "XMN"},
         "saturation_time": {"controller.sat.X": 0.0, "controller.sat.N": 0.25}}
    r = {"plant": "nominal", "controller": "los-pid", "completed": True, **row(m)}
    assert r["saturated_s"] == {"controller.sat.X": 0.0, "controller.sat.N": 0.25} and r["exits"] == 3
    rec = {"scenario": "paper", "stop_time": 120.0, "step": 0.001, "steady_from": 105.9, "controllers": ["los-pid"],
           "dropped": [], "rows": [r], "wall_time_s": 1.0, "workers": 1, "model_error": 0.2}
    md = markdown(rec)
    assert "(LOS-PID tuned on a nominal model +20% wrong)" in md
    assert "| nominal | exit (3; 0) | 0.0500 / 0.0600 | 1, 1, 1 | sat.N 0.25 |" in md
