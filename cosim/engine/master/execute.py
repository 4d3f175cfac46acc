"""Running a :class:`~.schedule.Schedule`: the typed outcomes (:class:`Failure`,
:class:`Stopped`), the plain executor :func:`interpret` (the reference the
generated loop of :mod:`.codegen` is tested against, bit for bit), and
:func:`drive`, which runs either executor between the observers' due steps.
"""

from __future__ import annotations

from ctypes import c_double, c_int
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence, Union

__all__ = ["Failure", "Stopped", "Outcome", "Steps", "interpret", "drive", "get_buffers"]


@dataclass(frozen=True)
class Failure:
    """An FMI call that returned a status worse than ``fmi2Warning``.

    ``time`` is the communication point of the macro-step it happened in and
    ``step`` that macro-step's index (the steps completed before it).
    """

    component: str
    call: str
    time: float
    status: int
    message: str = ""
    step: int = 0


@dataclass(frozen=True)
class Stopped:
    """The run stopped on request (an observer's reason, e.g. ``"SIGTERM"``) after ``step`` macro-steps."""

    step: int
    reason: str


Outcome = Union[Failure, Stopped, None]
#: ``steps(k0, k1)``: macro-steps ``k0 .. k1 - 1``; None when all were done.
Steps = Callable[[int, int], Outcome]


def get_buffers(plan, u) -> list:
    """The buffers a get operation of ``u`` fills: its connected outputs and, if it is
    multi-rate, its recorded variables too (so that they hold between its steps)."""
    bufs = list(u.conn.values())
    if plan.rates[u.name] > 1:
        bufs += list(u.rec.values())
    return bufs


def interpret(plan, bindings: Mapping[str, tuple[Any, Mapping[str, Callable[..., int]]]],
              observers: Sequence[Any] = (), tv: c_double | None = None) -> Steps:
    """The plain executor: ``plan.schedule`` read op by op, with the FMI functions of
    ``bindings``, the observers called by :func:`drive`; ``tv``: the ``c_double`` to keep the
    current communication point in (a shared one lets a supervisor read it; default a new one).

    Returns ``run(k0, k1)``, as :func:`.codegen.generate` does.
    """
    flags = [o.flag for o in observers if o.flag is not None]
    t0, h = plan.t0, plan.h
    tv = tv if tv is not None else c_double(t0)
    yes = c_int(1)
    hv = {u.name: c_double(plan.rates[u.name] * h) for u in plan.units}
    ops = [(op, plan.by_name[op.unit], bindings[op.unit]) for op in plan.schedule.ops]
    gets = {u.name: get_buffers(plan, u) for u in plan.units}

    def fail(u, call: str, k: int, st: int) -> Failure:
        return Failure(u.name, call, t0 + k * h, st, "", k)

    def steps(k0: int, k1: int) -> Outcome:
        for k in range(k0, k1):
            for f in flags:
                if f.reason:
                    return Stopped(k, f.reason)
            tv.value = t0 + k * h
            for op, u, (ptr, fns) in ops:
                if not op.due(k):
                    continue
                if op.call == "set":
                    for d, s in u.copies:
                        d[...] = s
                    for b in u.inp.values():
                        st = fns[b.set_name](ptr, b.vr, b.nv, b.val)
                        if st > 1:
                            return fail(u, b.set_name, k, st)
                elif op.call == "step":
                    st = fns["fmi2DoStep"](ptr, tv, hv[u.name], yes)
                    if st > 1:
                        return fail(u, "fmi2DoStep", k, st)
                else:
                    for b in gets[u.name]:
                        st = fns[b.get_name](ptr, b.vr, b.nv, b.val)
                        if st > 1:
                            return fail(u, b.get_name, k, st)
        return None

    return lambda k0, k1: drive(steps, observers, k0, k1)


def drive(steps: Steps, observers: Sequence[Any], k0: int, k1: int) -> Outcome:
    """Macro-steps ``k0 .. k1 - 1`` with ``steps``; after every ``o.interval``-th step,
    ``o.step_complete(steps_done)``, whose non-None return ends the run (a
    :class:`Failure`, a :class:`Stopped`, or a reason string)."""
    due = [o for o in observers if o.interval > 0]
    k = k0
    while k < k1:
        nxt = k1
        for o in due:
            nxt = min(nxt, (k // o.interval + 1) * o.interval)
        out = steps(k, nxt)
        if out is not None:
            return out
        k = nxt
        for o in due:
            if k % o.interval == 0:
                x = o.step_complete(k)
                if x is not None:
                    return x if isinstance(x, (Failure, Stopped)) else Stopped(k, str(x))
    return None
