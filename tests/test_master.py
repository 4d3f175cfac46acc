"""Tests of the stepping loop :mod:`cosim.master` on toy pythonfmu FMUs.

Oracle: the toy models written a second time as plain Python classes, driven
by a plain Python loop that implements the same Jacobi and Gauss-Seidel
exchange and the same initialization (``test_*_matches_oracle``).

Closed loop used throughout (``x' = k*x + y_src`` sampled):

    integ.x -> gain.u,  src.y -> gain.w,  gain.y -> integ.u
"""

from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from fmpy.util import read_csv
from numpy.testing import assert_allclose, assert_array_equal

import cosim.engine.master as master
from cosim import (Component, CosimError, System, SystemDescriptionError, execution_order,
                   initialization_order, run)

A, OMEGA, OFFSET = 1.0, 2.0, 0.3      # source y = OFFSET + A sin(OMEGA t)
K, X0 = -3.0, 0.5                     # gain y = K u + w; integrator x(0)
LOOP = ["integ.x -> gain.u", "src.y -> gain.w", "gain.y -> integ.u"]
COLUMNS = ["src.y", "gain.u", "gain.w", "gain.y", "integ.u", "integ.x"]


def toy_system(fmu_dir, algorithm="gauss-seidel", order=None, step=0.01, stop=2.0, start=0.0,
               interval=None, record=("src.*", "gain.*", "integ.*"), integ=None, connections=LOOP,
               gain=None):
    return System(
        name="toy",
        components=[Component("src", "ToySource", {"amplitude": A, "omega": OMEGA, "offset": OFFSET}),
                    Component("gain", "ToyGain", {"k": K, **(gain or {})}),
                    Component("integ", "ToyIntegrator", {"x0": X0, **(integ or {})})],
        connections=list(connections), step=step, stop_time=stop, start_time=start,
        algorithm=algorithm, order=order, record=list(record), output_interval=interval,
        fmu_dir=fmu_dir)


# --------------------------------------------------------------------------- the oracle


class Src:
    inputs = ()

    def __init__(self, t0):
        self.t0, self.y, self.count = t0, 0.0, 0

    def init(self):
        self.y = OFFSET + A * math.sin(OMEGA * self.t0)

    def step(self, t, h):
        self.count += 1
        self.y = OFFSET + A * math.sin(OMEGA * (t + h))


class Gain:
    inputs = ("u", "w")

    def __init__(self, t0):
        self.u = self.w = self.y = 0.0

    def init(self):
        self.y = K * self.u + self.w

    def step(self, t, h):
        self.y = K * self.u + self.w


class Integ:
    inputs = ("u",)

    def __init__(self, t0):
        self.u, self.x = 0.0, 0.0

    def init(self):
        self.x = X0

    def step(self, t, h):
        self.x = self.x + h * self.u


def oracle(algorithm, order, step, n, t0=0.0):
    """Rows of COLUMNS at t0 + k*step, k = 0..n, from a plain Python exchange loop."""
    m = {"src": Src(t0), "gain": Gain(t0), "integ": Integ(t0)}
    wires = {("gain", "u"): ("integ", "x"), ("gain", "w"): ("src", "y"), ("integ", "u"): ("gain", "y")}

    def set_inputs(name):
        for inp in m[name].inputs:
            s, out = wires[(name, inp)]
            setattr(m[name], inp, getattr(m[s], out))

    for name in ("src", "integ", "gain"):   # sources first, the feedthrough gain last
        set_inputs(name)
        m[name].init()
    for name in m:
        set_inputs(name)

    def row():
        return [m["src"].y, m["gain"].u, m["gain"].w, m["gain"].y, m["integ"].u, m["integ"].x]

    rows = [row()]
    for k in range(n):
        t = t0 + k * step
        if algorithm == "jacobi":
            for name in m:
                set_inputs(name)
            for name in m:
                m[name].step(t, step)
        else:
            for name in order:
                set_inputs(name)
                m[name].step(t, step)
        rows.append(row())
    return np.array(rows)


def columns(result):
    return np.column_stack([result.column(c) for c in COLUMNS])


# --------------------------------------------------------------------------- algorithms


def test_derived_orders(toy_fmu_dir):
    s = toy_system(toy_fmu_dir)
    # gain.y has feedthrough -> gain before integ; integ.x and src.y are states/sources -> their reader first
    assert execution_order(s) == ["gain", "src", "integ"]
    assert initialization_order(s) == ["src", "integ", "gain"]


@pytest.mark.parametrize("order", [None, ["src", "gain", "integ"], ["integ", "src", "gain"]])
def test_gauss_seidel_matches_oracle(toy_fmu_dir, order):
    s = toy_system(toy_fmu_dir, order=order)
    r = run(s)
    used = execution_order(s)
    assert r.order == used
    expect = oracle("gauss-seidel", used, 0.01, 200)
    assert r.steps == 200
    assert_allclose(r.column("time"), 0.01 * np.arange(201), rtol=0, atol=1e-15)
    assert_allclose(columns(r), expect, rtol=0, atol=1e-12)


def test_jacobi_matches_oracle(toy_fmu_dir):
    r = run(toy_system(toy_fmu_dir, algorithm="jacobi"))
    assert_allclose(columns(r), oracle("jacobi", None, 0.01, 200), rtol=0, atol=1e-12)


def test_jacobi_delays_the_feedback_by_one_step(toy_fmu_dir):
    gs = run(toy_system(toy_fmu_dir))
    ja = run(toy_system(toy_fmu_dir, algorithm="jacobi"))
    # Row r holds the inputs applied over [t_{r-1}, t_r].  Under Gauss-Seidel
    # (gain first) the integrator integrated with the gain output computed in
    # that same step from x(t_{r-1}) ...
    assert_array_equal(gs.column("integ.u")[1:], gs.column("gain.y")[1:])
    assert_allclose(gs.column("integ.u"), K * gs.column("gain.u") + gs.column("gain.w"), rtol=0, atol=1e-15)
    # ... under Jacobi with the one of the step before: one step of delay.
    assert_array_equal(ja.column("integ.u")[2:], ja.column("gain.y")[1:-1])
    assert np.max(np.abs(gs.column("integ.x") - ja.column("integ.x"))) > 1e-3


def test_output_interval_and_a_partial_last_interval(toy_fmu_dir):
    r = run(toy_system(toy_fmu_dir, interval=0.07, stop=2.0))   # 200 steps, a row every 7
    expect = oracle("gauss-seidel", ["gain", "src", "integ"], 0.01, 200)
    assert r.steps == 200
    assert len(r.data) == 200 // 7 + 1
    assert_allclose(r.column("time"), 0.07 * np.arange(len(r.data)), rtol=0, atol=1e-12)
    assert_allclose(columns(r), expect[::7], rtol=0, atol=1e-12)


def test_start_time_offset(toy_fmu_dir):
    r = run(toy_system(toy_fmu_dir, start=1.5, stop=2.0))
    assert r.column("time")[0] == 1.5 and r.column("time")[-1] == pytest.approx(2.0, abs=1e-12)
    assert_allclose(columns(r), oracle("gauss-seidel", ["gain", "src", "integ"], 0.01, 50, t0=1.5),
                    rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- initialization


def test_downstream_gain_sees_the_initial_source_value(toy_fmu_dir):
    r = run(toy_system(toy_fmu_dir, stop=0.1))
    row0 = r.data[0]
    assert row0["time"] == 0.0
    assert row0["gain.w"] == OFFSET                  # the source's y(t0), not 0
    assert row0["gain.u"] == X0                      # the integrator's x(t0), not 0
    assert row0["gain.y"] == K * X0 + OFFSET         # computed from them in exitInitializationMode
    assert row0["integ.u"] == K * X0 + OFFSET        # a recorded input holds the t0 value


def test_integer_and_boolean_variables(toy_fmu_dir):
    s = toy_system(toy_fmu_dir, connections=LOOP + ["src.count -> gain.n_in"], interval=0.05, stop=1.0)
    r = run(s)
    assert r.data.dtype["src.count"] == np.int32
    assert r.data.dtype["src.positive"] == np.bool_
    assert_array_equal(r.column("src.count"), 5 * np.arange(21))
    # gain steps before src (Gauss-Seidel), so it holds the count of t_k
    assert_array_equal(r.column("gain.n_out")[1:], 5 * np.arange(1, 21) - 1)
    assert_array_equal(r.column("src.positive"), r.column("src.y") > 0)


def test_strict_toy_gain_rejects_reads_after_sets(toy_fmu_dir):
    """The rule the master must respect is enforced: set u, then get y, is fatal.

    (After the fatal the instance is deliberately leaked; see ``cosim.master``.)
    """
    from ctypes import c_double, c_uint

    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = toy_fmu_dir / "ToyGain.fmu"
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=master.extracted_fmu(path),
                    modelIdentifier="ToyGain", instanceName="strict")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = fmu._functions
    assert f["fmi2SetReal"](fmu.component, (c_uint * 1)(vr["u"]), 1, (c_double * 1)(2.0)) == 0
    assert f["fmi2GetReal"](fmu.component, (c_uint * 1)(vr["y"]), 1, (c_double * 1)()) == 4


# --------------------------------------------------------------------------- recording and CSV


def test_csv_round_trip(toy_fmu_dir, tmp_path):
    r = run(toy_system(toy_fmu_dir, interval=0.1), out_dir=tmp_path)
    back = read_csv(tmp_path / "results.csv")
    assert back.dtype.names == r.data.dtype.names
    for name in r.data.dtype.names:
        assert_array_equal(back[name], r.data[name].astype(np.float64), err_msg=name)
    assert (tmp_path / "system.toml").exists()


def test_csv_text_is_fmpys_byte_for_byte(toy_fmu_dir, tmp_path):
    """The column-wise writer gives the bytes of fmpy.util.write_csv (bools as int8)."""
    import dataclasses

    from fmpy.util import write_csv

    r = run(toy_system(toy_fmu_dir, interval=0.1))
    vals = [0.1, -0.0, 1e-7, 1e16, 123456789.123, math.nan, math.inf, -math.inf, 2.0 ** -1074, 1 / 3]
    data = np.zeros(len(vals), dtype=[("time", np.float64), ("a.x", np.float64), ("a.n", np.int32),
                                      ("a.b", np.bool_)])
    data["time"] = np.arange(len(vals)) * 0.1
    data["a.x"] = vals
    data["a.n"] = np.arange(len(vals)) * -7 + 2 ** 31 - 100
    data["a.b"] = np.arange(len(vals)) % 3 == 0
    mine = dataclasses.replace(r, data=data).write_csv(tmp_path / "mine.csv").read_bytes()
    write_csv(str(tmp_path / "fmpy.csv"), data.astype([(n, np.int8 if data.dtype[n] == np.bool_ else data.dtype[n])
                                                       for n in data.dtype.names]))
    assert mine == (tmp_path / "fmpy.csv").read_bytes()
    assert_array_equal(read_csv(tmp_path / "mine.csv")["a.x"], data["a.x"])


def test_result_helpers(toy_fmu_dir):
    r = run(toy_system(toy_fmu_dir, stop=1.0))
    assert r.real_time_factor > 0
    assert set(r.timings) == {"setup", "loop", "teardown"}
    assert set(r.messages) == {"src", "gain", "integ"}
    with pytest.raises(KeyError, match="did you mean 'integ.x'"):
        r.column("integ.xx")


def test_progress_is_called(toy_fmu_dir, monkeypatch):
    monkeypatch.setattr(master, "PROGRESS_INTERVAL", 0.0)
    monkeypatch.setattr(master, "PROGRESS_CHECK_STEPS", 50)
    calls = []
    run(toy_system(toy_fmu_dir, stop=2.0), progress=lambda t, w: calls.append((t, w)))
    ts = [t for t, _ in calls]
    assert ts == sorted(ts) and len(ts) >= 4
    assert ts[-1] == pytest.approx(2.0)
    assert all(w > 0 for _, w in calls)


# --------------------------------------------------------------------------- failures


def test_discard_mid_run_raises_with_partial_results(toy_fmu_dir, tmp_path):
    s = toy_system(toy_fmu_dir, integ={"fail_at": 0.5}, interval=0.1)
    with pytest.raises(CosimError) as info:
        run(s, out_dir=tmp_path)
    e = info.value
    assert (e.component, e.call, e.status) == ("integ", "fmi2DoStep", 2)
    assert e.time == pytest.approx(0.5, abs=1e-12)
    text = str(e)
    for part in ("integ", "fmi2DoStep", "fmi2Discard", "t = 0.5", "fail_at = 0.5 reached", "100%s sure"):
        assert part in text, part
    assert any("fail_at" in m.message and m.status == 3 for m in e.messages)
    # rows 0..5 (t = 0 .. 0.5) were complete before the failing step
    assert_allclose(e.result.column("time"), [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)
    good = oracle("gauss-seidel", ["gain", "src", "integ"], 0.01, 50)[::10]
    assert_allclose(columns(e.result), good, rtol=0, atol=1e-12)
    assert e.result.steps == 50
    back = read_csv(tmp_path / "results.csv")
    assert_array_equal(back["integ.x"], e.result.column("integ.x"))


def test_fatal_mid_run_only_frees_and_the_process_survives(toy_fmu_dir):
    s = toy_system(toy_fmu_dir, integ={"fatal_at": 0.25}, algorithm="jacobi")
    with pytest.raises(CosimError) as info:
        run(s)
    e = info.value
    assert (e.component, e.call, e.status) == ("integ", "fmi2DoStep", 4)
    assert e.time == pytest.approx(0.25, abs=1e-12)
    assert "fatal_at = 0.25 reached" in str(e)
    assert len(e.result.data) == 26
    # the process is still fine: the next run works
    assert run(toy_system(toy_fmu_dir, stop=0.1)).steps == 10


def test_invalid_system_is_rejected_before_running(toy_fmu_dir):
    s = toy_system(toy_fmu_dir, connections=LOOP + ["gain.y -> integ.x"], gain={"kk": 1.0})
    with pytest.raises(SystemDescriptionError) as info:
        run(s)
    msg = str(info.value)
    assert "2 problems" in msg
    assert "destination 'integ.x' is an output" in msg
    assert "has no variable 'kk'" in msg


# --------------------------------------------------------------------------- processes


def test_repeated_runs_in_one_process_give_identical_results(toy_fmu_dir):
    s = toy_system(toy_fmu_dir, stop=0.5)
    first = run(s).data
    for _ in range(10):
        assert_array_equal(run(s).data, first)


def test_run_in_a_spawned_worker(toy_fmu_dir):
    s = toy_system(toy_fmu_dir, stop=0.5)
    local = run(s)
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        remote = pool.submit(run, s).result(timeout=120)
    assert_array_equal(remote.data, local.data)


# --------------------------------------------------------------------------- the project's FMUs


def test_paper_scenario_initializes_the_controller_with_the_real_pose(fmu_dir):
    """Integration with the four project FMUs (session fixture ``fmu_dir``).

    At t0 the controller must see the plant's initial pose and the reference's
    initial point, not the zeros its inputs start with; the derived
    Gauss-Seidel order is the scenario's documented one.
    """
    from pathlib import Path

    from cosim.engine.system import apply_overrides, load_system

    from cosim import scenarios

    path = scenarios.DIR / "paper.toml"
    s = apply_overrides(load_system(path, fmu_dir=fmu_dir), {"system.stop_time": 0.05})
    assert execution_order(s.replace(order=None)) == ["controller", "plant", "disturbance", "reference"]
    assert initialization_order(s).index("plant") < initialization_order(s).index("controller")
    r = run(s)
    row0 = r.data[0]
    p = np.array([row0[f"plant.pose.{c}"] for c in "xyz"])
    pd = np.array([row0[f"reference.ref.{c}"] for c in "xyz"])
    assert np.linalg.norm(p) > 10 and np.linalg.norm(pd) > 10
    assert row0["controller.err.e_d"] == pytest.approx(np.linalg.norm(pd - p), rel=1e-12)
    assert r.steps == 50 and r.column("controller.funnel.violations")[-1] == 0


@pytest.mark.parametrize("writer", ["pyarrow", "python"])
def test_csv_writer_gives_fmpys_bytes_on_hostile_columns(toy_fmu_dir, tmp_path, monkeypatch, writer):
    """Both paths of the CSV writer (pyarrow's formatting where it equals Python's, and Python's
    own) give fmpy.util.write_csv's bytes on columns built to catch them out: values of every
    magnitude and random bit patterns, runs of held values (formatted once per run), 0.0 and -0.0
    alternating and in runs, NaN and infinity runs, integers at their extremes and Booleans."""
    import dataclasses

    from fmpy.util import write_csv

    from cosim.engine.master import recording

    if writer == "python":
        monkeypatch.setattr(recording, "_arrow_column", lambda col: None)
    r = run(toy_system(toy_fmu_dir, interval=0.1))
    n = 3001
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2 ** 63, n, dtype=np.uint64).view(np.float64)
    wide = rng.uniform(-1.0, 1.0, n) * 10.0 ** rng.integers(-320, 300, n)
    near = np.concatenate([np.array([1e-4, 1e9, -1e-4, -1e9, 1e-4 * (1 - 2 ** -52), 1e9 * (1 - 2 ** -53), 0.5, 2.5]),
                           rng.uniform(1e-5, 1e10, n - 8)])
    held = np.repeat(rng.uniform(-5, 5, n // 100 + 1), 100)[:n]
    zeros = np.where(np.arange(n) % 2 == 0, 0.0, -0.0)
    zero_runs = np.repeat(np.array([0.0, -0.0] * (n // 50 + 1)), 25)[:n]
    special = np.repeat(np.array([math.nan, math.inf, -math.inf, 1.0, -0.0] * (n // 150 + 1)), 30)[:n]
    data = np.zeros(n, dtype=[("time", np.float64), ("a.bits", np.float64), ("a.wide", np.float64),
                              ("a.near", np.float64), ("a.held", np.float64), ("a.zeros", np.float64),
                              ("a.zero_runs", np.float64), ("a.special", np.float64), ("a.i64", np.int64),
                              ("a.i32", np.int32), ("a.b", np.bool_)])
    data["time"] = np.arange(n) * 1e-3
    for name, col in (("a.bits", bits), ("a.wide", wide), ("a.near", near), ("a.held", held), ("a.zeros", zeros),
                      ("a.zero_runs", zero_runs), ("a.special", special)):
        data[name] = col
    data["a.i64"] = np.where(np.arange(n) % 3 == 0, np.iinfo(np.int64).max, np.iinfo(np.int64).min + np.arange(n))
    data["a.i32"] = np.repeat(np.array([np.iinfo(np.int32).min, 0, np.iinfo(np.int32).max] * (n // 30 + 1)), 10)[:n]
    data["a.b"] = (np.arange(n) // 7) % 2 == 0
    mine = dataclasses.replace(r, data=data).write_csv(tmp_path / "mine.csv").read_bytes()
    write_csv(str(tmp_path / "fmpy.csv"), data.astype([(c, np.int8 if data.dtype[c] == np.bool_ else data.dtype[c])
                                                       for c in data.dtype.names]))
    theirs = (tmp_path / "fmpy.csv").read_bytes()
    if mine != theirs:  # name the first differing line
        a, b = mine.decode().splitlines(), theirs.decode().splitlines()
        k = next(i for i, (x, y) in enumerate(zip(a, b)) if x != y)
        pytest.fail(f"line {k}: {a[k]!r} != fmpy's {b[k]!r}")
    back = read_csv(tmp_path / "mine.csv")
    for name in ("a.bits", "a.wide", "a.near", "a.zeros"):
        assert_array_equal(back[name], data[name], err_msg=name)
