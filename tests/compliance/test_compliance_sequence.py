"""The FMI 2.0 calling sequence, beyond the checklist:

- no memory growth per step (each FMU, a child process);
- the template's exact messages and statuses for calls out of order, on one
  FMU (the template, ``fmu_sources/auvppc_fmi``, is shared by all seven).
  Every case runs in its own child process: a crash is a failed test, not a
  dead pytest.  Per the template's status policy, a wrong ``doStep`` is
  ``fmi2Discard`` with a logged error and the instance stays usable; any
  other call out of order returns ``fmi2OK`` (pythonfmu 0.7.0 can return
  nothing else there without crashing the host) with an ``fmi2Error`` message
  logged during that call, and leaves the instance in the error state: the
  next ``doStep`` is ``fmi2Discard`` with the stored message, until
  ``fmi2Reset``.

That every call out of order is refused, on every FMU, and the memory bound
over repeated lifecycles are checks of the checklist (``sequence.*``,
``memory.lifecycles``; tests/test_check.py).

Memory bound (stated; the measured values are printed with ``-s``): 10,000
steps of one instance after 2,000 warm-up steps grow the resident memory by
less than 0.5 MB, 50 bytes a step (measured 0.0 MB): stepping, getting and
setting do not leak.
"""

from __future__ import annotations

import pytest

from fmi_harness import DISCARD, MODELS, OK, run_children

STEP_BOUND_MB = 0.5
#: the FMU the template's messages are checked on: inputs, feedthrough, parameters (any would do)
TEMPLATE_MODEL = "WrenchAllocator"

_MEMORY = """
import gc
m = Model(ARGS["fmu"], ARGS["unzip"])
sc = SCENARIOS[m.name]
page = os.sysconf("SC_PAGE_SIZE")

def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * page

statuses = set()
i = Instance(m)
statuses.add(sc.start(i))
h = 0.001
u = sc.inputs
names = m.outputs
for k in range(12000):
    if k == 2000:
        gc.collect()
        r1 = rss()
    if u:
        i.set(u(k * h))
    statuses.add(i.step(k * h, h))
    i.get(names)
gc.collect()
RESULT.update(steps_mb=(rss() - r1) / 1e6, statuses=sorted(statuses), errors=len(i.errors))
i.terminate_and_free()
"""


@pytest.fixture(scope="module")
def memory(fmu_models):
    jobs = {m: (_MEMORY, {"fmu": str(fmu_models[m].fmu), "unzip": str(fmu_models[m].unzip_dir)}) for m in MODELS}
    return run_children(jobs, timeout=300)


def test_stepping_does_not_grow_memory(memory, model):
    child = memory[model.name]
    assert child.result is not None, child.describe()
    r = child.result
    print(f"\n{model.name}: RSS growth over 10,000 steps: {r['steps_mb']:.2f} MB")
    assert r["statuses"] == [OK]
    assert r["steps_mb"] < STEP_BOUND_MB
    assert r["errors"] == 0


# =========================================================================== out of order

_PRELUDE = """
m = Model(ARGS["fmu"], ARGS["unzip"])
sc = SCENARIOS[m.name]
i = Instance(m)
S = RESULT.setdefault("s", [])

def rec(status):
    S.append(status)
    return status
"""

#: case -> (child body, expected statuses, fragments the first error must contain)
CASES = {
    "doStep before initialization": (
        "rec(i.step(0.0, 0.01)); rec(sc.start(i)); rec(i.step(0.0, 0.01))",
        [DISCARD, OK, OK], ["fmi2DoStep is not allowed in instantiated",
                            "call fmi2SetupExperiment, fmi2EnterInitializationMode and fmi2ExitInitializationMode first"]),
    "doStep in initialization mode": (
        "rec(i.setup()); rec(i.call('enterInitializationMode')); rec(i.step(0.0, 0.01))\n"
        "rec(i.set({**sc.params, **(sc.inputs(0.0) if sc.inputs else {})})); rec(i.call('exitInitializationMode'))\n"
        "rec(i.step(0.0, 0.01))",
        [OK, OK, DISCARD, OK, OK, OK], ["fmi2DoStep is not allowed in initialization mode",
                                        "call fmi2ExitInitializationMode first"]),
    "doStep after terminate": (
        "rec(sc.start(i)); rec(i.step(0.0, 0.01)); rec(i.call('terminate')); rec(i.step(0.01, 0.01))\n"
        "rec(i.call('reset')); rec(sc.start(i)); rec(i.step(0.0, 0.01))",
        [OK, OK, OK, DISCARD, OK, OK, OK], ["fmi2DoStep is not allowed in terminated",
                                            "call fmi2Reset to run again"]),
    "wrong communication point (ahead)": (
        "rec(sc.start(i)); rec(i.step(0.0, 0.01)); rec(i.step(0.5, 0.01)); rec(i.step(0.01, 0.01))",
        [OK, OK, DISCARD, OK], ["currentCommunicationPoint = 0.5 is not the current time 0.01",
                                "steps must continue where the last one ended"]),
    "wrong communication point (back)": (
        "rec(sc.start(i)); rec(i.step(0.0, 0.01)); rec(i.step(0.0, 0.01)); rec(i.step(0.01, 0.01))",
        [OK, OK, DISCARD, OK], ["currentCommunicationPoint = 0.0 is not the current time 0.01"]),
    "h = 0": ("rec(sc.start(i)); rec(i.step(0.0, 0.0)); rec(i.step(0.0, 0.01))",
              [OK, DISCARD, OK], ["communicationStepSize = 0.0 must be finite and > 0"]),
    "h < 0": ("rec(sc.start(i)); rec(i.step(0.0, -0.01)); rec(i.step(0.0, 0.01))",
              [OK, DISCARD, OK], ["communicationStepSize = -0.01 must be finite and > 0"]),
    "h = inf": ("rec(sc.start(i)); rec(i.step(0.0, float('inf'))); rec(i.step(0.0, 0.01))",
                [OK, DISCARD, OK], ["communicationStepSize = inf must be finite and > 0"]),
    "step past stopTime": (
        "rec(sc.start(i, stop=0.05))\n"
        "for k in range(3): rec(i.step(0.01 * k, 0.01))\n"
        "rec(i.step(0.03, 0.03)); rec(i.step(0.03, 0.02)); rec(i.step(0.05, 0.01))",
        [OK, OK, OK, OK, DISCARD, OK, DISCARD], ["step [0.03, 0.06] goes past stopTime = 0.05 set in fmi2SetupExperiment"]),
    "enterInitializationMode twice": (
        "rec(i.setup()); rec(i.call('enterInitializationMode')); rec(i.call('enterInitializationMode'))",
        [OK, OK, OK], ["fmi2EnterInitializationMode is allowed only once, after instantiation "
                          "(now in initialization mode)"]),
    "exitInitializationMode before enter": (
        "rec(i.setup()); rec(i.call('exitInitializationMode'))",
        [OK, OK], ["fmi2ExitInitializationMode is allowed only in initialization mode (now in instantiated)"]),
    "setupExperiment after initialization": (
        "rec(sc.start(i)); rec(i.setup())",
        [OK, OK], ["fmi2SetupExperiment is allowed only after instantiation (now in step mode)",
                      "call fmi2Reset first"]),
    "terminate before initialization": (
        "rec(i.call('terminate'))",
        [OK], ["fmi2Terminate is allowed only after initialization, once (now in instantiated)"]),
    "set an output": (
        "rec(sc.start(i)); rec(i.set({m.outputs[0]: 1.0}))",
        [OK, OK], ["cannot set [", "in step mode: only inputs can be set after initialization"]),
}

CASES.update({
    "terminate twice": (
        "rec(sc.start(i)); rec(i.call('terminate')); rec(i.call('terminate'))",
        [OK, OK, OK], ["fmi2Terminate is allowed only after initialization, once (now in terminated)"]),
    "unknown value reference (get)": (
        "rec(sc.start(i)); RESULT['got'] = i.fmu.getReal([10**6, 0]); rec(OK)",
        [OK, OK], ["fmi2GetReal: value references [1000000] are not Real variables"]),
    "unknown value reference (set)": (
        "rec(sc.start(i)); rec(i.call('setReal', [10**6], [1.0]))",
        [OK, OK], ["fmi2SetReal: value references [1000000] are not Real variables"]),
})

#: cases that leave the instance in the error state (sticky until fmi2Reset)
STICKY = {"enterInitializationMode twice", "exitInitializationMode before enter",
          "setupExperiment after initialization", "terminate before initialization", "set an output",
          "terminate twice", "unknown value reference (get)", "unknown value reference (set)"}

_EPILOGUE = """
RESULT["next_step"] = i.step(123.0, 0.01)    # in the error state: Discard with the stored message
RESULT["errors"] = i.errors
RESULT["name"] = i.name
RESULT["terminate"] = i.call("terminate")    # as hosts do, also after an error
i.free()
RESULT["freed"] = True
"""


@pytest.fixture(scope="module")
def out_of_order(fmu_models):
    m = fmu_models[TEMPLATE_MODEL]
    jobs = {c: (_PRELUDE + body + "\n" + _EPILOGUE, {"fmu": str(m.fmu), "unzip": str(m.unzip_dir)})
            for c, (body, _, _) in CASES.items()}
    return run_children(jobs)


@pytest.mark.parametrize("case", list(CASES))
def test_call_out_of_order_gives_the_templates_status_and_message(out_of_order, case):
    _, statuses, fragments = CASES[case]
    child = out_of_order[case]
    assert child.result is not None, child.describe()
    r = child.result
    assert r["s"] == statuses
    assert r["terminate"] == OK and r["freed"]
    errors = r["errors"][:-1]                   # the last one is the probe doStep's
    # every failure is logged by the template as "<model> '<instance>': ..." during the call
    hits = [e for e in errors if all(f in e for f in fragments)]
    assert hits, f"no error has all of {fragments}: {r['errors']}"
    assert hits[0].startswith(f"{TEMPLATE_MODEL} '{r['name']}': ")
    probe = r["errors"][-1]
    assert r["next_step"] == DISCARD
    if case in STICKY:
        assert probe.startswith(f"{TEMPLATE_MODEL} '{r['name']}': fmi2DoStep refused: the instance is in the "
                                f"error state since: ") and all(f in probe for f in fragments), probe
    else:
        assert "error state" not in probe, probe
