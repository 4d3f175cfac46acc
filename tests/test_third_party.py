"""Third-party engines run the exported system and get our master's answer.

Oracle: our own master (:func:`cosim.master.run`) configured the same way as
the engine: Jacobi for libcosim's fixed-step algorithm, Gauss-Seidel in the
paper's order for the container's sequential mode, the same step, the same
initialization.

- **libcosim** (libcosimpy), on the exported ``.ssp`` and
  ``OspSystemStructure.xml`` (connected by variable groups, and bitwise equal
  to the same file connected scalar by scalar): 20 s of the paper scenario agree with our
  Jacobi master to 1e-9 relative (max |difference| / max |value| per column;
  measured here about 1e-11).  The residual comes from libcosim's time:
  integer nanoseconds, so it passes ``t_k = k*1e6 ns / 1e9`` and
  ``h = t_{k+1} - t_k`` where we pass ``t0 + k*h`` and ``h``; both differ
  from ours by a few ulps (up to 3.6e-15 s over 20 s).  The full 200 s keep the
  funnel.  libcosim needs no help to initialize the controller: it iterates
  set/get in initialization mode, where our FMUs already give their outputs
  from their parameters, so the controller leaves initialization with the
  plant's real pose.
- **fmu-manipulation-toolbox container**, simulated with ``fmpy.simulate_fmu``
  in a separate process (pythonfmu keeps one set of imported slave modules per
  process, and a fatal FMU must not take pytest down).  The container does a
  set-inputs/get-outputs pass over every embedded FMU right after
  initialization, without ``fmi2DoStep``; the shipped controller refuses such
  a read (fatal, by the template's status policy), so with the shipped FMUs
  the container cannot start: that test xfails with the controller's
  message, and passes as soon as the policy changes.  With FMUs rebuilt from
  a copy of ``fmu_sources`` whose template returns the held outputs instead
  (the only change), the container reproduces our Gauss-Seidel and Jacobi
  masters exactly and keeps the funnel for 200 s.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.export import run_libcosim, write_container, write_osp, write_ssp
from cosim.engine.master import run
from cosim.engine.system import load_system

pytest.importorskip("libcosimpy")
pytest.importorskip("fmu_manipulation_toolbox")

PAPER = Path(__file__).resolve().parent.parent / "cosim" / "scenarios" / "paper.toml"
POSE = ["x", "y", "z", "R11", "R12", "R13", "R21", "R22", "R23", "R31", "R32", "R33", "roll", "pitch", "yaw"]
COLUMNS = [f"plant.pose.{c}" for c in POSE] + [f"controller.tau.{c}" for c in "XMN"]
FUNNEL = [f"controller.xi_peak.{c}" for c in "dotuqr"] + ["controller.funnel.violations"]
RTOL = 1e-9
#: A scenario whose parameters differ from the FMUs' start values (the paper's
#: corrected values are also the FMUs' defaults, so the paper alone cannot show
#: that an engine applies them).
PERTURBED = {"controller.rho_o_0": 0.85, "controller.rho_r_0": 3.25, "controller.k_d": 4.5,
             "disturbance.seed": 7, "disturbance.amp_max": 0.8, "plant.x0": -64.5, "plant.m_u": 210.0,
             "reference.radius": 49.5}


def _system(fmu_dir, stop: float, algorithm: str, overrides=None):
    return load_system(PAPER, {"system.stop_time": stop, "system.algorithm": algorithm, **(overrides or {})},
                       fmu_dir=fmu_dir)


def _ours(system, columns=COLUMNS):
    return run(system.replace(record=list(columns), output_interval=0.01)).data


def relative_differences(a, b, columns) -> dict[str, float]:
    """max |a - b| / max |b| per column (b the oracle)."""
    out = {}
    for c in columns:
        x, y = np.asarray(a[c], float), np.asarray(b[c], float)
        out[c] = float(np.max(np.abs(x - y)) / max(np.max(np.abs(y)), 1e-300))
    return out


def _report(label: str, rel: dict[str, float]) -> None:
    worst = max(rel, key=rel.get)
    print(f"\n{label}: max relative difference {rel[worst]:.2e} ({worst}); "
          f"pose.* {max(v for k, v in rel.items() if '.pose.' in k):.2e}, "
          f"tau.* {max(v for k, v in rel.items() if '.tau.' in k):.2e}")


# --------------------------------------------------------------------------- libcosim


@pytest.fixture(scope="module")
def jacobi20(fmu_dir):
    """Our Jacobi master, 20 s of the paper scenario, every 10 ms."""
    return _ours(_system(fmu_dir, 20.0, "jacobi"))


@pytest.fixture(scope="module")
def exports(fmu_dir, tmp_path_factory):
    s = load_system(PAPER, fmu_dir=fmu_dir)
    d = tmp_path_factory.mktemp("exports")
    return {"ssp": write_ssp(s, d / "ssp"), "osp": write_osp(s, d / "osp")[0],
            "osp-scalar": write_osp(s, d / "osp-scalar", groups=False)[0]}


def test_libcosim_ssp_matches_our_jacobi_master_for_20_s(exports, jacobi20):
    lc = run_libcosim(exports["ssp"], 20.0, COLUMNS, 0.01)
    ours = jacobi20[1:]                        # libcosim has no row at t0 (it initializes on its first step)
    assert len(lc) == len(ours) == 2000
    assert np.max(np.abs(lc["time"] - ours["time"])) < 1e-12
    rel = relative_differences(lc, ours, COLUMNS)
    _report("libcosim (SSP) vs our Jacobi master, 20 s", rel)
    assert max(rel.values()) <= RTOL, rel


#: Every input the group connections drive, and the output that drives it.
WIRING = {**{f"controller.pose.{c}": f"plant.pose.{c}" for c in POSE[:12]},
          **{f"controller.nu.{c}": f"plant.nu.{c}" for c in "uqr"},
          **{f"controller.ref.{c}": f"reference.ref.{c}" for c in "xyz"},
          **{f"plant.tau.{c}": f"controller.tau.{c}" for c in "XMN"},
          **{f"plant.wave.{c}": f"disturbance.wave.{c}" for c in "XYZKMN"},
          **{f"plant.current.{c}": f"disturbance.current.{c}" for c in "xyz"}}
INPUTS = list(WIRING)


def test_libcosim_wires_every_member_of_every_group_connection(exports):
    """Each input driven by a group connection holds its own source output's value of the
    previous step (libcosim's Jacobi exchange), member by member: nothing crossed, nothing left out."""
    lc = run_libcosim(exports["osp"], 0.05, sorted(set(WIRING) | set(WIRING.values())))
    assert len(lc) == 50
    for dst, src in WIRING.items():
        assert np.array_equal(lc[dst][1:], lc[src][:-1]), (dst, src)
    assert np.max(np.abs(lc["plant.wave.K"])) > 0.0 and np.all(lc["plant.current.y"] == -2.5)


def test_libcosim_group_connected_osp_equals_the_scalar_one_and_our_jacobi_master_for_20_s(exports, jacobi20):
    """The OSP export connected by variable groups (tests/test_export.py shows it has no scalar
    connection left) runs in libcosim bitwise like the same system connected scalar by scalar,
    and within 1e-9 of our Jacobi master, over the paper scenario's first 20 s."""
    text = exports["osp"].read_text()
    assert text.count("<VariableGroupConnection>") == 6 and "<VariableConnection>" not in text
    groups = run_libcosim(exports["osp"], 20.0, COLUMNS + INPUTS, 0.01)
    scalars = run_libcosim(exports["osp-scalar"], 20.0, COLUMNS + INPUTS, 0.01)
    assert len(groups) == len(scalars) == 2000
    for c in ("time", *COLUMNS, *INPUTS):
        assert np.array_equal(groups[c], scalars[c]), c
    ours = jacobi20[1:]
    rel = relative_differences(groups, ours, COLUMNS)
    _report("libcosim (OSP, group connections) vs our Jacobi master, 20 s", rel)
    assert max(rel.values()) <= RTOL, rel


@pytest.mark.parametrize("fmt", ["ssp", "osp"])
def test_libcosim_applies_every_scenario_parameter(fmu_dir, tmp_path, fmt):
    s = _system(fmu_dir, 1.0, "jacobi", PERTURBED)
    path = write_ssp(s, tmp_path) if fmt == "ssp" else write_osp(s, tmp_path)[0]
    params = [f"{c.name}.{p}" for c in s.components for p in c.parameters]
    lc = run_libcosim(path, 1.0, params + COLUMNS, 0.01)
    for c in s.components:
        for p, value in c.parameters.items():
            got = lc[f"{c.name}.{p}"][-1]
            assert got == value, f"{c.name}.{p}: libcosim has {got!r}, the scenario {value!r}"
    rel = relative_differences(lc, _ours(s)[1:], COLUMNS)
    assert max(rel.values()) <= RTOL, rel


@pytest.mark.slow
def test_libcosim_keeps_the_funnel_for_200_s(exports):
    end = run_libcosim(exports["ssp"], 200.0, FUNNEL + ["controller.funnel.ok"], 200.0)
    assert len(end) == 1 and end["time"][0] == 200.0
    peaks = {c: float(end[c][0]) for c in FUNNEL[:-1]}
    print(f"\nlibcosim, 200 s: peak |xi| {peaks}, violations {int(end['controller.funnel.violations'][0])}")
    assert all(p < 1.0 for p in peaks.values()), peaks
    assert end["controller.funnel.violations"][0] == 0 and end["controller.funnel.ok"][0]


# --------------------------------------------------------------------------- container


class ContainerRunError(RuntimeError):
    pass


def simulate_container(fmu: Path, stop: float, outputs, work: Path, interval: float = 0.01,
                       debug: bool = False):
    """``fmpy.simulate_fmu`` on the container in a fresh Python process (``debug``:
    with the FMUs' log messages, which the container forwards only with logging on)."""
    out = work / f"{fmu.stem}-{stop:g}.npy"
    code = textwrap.dedent(f"""
        import numpy as np, fmpy
        r = fmpy.simulate_fmu({str(fmu)!r}, stop_time={stop!r}, output_interval={interval!r},
                              output={list(outputs)!r}, debug_logging={debug!r})
        np.save({str(out)!r}, r)
    """)
    cp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    if cp.returncode:
        raise ContainerRunError(f"exit status {cp.returncode}\n{cp.stdout[-4000:]}\n{cp.stderr[-4000:]}")
    return np.load(out)


@pytest.fixture(scope="module")
def gs20(fmu_dir):
    """Our Gauss-Seidel master (the paper's order), 20 s, every 10 ms."""
    return _ours(_system(fmu_dir, 20.0, "gauss-seidel"), COLUMNS + FUNNEL)


@pytest.mark.slow
def test_container_reproduces_our_gauss_seidel_master_and_keeps_the_funnel(fmu_dir, tmp_path, gs20):
    # One 200-s run: the first 20 s against our master, the end for the funnel.
    fmu = write_container(_system(fmu_dir, 200.0, "gauss-seidel"), tmp_path)
    c = simulate_container(fmu, 200.0, COLUMNS + FUNNEL, tmp_path)
    assert len(c) == 20001 and c["time"][-1] == pytest.approx(200.0, abs=1e-9)
    head = c[:len(gs20)]
    assert np.max(np.abs(head["time"] - gs20["time"])) < 1e-12
    rel = relative_differences(head, gs20, COLUMNS)
    _report("container (sequential) vs our Gauss-Seidel master, 20 s", rel)
    assert max(rel.values()) <= 1e-12, rel
    peaks = {k: float(c[k][-1]) for k in FUNNEL[:-1]}
    print(f"container, 200 s: peak |xi| {peaks}, violations {int(c['controller.funnel.violations'][-1])}")
    assert all(p < 1.0 for p in peaks.values()), peaks
    assert c["controller.funnel.violations"][-1] == 0


def test_container_parallel_mode_reproduces_our_jacobi_master(fmu_dir, tmp_path, jacobi20):
    fmu = write_container(_system(fmu_dir, 2.0, "jacobi"), tmp_path)
    c = simulate_container(fmu, 2.0, COLUMNS, tmp_path)
    rel = relative_differences(c, jacobi20[:201], COLUMNS)
    _report("container (parallel) vs our Jacobi master, 2 s", rel)
    assert max(rel.values()) <= 1e-12, rel


def test_container_applies_every_scenario_parameter(fmu_dir, tmp_path):
    s = _system(fmu_dir, 0.5, "gauss-seidel", PERTURBED)
    fmu = write_container(s, tmp_path)
    c = simulate_container(fmu, 0.5, COLUMNS + ["controller.rho.o", "controller.rho.r", "controller.rho.d"],
                           tmp_path)
    assert c["controller.rho.o"][0] == 0.85 and c["controller.rho.r"][0] == 3.25
    assert c["plant.pose.x"][0] == -64.5
    ours = _ours(_system(fmu_dir, 0.5, "gauss-seidel", PERTURBED))
    rel = relative_differences(c, ours, COLUMNS)
    assert max(rel.values()) <= 1e-12, rel
    # and the perturbed run is not the paper's: the parameters made a difference
    paper = _ours(_system(fmu_dir, 0.5, "gauss-seidel"))
    assert max(relative_differences(c, paper, COLUMNS).values()) > 1e-6
