"""FMU state, beyond the checklist: the template's fast paths survive a
restored state.

The round trips themselves (get/set and serialize, bit for bit, into the same
and into another instance) are checks of the checklist (``state.get_set``,
``state.serialize``), run on every FMU by ``tests/test_check.py`` with
parameters that make the hidden state matter (OceanDisturbance's Gauss-Markov
drift, a PpcController funnel exit after the save point).
"""

from __future__ import annotations


def test_a_restored_state_keeps_the_step_mode_fast_paths():
    """After serialize/deserialize the phase must be the template's constant
    again (its fast paths test ``phase is STEP``), not an equal string; else
    every later doStep/getReal/setReal silently takes the slow path (measured
    28% slower per doStep).  Checked on the template itself, no build."""
    from auvppc_fmi import AuvFmuBase, V

    class Probe(AuvFmuBase):
        VARIABLES = (V("u", "Real", "input", "1", "input u", 0.0), V("y", "Real", "output", "1", "output y"))

        def _step_model(self, t, h):
            return (self._v[0] * h,)

    s = Probe(instance_name="probe")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    blob = Probe._fmu_state_to_bytes(s._get_fmu_state())
    s._set_fmu_state(Probe._fmu_state_from_bytes(blob))

    def slow(*args):
        raise AssertionError("slow path taken")

    s._do_step_checked = s._check_get = s._check_set = slow
    s.set_real([0], [2.0])
    assert s.do_step(0.0, 0.5) is True, s.log_queue
    assert s.get_real([1]) == [1.0]
