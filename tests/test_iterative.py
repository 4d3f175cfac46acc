"""``algorithm = "gauss-seidel-iterative"`` (:mod:`cosim.engine.master.iterate`) on an algebraic
loop of two C Gains (FMI 2.0 and 3.0, ``tests/cfmus``).

Oracle: the analytic fixed point.  ``y1 = k1*u1 + c``, ``y2 = k2*u2``, ``u1 = y2``, ``u2 = y1``
give ``y1 = c / (1 - k1*k2)`` and ``y2 = k2*y1``; with ``k1 = k2 = 0.5`` and ``c = 1``:
``y1 = 4/3``, ``y2 = 2/3``.  Plain Gauss-Seidel cuts the loop and reaches it only geometrically,
one factor ``k1*k2`` per step, which shows that the test can fail.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.engine.errors import CosimError, SystemDescriptionError
from cosim.engine.master import run
from cosim.engine.system import dump_system, load_system


def _loop(path: Path, fmus: dict, k1: float = 0.5, k2: float = 0.5, extra: str = "") -> Path:
    path.write_text(f'''connections = ["g1.y -> g2.u", "g2.y -> g1.u"]
[system]
step = 0.1
stop_time = 0.5
algorithm = "gauss-seidel-iterative"
tolerance = 1e-12
max_iterations = 60
{extra}
[components.g1]
fmu = "{fmus['Gain2']}"
[components.g1.parameters]
k = {k1!r}
offset = 1.0
[components.g2]
fmu = "{fmus['Gain3']}"
[components.g2.parameters]
k = {k2!r}
''')
    return path


@pytest.mark.parametrize("executor", ["generated", "plain"])
def test_a_loop_of_two_gains_converges_to_its_analytic_value(cfmu_fmus, tmp_path, executor):
    s = load_system(_loop(tmp_path / "loop.toml", cfmu_fmus))
    r = run(s, executor=executor)
    np.testing.assert_allclose(r.data["g1.y"], 4 / 3, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.data["g2.y"], 2 / 3, rtol=0, atol=1e-10)
    loop = r.iterations["loop0"]
    assert loop["members"] == ["g1", "g2"] and loop["macro_steps"] == 5 and loop["iterations"] >= 5
    cut = run(s.replace(algorithm="gauss-seidel")).data
    assert abs(cut["g1.y"][1] - 4 / 3) > 1e-3  # the cut loop is a step behind


def test_the_executors_agree_to_the_bit(cfmu_fmus, tmp_path):
    s = load_system(_loop(tmp_path / "loop.toml", cfmu_fmus, 0.5, -0.4))
    a, b = run(s, executor="generated").data, run(s, executor="plain").data
    assert a.tobytes() == b.tobytes()
    np.testing.assert_allclose(a["g1.y"], 1 / (1 + 0.2), rtol=0, atol=1e-10)


def test_non_convergence_is_a_clear_failure(cfmu_fmus, tmp_path):
    s = load_system(_loop(tmp_path / "loop.toml", cfmu_fmus, 2.0, 2.0))  # |k1*k2| > 1: the iteration diverges
    with pytest.raises(CosimError) as info:
        run(s)
    msg = str(info.value)
    assert "the algebraic loop g1 -> g2 did not converge" in msg and "in 60 iterations" in msg
    assert "raise system.max_iterations or system.tolerance" in msg


def test_tolerance_and_iteration_limit_are_data(cfmu_fmus, tmp_path):
    p = _loop(tmp_path / "loop.toml", cfmu_fmus)
    s = load_system(p)
    assert (s.tolerance, s.max_iterations) == (1e-12, 60)
    again = tmp_path / "again.toml"
    again.write_text(dump_system(s))
    assert load_system(again) == s
    bad = p.read_text().replace("tolerance = 1e-12", "tolerance = -1.0").replace("max_iterations = 60",
                                                                                 "max_iterations = 0")
    p.write_text(bad)
    with pytest.raises(SystemDescriptionError) as info:
        load_system(p)
    assert "system.tolerance = -1.0 must be a number > 0" in str(info.value)
    assert "system.max_iterations = 0 must be an integer >= 1" in str(info.value)


def test_a_loop_member_that_cannot_roll_back_is_refused(toy_fmu_dir, tmp_path):
    p = tmp_path / "toys.toml"
    p.write_text(f'''connections = ["a.y -> b.u", "b.y -> a.u"]
[system]
step = 0.1
stop_time = 0.5
algorithm = "gauss-seidel-iterative"
[components.a]
fmu = "{toy_fmu_dir / 'ToyGain.fmu'}"
[components.b]
fmu = "{toy_fmu_dir / 'ToyGain.fmu'}"
''')
    with pytest.raises(SystemDescriptionError, match="does not declare canGetAndSetFMUstate"):
        run(load_system(p))
