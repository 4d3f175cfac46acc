"""The fast executor of a :class:`~.schedule.Schedule`: Python source generated
from the plan's schedule and the FMI functions it binds, unrolled over the
operations, with every function, value-reference array, value array and numpy
view a local of a closure; FMI functions are called without ``argtypes`` on
preconverted ctypes arguments (in a supervised child, the store of the call's code on the
board is inlined before each call, not made by a wrapper).  It computes what :func:`.execute.interpret`
computes, to the bit (``tests/test_schedule.py``); ``docs/architecture.md``
describes both.
"""

from __future__ import annotations

from ctypes import c_double
from typing import Any, Callable, Mapping, Sequence

from .execute import Ended, Failure, Steps, Stopped, get_buffers, step_call

__all__ = ["Bindings", "Loop", "generate", "published"]

#: unit name -> (fmi2Component pointer, {FMI function name: callable})
Bindings = Mapping[str, tuple[Any, Mapping[str, Callable[..., int]]]]


class _Names:
    """Names and objects for the generated loop."""

    def __init__(self):
        self.ns: dict[str, Any] = {}
        self._ids: dict[int, str] = {}

    def __call__(self, obj: Any, prefix: str) -> str:
        key = id(obj)
        if key in self._ids:
            return self._ids[key]
        nm = f"{prefix}{len(self.ns)}"
        self.ns[nm] = obj
        self._ids[key] = nm
        return nm


def published(fn: Callable[..., int]) -> tuple[Callable[..., int], int, Any] | None:
    """``(raw function, code, board integers)`` of a function that publishes its code on a
    supervisor's board before it calls the raw one (:meth:`.supervise.Board.publishing`), else None."""
    return getattr(fn, "published", None)


class Loop:
    """The generated function and its source.

    Attributes
    ----------
    run
        ``run(k0, k1)``: macro-steps ``k0 .. k1 - 1`` with the observers called
        when due; None when done, else a :class:`~.execute.Failure` or
        :class:`~.execute.Stopped`.
    source
        The generated Python source.
    """

    def __init__(self, run: Steps, source: str):
        self.run, self.source = run, source


def generate(plan, bindings: Bindings, observers: Sequence[Any] = (), iterators: Mapping[str, Any] | None = None,
             tv: c_double | None = None) -> Loop:
    """Generate and compile the executor of ``plan.schedule`` with ``bindings`` and ``observers``;
    ``tv``: the ``c_double`` to keep the current communication point in (a shared one lets a
    supervisor read it; default a new one).

    The observers' flags are looked at before every macro-step; an observer
    with an ``inline(name)`` method (the recorder) has its lines inlined at its
    due steps, the others are called.
    """
    name = _Names()
    ns = name.ns
    t0, h = plan.t0, plan.h
    tv = tv if tv is not None else c_double(t0)
    for nm, obj in (("tv", tv), ("t0", t0), ("h", h), ("Failure", Failure), ("Stopped", Stopped),
                    ("Ended", Ended)):
        ns[nm] = obj

    def invoke(fn: Callable[..., int], args: str) -> list[str]:
        """``st = fn(args)``; a function that publishes itself on a supervisor's board first
        (:meth:`.supervise.Board.publishing`) has its store inlined before the raw call."""
        pub = published(fn)
        if pub is None:
            return [f"st = {name(fn, 'F')}({args})"]
        raw, code, ints = pub
        return [f"{name(ints, 'BOARD')}[0] = {code}", f"st = {name(raw, 'F')}({args})"]

    def check(u, call: str) -> str:
        return f"if st > 1: return Failure({u.name!r}, {call!r}, t0 + k * h, st, '', k)"

    def calls(u, bufs, which: str) -> list[str]:
        ptr, fns = bindings[u.name]
        p = name(ptr, "P")
        out = []
        for b in bufs:
            fname = b.get_name if which == "get" else b.set_name
            args = ", ".join(name(a, pre) for a, pre in zip(b.args, ("VR", "N", "V", "NV")))
            out += [*invoke(fns[fname], f"{p}, {args}"), check(u, fname)]
        return out

    def op_lines(op) -> list[str]:
        if op.call == "iterate":  # a loop of gauss-seidel-iterative: the LoopIterator, called as is
            it = name((iterators or {})[op.unit], "IT")
            return [f"out = {it}(k)", "if out is not None: return out"]
        u = plan.by_name[op.unit]
        if op.call == "set":
            return [f"{name(d, 'D')}[...] = {name(s, 'S')}" for d, s in u.copies] + calls(u, u.inp.values(), "set")
        if op.call == "step":
            sc = step_call(plan, u, bindings, tv, c_double(plan.rates[u.name] * h))
            args = ", ".join(name(a, "A") for a in sc.args)
            lines = [*invoke(sc.fn, args), check(u, sc.name)]
            if sc.fmi3:  # terminateSimulation: an orderly end; earlyReturn: StepCall.finish completes the step
                tn, en = name(sc.term, "TERM"), name(sc.early, "EARLY")
                lines += [f"if {tn}.value: return Ended({u.name!r}, k, {name(sc.last, 'LAST')}.value)",
                          f"if {en}.value:",
                          f"    out = {name(sc.finish, 'FINISH')}(k)",
                          "    if out is not None: return out"]
            return lines
        return calls(u, get_buffers(plan, u), "get")

    flags = [o.flag for o in observers if o.flag is not None]
    step = [f"if {name(f, 'FLAG')}.reason: return Stopped(k, {name(f, 'FLAG')}.reason)" for f in flags]
    step.append("tv.value = t0 + k * h")
    groups: list[tuple[tuple[int, int], list[str]]] = []  # consecutive ops due together share one test
    for op in plan.schedule.ops:
        key = (op.every, op.phase) if op.every > 1 else (1, 0)
        lines = op_lines(op)
        if groups and groups[-1][0] == key:
            groups[-1][1].extend(lines)
        else:
            groups.append((key, lines))
    for (every, phase), lines in groups:
        if every == 1:
            step += lines
        elif lines:
            step.append(f"if k % {every} == {phase}:")
            step += ["    " + ln for ln in lines]

    # after the steps up to e: the observers due there (e is a multiple of the smallest interval, or k1)
    due = [o for o in observers if o.interval > 0]
    after: list[str] = []
    for o in due:
        if hasattr(o, "inline"):
            lines = o.inline(name)
        else:
            x = name(o.step_complete, "O")
            lines = [f"x = {x}(e)",
                     "if x is not None: return x if isinstance(x, (Failure, Stopped)) else Stopped(e, str(x))"]
        if o.interval == 1:
            after += lines
        else:
            after.append(f"if e % {o.interval} == 0:")
            after += ["    " + ln for ln in lines]
    seg = min((o.interval for o in due), default=0)

    def block(lines: list[str], indent: int) -> str:
        pad = " " * indent
        return "".join(pad + ln + "\n" for ln in lines) if lines else pad + "pass\n"

    src = "def _factory(ns):\n"
    src += "".join(f"    {k} = ns[{k!r}]\n" for k in ns)
    src += "    def run(k0, k1):\n"
    src += "        k = k0\n"
    src += "        while k < k1:\n"
    src += (f"            e = (k // {seg} + 1) * {seg}\n            if e > k1: e = k1\n" if seg
            else "            e = k1\n")
    src += "            for k in range(k, e):\n" + block(step, 16)
    src += "            k = e\n"
    src += block(after, 12) if after else ""
    src += "        return None\n"
    src += "    return run\n"
    glb: dict[str, Any] = {}
    exec(compile(src, f"<cosim loop {plan.system.name}>", "exec"), glb)
    return Loop(glb["_factory"](ns), src)
