"""Systems of FMUs the project did not generate: the C corpus of ``tests/cfmus`` (FMI 2.0 and 3.0,
written from the standard's text), run from TOML, SSP and OSP files through ``cosim run``.

Oracles: the models' own equations (``tests/cfmus/README.md``): a Gain is ``y = k*u + offset``,
an Integrator integrates exactly (``x = x0 + u*t`` for a constant ``u``), Types doubles each
number in its own width and negates its Boolean; the TOML run, bit for bit, for the SSP and OSP
files exported from it; SelfStop ends the simulation at 0.55 s.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim import cli
from cosim.engine.errors import SystemDescriptionError
from cosim.engine.export import write_osp, write_ssp
from cosim.engine.master import run
from cosim.engine.system import load_system


def _toml(path: Path, fmus: dict, body: str) -> Path:
    text = body
    for ident, p in fmus.items():
        text = text.replace(f"@{ident}@", str(p))
    path.write_text(text)
    return path


CHAIN = '''connections = ["g2.y -> g3.u", "g3.y -> i3.u", "i3.x -> i2.u"]
[system]
step = 0.1
stop_time = 1.0
[components.g2]
fmu = "@Gain2@"
[components.g2.parameters]
k = 2.0
[components.g3]
fmu = "@Gain3@"
[components.g3.parameters]
offset = 1.0
[components.i3]
fmu = "@Integrator3@"
[components.i2]
fmu = "@Integrator2@"
'''


def _run_cli(path: Path, out: Path, capsys) -> tuple[dict, str]:
    assert cli.main(["run", str(path), "--out", str(out)]) == 0
    return json.loads((out / "summary.json").read_text()), capsys.readouterr().out


def test_c_fmus_of_both_versions_run_from_toml_ssp_and_osp(cfmu_fmus, tmp_path, capsys):
    toml = _toml(tmp_path / "chain.toml", cfmu_fmus, CHAIN)
    system = load_system(toml)
    ssp = write_ssp(system, tmp_path / "ssp")
    osp = write_osp(system, tmp_path / "osp")[0]
    results = {}
    for label, path in (("toml", toml), ("ssp", ssp), ("osp", osp)):
        out = tmp_path / f"run-{label}"
        summary, text = _run_cli(path, out, capsys)
        assert f"written: {out}/results.csv, system.toml, summary.json, outputs.png" in text
        assert "funnel" not in summary and summary["completed"] is True and summary["macro_steps"] == 10
        comps = summary["components"]
        assert {n: c["fmi_version"] for n, c in comps.items()} == {"g2": "2.0", "g3": "3.0", "i3": "3.0",
                                                                   "i2": "2.0"}
        assert all(c["status"] == "ok" for c in comps.values())
        assert summary["variables"]["g3.y"] == {"min": 2.0, "max": 2.0, "final": 2.0, "non_finite": 0}
        assert (out / "outputs.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        results[label] = run(load_system(path)).data
    d = results["toml"]
    assert results["ssp"].tobytes() == d.tobytes() and results["osp"].tobytes() == d.tobytes()
    # g2: 2*1; g3: 0.5*2 + 1; i3 integrates the constant 2 exactly
    assert np.all(d["g2.y"] == 2.0) and np.all(d["g3.y"] == 2.0)
    np.testing.assert_allclose(d["i3.x"], 2.0 * d["time"], rtol=0, atol=1e-12)


TYPES = '''connections = ["a.f64_out -> b.f64_in", "a.f32_out -> b.f32_in", "a.i8_out -> b.i8_in",
  "a.u8_out -> b.u8_in", "a.i16_out -> b.i16_in", "a.u16_out -> b.u16_in", "a.i32_out -> b.i32_in",
  "a.u32_out -> b.u32_in", "a.i64_out -> b.i64_in", "a.u64_out -> b.u64_in", "a.b_out -> b.b_in",
  "a.y -> b.u"]
[system]
step = 0.1
stop_time = 0.3
[components.a]
fmu = "@Types3@"
[components.b]
fmu = "@Types3@"
'''


def test_every_fmi3_type_and_arrays_connect_and_record(cfmu_fmus, tmp_path):
    d = run(load_system(_toml(tmp_path / "types.toml", cfmu_fmus, TYPES))).data
    # start values from the model description; each doubled in its width twice (a, then b)
    want = {"f64": (1.5, np.float64), "f32": (0.25, np.float32), "i8": (-3, np.int8), "u8": (200, np.uint8),
            "i16": (-300, np.int16), "u16": (40000, np.uint16), "i32": (-70000, np.int32),
            "u32": (3000000000, np.uint32), "i64": (-1099511627776, np.int64),
            "u64": (9223372036854775809, np.uint64)}
    for t, (start, dt) in want.items():
        assert d.dtype[f"b.{t}_out"] == dt, t
        twice = (np.array(start, dtype=dt) * dt(2)) * dt(2) if dt in (np.float64, np.float32) else \
            np.array((start * 4) % 2 ** (8 * np.dtype(dt).itemsize), dtype=np.uint64).astype(dt)
        assert np.all(d[f"b.{t}_out"] == twice), t
    assert d.dtype["b.b_out"] == np.bool_ and np.all(~d["a.b_out"] == d["b.b_out"])
    for i in range(3):  # y = k*u with k = 3, u = (1, 1, 1): a.y = 3, b.y = 9
        assert np.all(d[f"a.y[{i}]"] == 3.0) and np.all(d[f"b.y[{i}]"] == 9.0)


def test_connections_are_checked_by_type_and_shape(cfmu_fmus, tmp_path):
    bad = TYPES.replace('"a.f64_out -> b.f64_in"', '"a.f32_out -> b.f64_in"').replace(
        '"a.y -> b.u"', '"a.f64_out -> b.u"')
    with pytest.raises(SystemDescriptionError) as info:
        run(load_system(_toml(tmp_path / "bad.toml", cfmu_fmus, bad)))
    msg = str(info.value)
    assert "type mismatch: 'a.f32_out' is Float32, 'b.f64_in' is Float64" in msg
    assert "shape mismatch: 'a.f64_out' has 1 values, 'b.u' has 3" in msg


def test_ssp_export_says_which_variables_it_cannot_type(cfmu_fmus, tmp_path):
    system = load_system(_toml(tmp_path / "types.toml", cfmu_fmus, TYPES))
    with pytest.raises(SystemDescriptionError) as info:
        write_ssp(system, tmp_path / "ssp")
    msg = str(info.value)
    assert "a.u8_out is UInt8, which SSP 1.0 connectors cannot type" in msg
    assert "a.y is an array of Float64" in msg
    assert "f64_out" not in msg and "i32_out" not in msg and "b_out" not in msg  # these SSP 1.0 can type


@pytest.mark.parametrize("model", ["SelfStop2", "SelfStop3"])
def test_an_fmu_that_ends_the_simulation_ends_the_run_in_order(cfmu_fmus, tmp_path, model, capsys):
    toml = _toml(tmp_path / "stop.toml", cfmu_fmus, f'''connections = []
[system]
step = 0.1
stop_time = 1.0
[components.stop]
fmu = "@{model}@"
''')
    r = run(load_system(toml))
    assert r.ended == {"component": "stop", "time": pytest.approx(0.55)}
    assert r.steps == 5 and r.time_reached == pytest.approx(0.5) and len(r.data) == 6
    np.testing.assert_allclose(r.data["stop.elapsed"], r.data["time"], atol=1e-12)
    summary, text = _run_cli(toml, tmp_path / "out", capsys)
    assert summary["completed"] is True and summary["ended"]["component"] == "stop"
    assert summary["components"]["stop"]["status"] == "ended the simulation"
    assert "stop ended the simulation at t = 0.55 s" in text
