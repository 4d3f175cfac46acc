"""Packaging without a checkout: ``pip install .`` (a wheel, not editable) into a
fresh virtual environment, then ``python -m cosim run paper`` from another
directory builds the FMUs from the installed package data and runs.

The fresh environment gets the project from the wheel only; its dependencies
(fmpy, pythonfmu, numpy, scipy, matplotlib) come from the test environment's
site-packages through a ``.pth`` line, so the test needs no network and the
project itself cannot leak in (an editable install lives behind a finder that
a ``.pth`` path line does not activate; the test checks where ``cosim`` is
imported from).
"""

import json
import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    work = tmp_path_factory.mktemp("wheel")
    dist = work / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                    "-w", str(dist), str(ROOT)], check=True, cwd=work)
    wheels = list(dist.glob("auv_ppc_cosim-*.whl"))
    assert len(wheels) == 1, wheels
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
                    str(wheels[0])], check=True, cwd=work)
    return py, work


def _env(work: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COSIM_FMU_DIR", "AUV_COSIM_HOME")}
    env["HOME"] = str(work / "home")      # the default data directory lives under it
    env.pop("XDG_DATA_HOME", None)
    env["MPLBACKEND"] = "Agg"
    return env


def test_the_wheel_holds_the_fmu_sources_and_imports_from_site_packages(installed):
    py, work = installed
    out = subprocess.run([str(py), "-c", "import cosim, auvppc_models, auvppc, auvppc_fmi, cosim.build.paths as p; "
                          "print(cosim.__file__); print(auvppc_models.__file__); print(p.checkout_root())"],
                         check=True, capture_output=True, text=True, cwd=work, env=_env(work)).stdout.split()
    assert all("site-packages" in x for x in out[:2]) and out[2] == "None"
    pkg = Path(out[1]).parent
    for model in ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant",
                  "WrenchAllocator", "LosPidController"):
        assert (pkg / f"{model}.py").is_file(), model


def test_cosim_run_from_another_directory_builds_and_runs(installed):
    py, work = installed
    cwd = work / "elsewhere"
    cwd.mkdir()
    r = subprocess.run([str(py), "-m", "cosim", "run", "paper", "--stop-time", "0.5"], capture_output=True,
                       text=True, cwd=cwd, env=_env(work), timeout=600)
    assert r.returncode == 0, r.stderr
    home = work / "home" / ".local" / "share" / "auv-ppc-cosim"
    assert (home / "fmus" / "PpcController.fmu").is_file()
    summary = json.loads((home / "runs" / "paper" / "summary.json").read_text())
    assert summary["completed"] and summary["macro_steps"] == 500
    # the option and the environment variable move everything elsewhere
    r = subprocess.run([str(py), "-m", "cosim", "--home", str(work / "h2"), "run", "paper", "--stop-time", "0.1"],
                       capture_output=True, text=True, cwd=cwd, env=_env(work), timeout=600)
    assert r.returncode == 0, r.stderr
    assert (work / "h2" / "runs" / "paper" / "results.csv").is_file()
    assert (work / "h2" / "fmus" / "AuvPlant.fmu").is_file()
