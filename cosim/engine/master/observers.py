"""Observers of a run, as libcosim's: called once ``initialized`` and then on
``step_complete`` every ``interval`` macro-steps (0: never), so that the loop
calls each only when due.  The recording, the progress report and the stop on
request are observers; see ``docs/architecture.md``, "The schedule and its
observers".
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

from .execute import Failure
from .halt import Halt

__all__ = ["Observer", "Recorder", "Progress", "HaltObserver"]


class Observer:
    """The interface; the methods do nothing.

    Attributes
    ----------
    interval
        Macro-steps between two ``step_complete`` calls; 0: never called.
    flag
        None, or an object with a ``reason`` that the executors look at before
        every macro-step (cheaper than a call per step); a true ``reason``
        stops the run there.

    An observer may also offer ``inline(name)``: :meth:`step_complete` as
    source lines, which the generated loop inlines instead of the call
    (:class:`Recorder` does).
    """

    interval: int = 0
    flag: Any = None

    def initialized(self, t: float) -> Failure | None:
        """All components left initialization mode and their outputs at ``t`` were read."""
        return None

    def step_complete(self, steps: int) -> Failure | str | None:
        """``steps`` macro-steps are done; a non-None return ends the run (a reason string: stopped)."""
        return None


class Recorder(Observer):
    """Row ``r`` of the plan's recording after macro-step ``r*m`` (``m`` the output steps).

    Reads the variables only recorded of every single-rate component (a
    multi-rate one reads them with its outputs, :func:`~.execute.get_buffers`),
    then copies the row from the buffers.
    """

    def __init__(self, plan, bindings: Mapping[str, tuple[Any, Mapping[str, Callable[..., int]]]]):
        self.plan = plan
        self.interval = plan.m
        self.rows = 0
        rec = plan.recording
        self.reads = [(u.name, b.get_name, bindings[u.name][1][b.get_name], bindings[u.name][0], b)
                      for u in plan.units if plan.rates[u.name] == 1 for b in u.rec.values()]
        self.raw, self.bstage = rec.raw, rec.bstage
        self.row_copies, self.bool_copies = rec.row_copies, rec.bool_copies

    def copy_row(self, r: int) -> None:
        """Copy the current buffers into row ``r``."""
        row = self.raw[r]
        for sl, src in self.row_copies:
            row[sl] = src
        brow = self.bstage[r]
        for sl, src in self.bool_copies:
            brow[sl] = src

    def inline(self, name: Callable[[Any, str], str]) -> list[str]:
        """:meth:`step_complete` as lines for the generated loop (``e``: the steps done),
        with ``name(obj, prefix)`` binding each object to a local name."""
        out = []
        for comp, call, f, ptr, b in self.reads:
            args = ", ".join(name(a, pre) for a, pre in zip(b.args, ("VR", "N", "V", "NV")))
            out += [f"st = {name(f, 'F')}({name(ptr, 'P')}, {args})",
                    f"if st > 1: return Failure({comp!r}, {call!r}, t0 + e * h, st, '', e)"]
        out.append(f"r = e // {self.interval}")
        if self.row_copies:
            out.append(f"row = {name(self.raw, 'RAW')}[r]")
            out += [f"row[{name(sl, 'SL')}] = {name(src, 'RS')}" for sl, src in self.row_copies]
        if self.bool_copies:
            out.append(f"brow = {name(self.bstage, 'BST')}[r]")
            out += [f"brow[{name(sl, 'SL')}] = {name(src, 'RS')}" for sl, src in self.bool_copies]
        out.append(f"{name(self, 'REC')}.rows = r + 1")
        return out

    def initialized(self, t: float) -> None:
        self.copy_row(0)
        self.rows = 1

    def step_complete(self, steps: int) -> Failure | None:
        for name, call, f, ptr, b in self.reads:
            st = f(ptr, *b.args)
            if st > 1:
                return Failure(name, call, self.plan.t0 + steps * self.plan.h, st, "", steps)
        r = steps // self.interval
        self.copy_row(r)
        self.rows = r + 1
        return None


class Progress(Observer):
    """``report(t_sim, t_wall)`` about every ``period`` seconds of wall time, looked at every ``interval`` steps."""

    def __init__(self, report: Callable[[float, float], None], t0: float, h: float, wall0: float,
                 interval: int = 1000, period: float = 0.5):
        self.report, self.t0, self.h, self.wall0 = report, t0, h, wall0
        self.interval, self.period = interval, period
        self.last = time.perf_counter()

    def step_complete(self, steps: int) -> None:
        now = time.perf_counter()
        if now - self.last >= self.period:
            self.last = now
            self.report(self.t0 + steps * self.h, now - self.wall0)
        return None


class HaltObserver(Observer):
    """Stops the run at the next macro-step once ``halt.request(reason)`` was called."""

    def __init__(self, halt: Halt):
        self.flag = halt
