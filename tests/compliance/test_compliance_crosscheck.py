"""FMI cross-check style references, each FMU (tests/reference/<Model>/).

The files are written only by ``scripts/make_reference_csvs.py``.  Here:

- their form: ``<Model>_ref.opt`` readable by fmpy (StartTime, StopTime,
  StepSize, RelTol), ``<Model>_in.csv`` with exactly the FMU's inputs where it
  has any, ``<Model>_ref.csv`` with exactly its outputs, each under 200 kB;
- the script reproduces the checked-in files (a tube of 1e-9 of each signal's
  scale; Integer and Boolean outputs exactly).

That each FMU, rerun as the cross-check prescribes, reproduces its reference
is ``crosscheck.reference`` of the checklist (tests/test_check.py).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from fmpy.util import read_csv, read_ref_opt_file

from fmi_harness import MODELS

REFERENCE = Path(__file__).resolve().parent.parent / "reference"
SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "make_reference_csvs.py"
RTOL = 1e-9
MAX_BYTES = 200 * 1024


def _files(name: str, root: Path = REFERENCE):
    d = root / name
    return d / f"{name}_ref.opt", d / f"{name}_in.csv", d / f"{name}_ref.csv"


def _header(path: Path) -> list[str]:
    return [h.strip('"') for h in path.read_text().splitlines()[0].split(",")]


def test_reference_files_have_the_cross_check_form(model):
    opt, inp, ref = _files(model.name)
    for f in (opt, ref) + ((inp,) if model.inputs else ()):
        assert f.exists(), f"{f} is missing; run scripts/make_reference_csvs.py"
        assert f.stat().st_size < MAX_BYTES, f"{f} is {f.stat().st_size} bytes"
    assert inp.exists() == bool(model.inputs)
    o = read_ref_opt_file(str(opt))
    assert (o["StartTime"], o["StopTime"], o["StepSize"]) == (0.0, 10.0, 0.05) and o["RelTol"] > 0
    assert _header(ref) == ["time"] + model.outputs
    if model.inputs:
        assert _header(inp) == ["time"] + model.inputs
    r = read_csv(str(ref))
    assert len(r) == 201 and r["time"][0] == 0.0 and r["time"][-1] == 10.0
    assert np.all(np.diff(r["time"]) > 0)


def _tube_problems(res, ref) -> list[str]:
    """Columns of ``res`` off ``ref`` by more than RTOL of the signal's scale (exact for Integer/Boolean)."""
    out = []
    assert len(res) == len(ref) and np.abs(res["time"] - ref["time"]).max() < 1e-12
    for n in ref.dtype.names[1:]:
        y, y_ref = np.asarray(res[n], dtype=float), np.asarray(ref[n], dtype=float)
        exact = res.dtype[n].kind in "biu"
        tol = 0.0 if exact else RTOL * (1.0 + np.abs(y_ref).max())
        err = np.abs(y - y_ref).max()
        if not err <= tol:
            out.append(f"{n}: max deviation {err:.3g} > {tol:.3g}")
    return out


def test_the_script_reproduces_the_checked_in_references(fmu_dir, tmp_path):
    p = subprocess.run([sys.executable, str(SCRIPT), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    for name in MODELS:
        new, old = _files(name, tmp_path), _files(name, REFERENCE)
        assert new[0].read_text() == old[0].read_text()
        for k in (1, 2):
            assert new[k].exists() == old[k].exists()
            if old[k].exists():
                assert _header(new[k]) == _header(old[k])
                assert _tube_problems(read_csv(str(new[k])), read_csv(str(old[k]))) == [], new[k]
