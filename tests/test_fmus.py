"""The FMUs, built once per session (fixture ``fmu_dir``), against their
interface contract and the behaviour the model files promise.

- the contract (names, causality, type, unit) of the paper's four FMUs is
  written here as data (the REMUS plant's, the allocator's and the LOS/PID
  controller's are in test_remus100.py, test_allocation.py, test_lospid.py
  and the README's tables); every FMU's Reals have units and descriptions;
- each FMU runs alone in ``fmpy.simulate_fmu`` (plant and controller with a
  structured-array input) against analytic or numpy oracles;
- the four, wired by name as in the paper, run out of the box with their
  defaults and match the same loop written on the pure core;
- instances are independent, ``fmi2Reset`` reproduces a fresh run;
- every bad input of the status policy gives an error status, not a crash,
  with a message naming the variable, its value and what is allowed.

The model-independent FMI checks are the checklist (tests/test_check.py:
``python -m cosim check`` on every FMU) and tests/compliance/ (what the
checklist cannot know: units, exact messages, parameters, paths).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from numpy.testing import assert_allclose

from fmi_harness import (DISCARD, FATAL, MODELS, OK, Instance, Model, R_YAW90, assert_bitwise_equal,
                         controller_inputs, grid, plant_inputs, run, run_pair)

#: the paper's loop: plant, controller, disturbance, reference (wired by name)
PAPER4 = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory")

# =========================================================================== the contract as data

_AX6 = "uvwpqr"
_NU_UNIT = dict(zip(_AX6, ["m/s"] * 3 + ["rad/s"] * 3))
_RIJ = [f"{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
_RHO_UNIT = {"d": "m", "o": "1", "t": "1", "u": "m/s", "q": "rad/s", "r": "rad/s"}
_K_UNIT = {"d": "m/s", "o": "rad/s", "t": "rad/s", "u": "N", "q": "N.m", "r": "N.m"}
_WAVE_UNIT = dict(zip("XYZKMN", ["N"] * 3 + ["N.m"] * 3))

# model -> {variable: (causality, type, unit)}; unit None for Integer/Boolean
CONTRACT: dict[str, dict[str, tuple[str, str, str | None]]] = {
    "AuvPlant": {
        "tau.X": ("input", "Real", "N"), "tau.M": ("input", "Real", "N.m"), "tau.N": ("input", "Real", "N.m"),
        **{f"wave.{d}": ("input", "Real", u) for d, u in _WAVE_UNIT.items()},
        **{f"current.{c}": ("input", "Real", "m/s") for c in "xyz"},
        **{f"pose.{c}": ("output", "Real", "m") for c in "xyz"},
        **{f"pose.R{ij}": ("output", "Real", "1") for ij in _RIJ},
        **{f"pose.{a}": ("output", "Real", "rad") for a in ("roll", "pitch", "yaw")},
        **{f"nu.{c}": ("output", "Real", _NU_UNIT[c]) for c in _AX6},
        **{n: ("parameter", "Real", "kg") for n in ("m_u", "m_v", "m_w")},
        **{n: ("parameter", "Real", "kg.m2") for n in ("m_p", "m_q", "m_r")},
        **{n: ("parameter", "Real", "kg/s") for n in ("X_u", "Y_v", "Z_w")},
        **{n: ("parameter", "Real", "kg.m2/s") for n in ("K_p", "M_q", "N_r")},
        **{f"{c}0": ("parameter", "Real", "m") for c in "xyz"},
        **{f"R0_{ij}": ("parameter", "Real", "1") for ij in _RIJ},
        **{f"{c}0": ("parameter", "Real", _NU_UNIT[c]) for c in _AX6},
        "h_int": ("parameter", "Real", "s"),
    },
    "PpcController": {
        **{f"pose.{c}": ("input", "Real", "m") for c in "xyz"},
        **{f"pose.R{ij}": ("input", "Real", "1") for ij in _RIJ},
        "nu.u": ("input", "Real", "m/s"), "nu.q": ("input", "Real", "rad/s"), "nu.r": ("input", "Real", "rad/s"),
        **{f"ref.{c}": ("input", "Real", "m") for c in "xyz"},
        "tau.X": ("output", "Real", "N"), "tau.M": ("output", "Real", "N.m"), "tau.N": ("output", "Real", "N.m"),
        "err.e_d": ("output", "Real", "m"), "err.e_o": ("output", "Real", "1"), "err.e_t": ("output", "Real", "1"),
        "cmd.u_d": ("output", "Real", "m/s"), "cmd.q_d": ("output", "Real", "rad/s"),
        "cmd.r_d": ("output", "Real", "rad/s"),
        **{f"xi.{c}": ("output", "Real", "1") for c in "dotuqr"},
        **{f"rho.{c}": ("output", "Real", _RHO_UNIT[c]) for c in "dotuqr"},
        # added in b8245de (running peak |xi|, for campaigns that do not record every step)
        **{f"xi_peak.{c}": ("output", "Real", "1") for c in "dotuqr"},
        "funnel.ok": ("output", "Boolean", None), "funnel.violations": ("output", "Integer", None),
        # added for issue 9 (the first exit as data, so that no study reads log text)
        "funnel.first_exit_time": ("output", "Real", "s"), "funnel.first_exit_channel": ("output", "Integer", None),
        **{f"k_{c}": ("parameter", "Real", _K_UNIT[c]) for c in "dotuqr"},
        **{f"rho_{c}_0": ("parameter", "Real", _RHO_UNIT[c]) for c in "dotuqr"},
        **{f"rho_{c}_inf": ("parameter", "Real", _RHO_UNIT[c]) for c in "dotuqr"},
        **{f"l_{c}": ("parameter", "Real", "1/s") for c in "dotuqr"},
        "rho_low": ("parameter", "Real", "m"), "strict": ("parameter", "Boolean", None),
    },
    "OceanDisturbance": {
        **{f"current.{c}": ("output", "Real", "m/s") for c in "xyz"},
        **{f"wave.{d}": ("output", "Real", u) for d, u in _WAVE_UNIT.items()},
        **{f"current_{c}": ("parameter", "Real", "m/s") for c in "xyz"},
        "gm_speed_sigma": ("parameter", "Real", "m/s"), "gm_dir_sigma": ("parameter", "Real", "rad"),
        "gm_tau": ("parameter", "Real", "s"), "n_sines": ("parameter", "Integer", None),
        "amp_min": ("parameter", "Real", "1"), "amp_max": ("parameter", "Real", "1"),
        "freq_min": ("parameter", "Real", "rad/s"), "freq_max": ("parameter", "Real", "rad/s"),
        **{f"gain_{d}": ("parameter", "Real", "1") for d in "XYZKMN"},
        "seed": ("parameter", "Integer", None),
    },
    "ReferenceTrajectory": {
        **{f"ref.{c}": ("output", "Real", "m") for c in "xyz"},
        "shape": ("parameter", "Integer", None),
        **{f"center_{c}": ("parameter", "Real", "m") for c in "xyz"},
        "radius": ("parameter", "Real", "m"), "omega": ("parameter", "Real", "rad/s"),
        "phase": ("parameter", "Real", "rad"), "axial_speed": ("parameter", "Real", "m/s"),
        **{f"axis_{c}": ("parameter", "Real", "1") for c in "xyz"},
        **{f"start_{c}": ("parameter", "Real", "1") for c in "xyz"},
    },
}

#: The paper's initial configuration (Sec. V) with the proper R(0) of findings.md sec. 1.
PAPER_START = controller_inputs()


@pytest.fixture(scope="module")
def models(fmu_models) -> dict[str, Model]:
    return fmu_models


# =========================================================================== static contract

@pytest.mark.parametrize("model", PAPER4)
def test_contract_names_causality_type_and_units(models, model):
    m = models[model]
    got = {v.name: (v.causality, v.type, v.unit if v.type == "Real" else None) for v in m.md.modelVariables}
    want = CONTRACT[model]
    missing = sorted(set(want) - set(got))
    extra = sorted(set(got) - set(want))
    assert not missing and not extra, f"missing {missing}, not in the contract {extra}"
    wrong = {n: (got[n], want[n]) for n in want if got[n] != want[n]}
    assert not wrong, wrong


def test_controller_reads_no_unactuated_velocity(models):
    """The paper's point: no v, w, p measurement enters the law."""
    names = set(models["PpcController"].inputs)
    assert not names & {"nu.v", "nu.w", "nu.p"}
    assert {"nu.u", "nu.q", "nu.r"} <= names


@pytest.mark.parametrize("model", MODELS)
def test_every_real_has_a_unit_and_every_variable_a_description(models, model):
    m = models[model]
    defined = {u.name for u in m.md.unitDefinitions}
    for v in m.md.modelVariables:
        assert v.description and len(v.description) > 5, v.name
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"
            assert v.unit in defined, f"{v.name}: unit {v.unit!r} not in UnitDefinitions"


@pytest.mark.parametrize("model", MODELS)
def test_default_experiment(models, model):
    de = models[model].md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 200.0, 0.001)


def test_default_wiring_by_name_connects_every_input_once(models):
    """In the paper's loop each input has exactly one source: an output of another FMU with the same
    name and unit."""
    four = {k: models[k] for k in PAPER4}
    outs = {}
    for name, m in four.items():
        for v in m.md.modelVariables:
            if v.causality == "output":
                outs.setdefault(v.name, []).append((name, v.unit))
    wiring = {}
    for name, m in four.items():
        for v in m.md.modelVariables:
            if v.causality == "input":
                src = [(s, u) for s, u in outs.get(v.name, []) if s != name]
                assert len(src) == 1, f"{name}.{v.name}: sources {src}"
                assert src[0][1] == v.unit, f"{name}.{v.name}: unit {v.unit} <- {src[0]}"
                wiring[f"{name}.{v.name}"] = src[0][0]
    assert {k for k, s in wiring.items() if s == "AuvPlant"} == \
        {f"PpcController.{n}" for n in models["PpcController"].inputs if not n.startswith("ref.")}
    assert {k for k, s in wiring.items() if s == "ReferenceTrajectory"} == {f"PpcController.ref.{c}" for c in "xyz"}
    assert {k for k, s in wiring.items() if s == "PpcController"} == {f"AuvPlant.tau.{c}" for c in "XMN"}
    assert {k for k, s in wiring.items() if s == "OceanDisturbance"} == \
        {f"AuvPlant.wave.{d}" for d in "XYZKMN"} | {f"AuvPlant.current.{c}" for c in "xyz"}


# =========================================================================== alone in simulate_fmu

def _structured_input(t, columns: dict):
    dtype = [("time", np.float64)] + [(n, np.float64) for n in columns]
    sig = np.zeros(len(t), dtype=dtype)
    sig["time"] = t
    for n, v in columns.items():
        sig[n] = v
    return sig


def test_plant_alone_in_simulate_fmu_matches_the_analytic_surge_solution(models):
    """Constant thrust from rest, R0 = yaw +90 deg (n = +y): u(t) = u_ss (1 - e^(-t/T)),
    y(t) = y0 + u_ss (t - T (1 - e^(-t/T))); nothing else moves.  CS steps at output_interval."""
    m = models["AuvPlant"]
    X = 140.0
    t = np.array([0.0, 10.0])
    sig = _structured_input(t, {"tau.X": np.full(2, X)})
    res = simulate_fmu(str(m.unzip_dir), stop_time=10.0, output_interval=0.1, input=sig,
                       output=["pose.x", "pose.y", "pose.z", "nu.u", "nu.v", "nu.r", "pose.yaw"])
    assert len(res) == 101
    u_ss, T = X / 70.0, 215.0 / 70.0
    tt = res["time"]
    assert_allclose(tt, 0.1 * np.arange(101), atol=1e-12)
    assert_allclose(res["nu.u"], u_ss * (1 - np.exp(-tt / T)), rtol=1e-9, atol=1e-12)
    assert_allclose(res["pose.y"], -15.0 + u_ss * (tt - T * (1 - np.exp(-tt / T))), rtol=1e-9)
    assert_allclose(res["pose.x"], -65.0, atol=1e-12)
    assert_allclose(res["pose.z"], 5.0, atol=1e-12)
    assert np.all(res["nu.v"] == 0.0) and np.all(res["nu.r"] == 0.0)
    assert_allclose(res["pose.yaw"], math.pi / 2, atol=1e-12)


def test_controller_alone_in_simulate_fmu_samples_and_holds_the_law(models):
    """Constant inputs at the paper's start: row 0 is the law at t = 0 (set in
    initialization), row k >= 1 the law at t_(k-1) (computed in doStep(t_(k-1), h)
    and held).  The funnels shrink around the fixed error, so the controller
    leaves them: saturated rows and funnel.ok must match the numpy oracle too."""
    from auvppc.control import PpcParams
    from test_core import oracle_law

    m = models["PpcController"]
    t = np.array([0.0, 1.0])
    sig = _structured_input(t, {k: np.full(2, v) for k, v in PAPER_START.items()})
    outs = ["tau.X", "tau.M", "tau.N", "err.e_d", "err.e_o", "err.e_t", "cmd.u_d", "cmd.q_d", "cmd.r_d",
            *(f"xi.{c}" for c in "dotuqr"), *(f"rho.{c}" for c in "dotuqr"), "funnel.ok", "funnel.violations"]
    res = simulate_fmu(str(m.unzip_dir), stop_time=0.5, output_interval=0.01, input=sig, output=outs)
    assert len(res) == 51
    P = PpcParams()
    p = [PAPER_START[f"pose.{c}"] for c in "xyz"]
    R = [PAPER_START[f"pose.R{ij}"] for ij in _RIJ]
    ref = [PAPER_START[f"ref.{c}"] for c in "xyz"]
    inside_at = []
    for k in range(len(res)):
        t_law = 0.0 if k == 0 else 0.01 * (k - 1)
        tau, err, cmd, xi, rho = oracle_law(P, t_law, p, R, (0.0, 0.0, 0.0), ref)
        row = res[k]
        assert_allclose([row[n] for n in outs[:3]], tau, rtol=1e-9, atol=1e-9)
        assert_allclose([row[n] for n in outs[3:6]], err, rtol=1e-12)
        assert_allclose([row[n] for n in outs[6:9]], cmd, rtol=1e-9, atol=1e-12)
        assert_allclose([row[n] for n in outs[9:15]], xi, rtol=1e-9)
        assert_allclose([row[n] for n in outs[15:21]], rho, rtol=1e-13)
        inside_at.append(all(abs(x) < 1 for x in xi))
        assert bool(row["funnel.ok"]) == inside_at[k]
        # an episode starts at a step whose law is outside while the previous step's was inside
        episodes = sum(1 for j in range(1, k + 1) if not inside_at[j] and (j == 1 or inside_at[j - 1]))
        assert row["funnel.violations"] == episodes
    assert not all(inside_at) and res["funnel.violations"][-1] == 1   # one episode: it never re-entered


# =========================================================================== wired as in the paper

def test_four_fmus_wired_as_in_the_paper_run_out_of_the_box(models):
    """Defaults only.  Gauss-Seidel at h = 1 ms for 2 s (findings.md sec. 2):
    sources, then controller (reads plant and reference at t_k), then plant.
    Compared with the same loop written on the pure core, and the funnels hold."""
    h, n = 0.001, 2000
    P = {k: Instance(models[k]) for k in PAPER4}
    plant, ctrl, dis, ref = P["AuvPlant"], P["PpcController"], P["OceanDisturbance"], P["ReferenceTrajectory"]
    m_ctrl = models["PpcController"]
    ctrl_in = m_ctrl.inputs
    plant_out_for_ctrl = [n_ for n_ in ctrl_in if not n_.startswith("ref.")]
    plant_in = models["AuvPlant"].inputs
    dis_out = models["OceanDisturbance"].outputs
    try:
        for inst in (ref, dis, plant):
            assert inst.init() == OK, inst.errors
        assert ctrl.init(inputs=dict(zip(ctrl_in, plant.get(plant_out_for_ctrl) + ref.get(["ref.x", "ref.y",
                                                                                         "ref.z"])))) == OK, ctrl.errors
        e_d, e_o, ok, rho_d, pos = [], [], [], [], []
        for k in range(n):
            t = k * h
            ctrl.set(dict(zip(ctrl_in, plant.get(plant_out_for_ctrl) + ref.get(["ref.x", "ref.y", "ref.z"]))))
            assert ctrl.step(t, h) == OK, ctrl.errors
            y = ctrl.get(["tau.X", "tau.M", "tau.N", "err.e_d", "rho.d", "funnel.ok", "err.e_o"])
            src = dict(zip(dis_out, dis.get(dis_out)))
            plant.set({**dict(zip(["tau.X", "tau.M", "tau.N"], y[:3])), **{k_: src[k_] for k_ in plant_in[3:]}})
            for inst in (plant, ref, dis):
                assert inst.step(t, h) == OK, inst.errors
            e_d.append(y[3])
            rho_d.append(y[4])
            ok.append(y[5])
            e_o.append(y[6])
            pos.append(plant.get(["pose.x", "pose.y", "pose.z", "nu.u"]))
        assert all(ok) and ctrl.get1("funnel.violations") == 0
        assert all(not inst.errors for inst in P.values())
    finally:
        for inst in P.values():
            inst.terminate_and_free()
    e_d, rho_d = np.array(e_d), np.array(rho_d)
    assert np.all((0.05 < e_d) & (e_d < rho_d))
    assert abs(e_o[0]) > 0.68 and abs(e_o[-1]) < 0.1   # it turned toward the reference (e_o(0) = -0.688)
    assert pos[-1][3] > 1.0                            # and surges toward it

    # the same loop on the core (same order, same zero-order hold): the monolithic oracle,
    # whose row k is the state at t_k, before the step that pos[k] ends
    from cosim.monolithic import run_monolithic

    mono = run_monolithic(step=h, stop_time=n * h, record_every=1).data
    core = np.column_stack([mono[c][1:] for c in ("x", "y", "z", "u")])
    pos = pos[:-1]
    assert_allclose(np.array(pos), np.array(core), rtol=0, atol=1e-9)


# =========================================================================== instances and reset

def test_two_plants_with_different_parameters_interleaved_equal_their_solo_runs(models):
    m = models["AuvPlant"]
    pts = grid(2.0, 0.01)
    heavy = {"m_u": 400.0, "m_v": 500.0, "N_r": -20.0}
    double = lambda t: {k: 2.0 * v for k, v in plant_inputs(t).items()}   # noqa: E731
    solo_a = _run_params(m, {}, pts, plant_inputs, plant_inputs(0.0))
    solo_b = _run_params(m, heavy, pts, double, double(0.0))
    rows_a, rows_b = run_pair(m, pts, ({}, plant_inputs), (heavy, double))
    assert_bitwise_equal(rows_a, solo_a, "instance A")
    assert_bitwise_equal(rows_b, solo_b, "instance B")
    assert not np.array_equal(solo_a, solo_b)


def test_two_disturbances_with_different_seeds_are_independent(models):
    m = models["OceanDisturbance"]
    pts = grid(5.0, 0.05)
    gm = {"gm_speed_sigma": 0.2, "gm_dir_sigma": 0.1}
    solo = {s: _run_params(m, {**gm, "seed": s}, pts) for s in (1, 2)}
    ra, rb = run_pair(m, pts, ({**gm, "seed": 1}, None), ({**gm, "seed": 2}, None))
    assert_bitwise_equal(ra, solo[1], "seed 1")
    assert_bitwise_equal(rb, solo[2], "seed 2")
    assert not np.array_equal(solo[1], solo[2])


def _run_params(m, params, pts, inputs=None, init_inputs=None):
    with Instance(m) as i:
        assert i.init(params, init_inputs) == OK, i.errors
        return run(i, pts, m.outputs, inputs)


def test_reset_after_a_discarded_step_reproduces_a_fresh_run(models):
    """strict = true: the funnel exit discards a step; fmi2Reset, a normal
    initialization and the same run then equal a fresh instance bit for bit."""
    m = models["PpcController"]
    pts = grid(0.3, 0.01)
    with Instance(m) as i:
        assert i.init({"strict": True}, PAPER_START) == OK
        for t in pts[:-1]:
            status = i.step(t, 0.01)
            if status != OK:
                break
        assert status == DISCARD and "funnel exit" in i.errors[-1]
        assert i.call("reset") == OK
        assert i.init({"strict": False}, PAPER_START) == OK
        again = run(i, pts, m.outputs, lambda t: PAPER_START)
    fresh = _run_params(m, {"strict": False}, pts, lambda t: PAPER_START, PAPER_START)
    assert_bitwise_equal(again, fresh, "after reset")


# =========================================================================== bad inputs

@pytest.mark.parametrize("model,name", [("AuvPlant", "tau.M"), ("AuvPlant", "current.y"), ("AuvPlant", "wave.K"),
                                        ("PpcController", "nu.r"), ("PpcController", "pose.R22"),
                                        ("PpcController", "ref.z")])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")], ids=["nan", "inf", "-inf"])
def test_non_finite_input_discards_the_step_naming_the_input(models, model, name, bad):
    m = models[model]
    good = plant_inputs(0.0) if model == "AuvPlant" else PAPER_START
    with Instance(m) as i:
        assert i.init({}, good) == OK
        before = i.get(m.outputs)
        assert i.set({name: bad}) == OK
        assert i.step(0.0, 0.01) == DISCARD
        assert i.errors == [f"{model} '{i.name}': input {name} = {bad!r} is not finite; inputs must be finite numbers"]
        assert i.set({name: good[name]}) == OK                 # still usable, time did not move
        assert i.get(m.outputs) == before                      # the good inputs again: same outputs
        assert i.step(0.0, 0.01) == OK


# model -> case -> (parameters, extra init inputs, fragments the logged error must contain)
INIT_FAILURES = {
    "AuvPlant": {
        "mass 0": ({"m_u": 0.0}, {}, ["cannot initialize", "m_u = 0.0 must be > 0 (a mass or inertia)"]),
        "inertia < 0": ({"m_r": -80.0}, {}, ["m_r = -80.0 must be > 0"]),
        "damping 0": ({"X_u": 0.0}, {}, ["X_u = 0.0 must be < 0 (linear damping is dissipative)"]),
        "damping > 0": ({"K_p": 5.0}, {}, ["K_p = 5.0 must be < 0"]),
        "paper R0": ({f"R0_{ij}": v for ij, v in zip(_RIJ, (0, 1, 0, 1, 0, 0, 0, 0, 1))}, {},
                     ["R0 (R0_11..R0_33) has determinant -1, not +1", "reflection",
                      "use [[0,-1,0],[1,0,0],[0,0,1]]"]),
        "R0 not orthonormal": ({"R0_33": 1.01}, {}, ["R0 (R0_11..R0_33) is not orthonormal",
                                                     "max |R^T R - I| = 0.0201 > 1e-06"]),
        "h_int 0": ({"h_int": 0.0}, {}, ["h_int = 0.0 s must be > 0"]),
        "x0 nan": ({"x0": float("nan")}, {}, ["x0 = nan must be finite"]),
    },
    "PpcController": {
        "paper literal Sec. V": ({"rho_o_0": 0.45, "rho_r_0": 2.0}, PAPER_START,
                                 ["condition b of Sec. IV-A fails", "rho_o_0 must exceed |e_o(0)| = 0.688",
                                  "(it is 0.45)"]),
        "rho_o corrected, rho_r paper": ({"rho_o_0": 0.8, "rho_r_0": 2.0}, PAPER_START,
                                         ["condition c of the dynamic controller", "rho_r_0 must exceed",
                                          "= 2.589 rad/s", "(it is 2)"]),
        "gain 0": ({"k_q": 0.0}, PAPER_START, ["k_q = 0.0 must be > 0"]),
        "e_d = 0 (all inputs at the origin, R = I)": (
            {}, controller_inputs(p=(0.0, 0.0, 0.0), R=(1, 0, 0, 0, 1, 0, 0, 0, 1), ref=(0.0, 0.0, 0.0)),
            ["Assumption 1a fails: e_d(0) = 0 m must exceed rho_low = 0.05 m"]),
    },
    "OceanDisturbance": {
        "amp_min > amp_max": ({"amp_min": 2.0, "amp_max": 1.0}, {}, ["amp_min = 2.0 must be <= amp_max = 1.0"]),
        "gm_tau 0": ({"gm_tau": 0.0}, {}, ["gm_tau = 0.0 must be > 0 s"]),
    },
    "ReferenceTrajectory": {
        "radius < 0": ({"radius": -1.0}, {}, ["radius = -1.0 must be >= 0 m"]),
        "shape 2": ({"shape": 2}, {}, ["shape = 2 must be 0 (helix) or 1 (line)"]),
    },
}


_INIT_CHILD = """
m = Model(ARGS["fmu"], ARGS["unzip"])
RESULT["cases"] = {}
for case, (params, inputs) in ARGS["cases"].items():
    i = Instance(m)
    r = {"status": i.init(params, inputs)}
    r["init_errors"] = list(i.errors)
    r["step"] = i.step(0.0, 0.001)
    r["name"] = i.name
    r["errors"] = i.errors
    r["terminate"] = i.call("terminate")
    i.free()
    r["freed"] = True
    RESULT["cases"][case] = r
"""


@pytest.fixture(scope="module")
def init_failures(models):
    """One child process per FMU, its cases one after the other in fresh instances (a crash would be a
    failed test, not a dead pytest; the template never raises, so a case cannot spoil the next)."""
    from fmi_harness import run_children

    jobs = {m: (_INIT_CHILD, {"fmu": str(models[m].fmu), "unzip": str(models[m].unzip_dir),
                              "cases": {c: (params, inputs) for c, (params, inputs, _) in cases.items()}})
            for m, cases in INIT_FAILURES.items()}
    return run_children(jobs)


@pytest.mark.parametrize("model,case", [(m, c) for m, cs in INIT_FAILURES.items() for c in cs])
def test_inadmissible_parameters_fail_initialization_with_a_message(init_failures, model, case):
    _, _, fragments = INIT_FAILURES[model][case]
    child = init_failures[model]
    assert child.result is not None, child.describe()          # no crash, through terminate and free
    r = child.result["cases"][case]
    # pythonfmu 0.7.0 can return only OK here: the failure is the fmi2Error message logged during
    # exitInitializationMode, and the error state it leaves (template policy)
    assert r["status"] == OK and len(r["init_errors"]) == 1
    msg = r["init_errors"][0]
    assert msg.startswith(f"{model} '{r['name']}': cannot initialize: ")
    missing = [f for f in fragments if f not in msg]
    assert not missing, f"{msg!r} lacks {missing}"
    assert r["step"] == DISCARD                                # sticky: the next doStep is refused ...
    assert r["errors"][1].startswith(f"{model} '{r['name']}': fmi2DoStep refused: the instance is in the "
                                     f"error state since: cannot initialize: ")   # ... with the message
    assert r["terminate"] == OK and r["freed"] and len(r["errors"]) == 2


@pytest.mark.parametrize("h", [0.0, -0.01, float("nan")], ids=["zero", "negative", "nan"])
@pytest.mark.parametrize("model", MODELS)
def test_step_size_not_positive_is_discarded(models, model, h):
    m = models[model]
    inputs = {"AuvPlant": plant_inputs(0.0), "PpcController": PAPER_START}.get(model, {})
    with Instance(m) as i:
        assert i.init({}, inputs) == OK
        assert i.step(0.0, h) == DISCARD
        assert i.errors == [f"{model} '{i.name}': communicationStepSize = {h!r} must be finite and > 0"]
        assert i.step(0.0, 0.01) == OK


# =========================================================================== funnel exits

def _aligned(nu_r: float, u: float = 0.0) -> dict:
    """R = I at the origin, the target 20 m straight ahead: e_o = e_t = 0, so
    r_d = q_d = 0 and xi_r = nu_r / rho_r(t)."""
    return controller_inputs(p=(0.0, 0.0, 0.0), R=(1, 0, 0, 0, 1, 0, 0, 0, 1), nu=(u, 0.0, nu_r), ref=(20.0, 0.0, 0.0))


def test_funnel_exit_strict_discards_the_step_with_an_error(models):
    m = models["PpcController"]
    with Instance(m) as i:
        assert i.init({"strict": True}, _aligned(0.0)) == OK
        assert i.step(0.0, 0.01) == OK
        i.set(_aligned(5.0))                                    # |xi_r| = 5 / rho_r(0.01) > 1
        assert i.step(0.01, 0.01) == DISCARD
        assert len(i.errors) == 1
        msg = i.errors[0]
        xi = 5.0 / (2.9 * math.exp(-0.01) + 0.1)
        assert f"funnel exit at t = 0.01 s: |xi_r| = {xi:.4g} >= 1 (strict = true)" in msg
        assert "set strict = false" in msg


def test_funnel_exit_saturates_counts_episodes_and_logs_each_once(models):
    """strict = false: in, out, out, in, in, out, in -> two episodes, two warnings."""
    from auvppc.funnel import XI_SAT, T

    m = models["PpcController"]
    u_d = 5.0 * T((20.0 - 0.5 * (40.0 + 0.05)) / (0.5 * (40.0 - 0.05)))
    pattern = [0.0, 5.0, 5.0, 0.0, 0.0, 5.0, 0.0]
    with Instance(m) as i:
        assert i.init({}, _aligned(0.0, u_d)) == OK
        seen = []
        for k, r in enumerate(pattern):
            i.set(_aligned(r, u_d))
            assert i.step(0.01 * k, 0.01) == OK
            ok, nviol, tau_n, xi_r = i.get(["funnel.ok", "funnel.violations", "tau.N", "xi.r"])
            seen.append((ok, nviol))
            if r:
                assert not ok and abs(xi_r) > 1
                assert tau_n == pytest.approx(-100.0 * T(XI_SAT), rel=1e-12)   # saturated, finite
            else:
                assert ok and abs(xi_r) < 1e-3
        assert seen == [(True, 0), (False, 1), (False, 1), (True, 1), (True, 1), (False, 2), (True, 2)]
        # the first exit as data: the communication point t = 0.01 s, channel 6 = r
        assert i.get(["funnel.first_exit_time", "funnel.first_exit_channel"]) == [0.01, 6]
        assert len(i.warnings) == 2
        assert "funnel exit #1 at t = 0.01 s: |xi_r| = " in i.warnings[0]
        assert "funnel exit #2 at t = 0.05 s" in i.warnings[1]
        assert all("xi saturated at +-(1 - 1e-3)" in w for w in i.warnings)
        back = [msg for s, _, msg in i.messages if s == OK]
        assert len(back) == 2 and all("back inside the funnel" in b for b in back)
        assert not i.errors
        assert i.get1("xi_peak.r") == pytest.approx(5.0 / (2.9 * math.exp(-0.05) + 0.1), rel=1e-12)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_controller_outputs_read_after_a_non_finite_input_stay_finite(models, bad):
    """Direct feedthrough recomputes outputs on a read after a set, but never
    from a non-finite input: the held outputs stay, an error is logged, and the
    next doStep refuses."""
    m = models["PpcController"]
    with Instance(m) as i:
        assert i.init({}, PAPER_START) == OK
        before = i.get(m.outputs)
        assert i.set({"pose.x": bad}) == OK
        assert i.get(m.outputs) == before
        assert any("outputs not recomputed: input pose.x" in e for e in i.errors), i.errors
        assert i.step(0.0, 0.01) == DISCARD


# =========================================================================== standalone in other hosts

_STANDALONE = """
import math
m = Model(ARGS["fmu"], ARGS["unzip"])
de = m.md.defaultExperiment
t0, t1, h = float(de.startTime), float(de.stopTime), float(de.stepSize)
if ARGS["engine"] == "fmpy":
    from fmpy import simulate_fmu
    r = simulate_fmu(str(m.unzip_dir), start_time=t0, stop_time=t1, output_interval=h,
                     output=[v for v in m.outputs if m.vars[v].type == "Real"], logger=None)
    RESULT["rows"] = len(r)
    RESULT["t_end"] = float(r["time"][-1])
    RESULT["finite"] = bool(all(math.isfinite(float(x)) for name in r.dtype.names for x in r[name][-5:]))
else:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave
    ex = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(m.fmu), instance_name="alone"))
    RESULT["ok"] = bool(ex.simulate_until(target_time=int(round(t1 * 1e9))))
    RESULT["t_end"] = ex.status().current_time / 1e9
    del ex
"""


@pytest.fixture(scope="module")
def standalone(models):
    from fmi_harness import run_children

    jobs = {(m, e): (_STANDALONE, {"fmu": str(models[m].fmu), "unzip": str(models[m].unzip_dir), "engine": e})
            for m in PAPER4 for e in ("fmpy", "libcosim")}
    return run_children(jobs, timeout=300)


@pytest.mark.parametrize("engine", ["fmpy", "libcosim"])
@pytest.mark.parametrize("model", PAPER4)
def test_each_fmu_runs_its_default_experiment_alone_with_only_start_values(standalone, model, engine):
    """Issue 8: ``fmpy.simulate_fmu`` and libcosim (the FMU alone) over the
    DefaultExperiment (200 s at 1 ms), nothing set: no error, no crash.  The
    paper's four here; all seven run the same 200 s in the compiled C host
    (tests/chost/), and at start values in fmpy in the checklist's
    ``run.start_values`` (tests/test_check.py).  (Each run here is 200,000
    Python-level steps: the other three would add about a minute of CPU.)"""
    if engine == "libcosim":
        pytest.importorskip("libcosimpy")
    child = standalone[(model, engine)]
    assert child.result is not None, child.describe()
    r = child.result
    assert r["t_end"] == pytest.approx(200.0, abs=1e-9)
    if engine == "fmpy":
        assert r["rows"] == 200001 and r["finite"]
    else:
        assert r["ok"]
