"""fmpy's ``simulate_fmu`` ends on the stop time with a short last step, each FMU
(canHandleVariableCommunicationStepSize = true).

Variable communication steps against fixed ones, and the stop time hit
exactly with a step past it refused, are checks of the checklist
(``steps.variable``, ``run.stop_time``; tests/test_check.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmi_harness import SCENARIOS, helix


@pytest.mark.parametrize("interval", [0.03, 0.07])
def test_simulate_fmu_shortens_the_last_step_onto_the_stop_time(model, interval):
    """fmpy, seeing canHandleVariableCommunicationStepSize, ends with a short step."""
    sc = SCENARIOS[model.name]
    kw = {}
    if sc.inputs:
        t = np.linspace(0.0, 1.0, 101)
        cols = [sc.inputs(x) for x in t]
        dtype = [("time", np.float64)] + [(n, np.float64) for n in cols[0]]
        sig = np.array([(x, *c.values()) for x, c in zip(t, cols)], dtype=dtype)
        kw["input"] = sig
    res = simulate_fmu(str(model.unzip_dir), stop_time=1.0, output_interval=interval, start_values=dict(sc.params),
                       output=model.outputs[:3], **kw)
    assert res["time"][-1] == 1.0
    assert 0 < res["time"][-1] - res["time"][-2] < interval
    assert len(res) == math.ceil(1.0 / interval - 1e-9) + 1
    if model.name == "ReferenceTrajectory":
        assert np.abs(np.array(list(res[-1])[1:]) - np.array(helix(1.0))).max() < 1e-12
