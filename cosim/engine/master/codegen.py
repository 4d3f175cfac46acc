"""The generated stepping loop.

The loop is Python source generated from a :class:`~.plan.Plan` and the
callables it binds (:class:`Bindings`), unrolled over the components, with
every function, value-reference array, value array and numpy view bound as a
closure variable.  FMI functions are called without ``argtypes`` on
preconverted ctypes arguments; connections are numpy copies between
preallocated buffers, or none at all when a destination's inputs are one
contiguous block of a source's output buffer (the source buffer is then
passed to the set call directly).  Variables only recorded are read at
recording points only.

It depends on the plan and on callables, not on FMI objects: the master binds
the instances' raw FMI functions, :func:`cosim.engine.master.loop_source`
binds inert stand-ins to show the code.

Each step starts with a look at ``halt.reason`` (:class:`~.halt.Halt`), so
that a request to stop (a signal) ends the loop at the next macro-step.

The generated functions return None when done, or ``(k, unit index, call,
status, rows)`` on a status worse than ``fmi2Warning`` (unit index -1, call
``"halt"``: stopped on request), where ``k`` is the step that failed and
``rows`` the rows completed.
"""

from __future__ import annotations

from ctypes import c_double, c_int
from typing import Any, Callable, Mapping

from .halt import Halt

__all__ = ["Bindings", "Loop", "generate"]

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


class Loop:
    """The generated functions and their source.

    Attributes
    ----------
    advance
        ``advance(r0, r1)``: the steps of rows ``r0 .. r1 - 1`` (row ``r`` is
        recorded after step ``r*m - 1``).
    tail
        ``tail(k0, k1)``: steps after the last recorded row.
    copy_row
        ``copy_row(r)``: copy the current get buffers into row ``r``.
    tv
        The ``c_double`` holding the current communication point.
    halt
        The :class:`~.halt.Halt` the loop looks at before every macro-step.
    source
        The generated Python source.
    """

    def __init__(self, advance, tail, copy_row, tv, halt, source):
        self.advance, self.tail, self.copy_row = advance, tail, copy_row
        self.tv, self.halt, self.source = tv, halt, source


def generate(plan, bindings: Bindings, halt: Halt | None = None, tv: c_double | None = None) -> Loop:
    """Generate and compile the loop of ``plan`` with ``bindings``; ``tv``: the ``c_double`` to keep the
    current communication point in (a shared one lets a supervisor read it; default a new one)."""
    name = _Names()
    ns = name.ns
    units = plan.units
    rec = plan.recording
    ui = {u.name: i for i, u in enumerate(units)}
    halt = halt if halt is not None else Halt()
    if tv is None:
        tv = c_double(plan.t0)
    tv.value = plan.t0
    for nm, obj in (("tv", tv), ("hv", c_double(plan.h)), ("yes", c_int(1)), ("t0", plan.t0), ("h", plan.h),
                    ("m", plan.m), ("n_rows", plan.n_rows), ("raw", rec.raw), ("bst", rec.bstage),
                    ("halt", halt)):
        ns[nm] = obj

    def calls(u, bufs: dict, which: str, ret: str) -> list[str]:
        ptr, fns = bindings[u.name]
        p = name(ptr, "P")
        out = []
        for kind, b in bufs.items():
            fname = b.get_name if which == "get" else b.set_name
            f = name(fns[fname], "F")
            out += [f"st = {f}({p}, {name(b.vr, 'VR')}, {name(b.nv, 'N')}, {name(b.val, 'V')})",
                    f"if st > 1: return ({ret}, {ui[u.name]}, {fname!r}, st, r)"]
        return out

    def sets(u) -> list[str]:
        out = [f"{name(d, 'D')}[...] = {name(s, 'S')}" for d, s in u.copies]
        return out + calls(u, u.inp, "set", "k")

    def dostep(u) -> list[str]:
        ptr, fns = bindings[u.name]
        return [f"st = {name(fns['fmi2DoStep'], 'F')}({name(ptr, 'P')}, tv, hv, yes)",
                f"if st > 1: return (k, {ui[u.name]}, 'fmi2DoStep', st, r)"]

    step: list[str] = ["if halt.reason: return (k, -1, 'halt', 0, r)", "tv.value = t0 + k * h"]
    if plan.system.algorithm == "jacobi":
        for u in units:
            step += sets(u)
        for u in units:
            step += dostep(u)
        for u in units:
            step += calls(u, u.conn, "get", "k")
    else:
        for uname in plan.order:
            u = plan.by_name[uname]
            step += sets(u) + dostep(u) + calls(u, u.conn, "get", "k")
    record: list[str] = []
    for u in units:
        record += calls(u, u.rec, "get", "r * m")
    copy: list[str] = []
    if rec.row_copies:
        copy.append("row = raw[r]")
        copy += [f"row[{name(sl, 'SL')}] = {name(src, 'RS')}" for sl, src in rec.row_copies]
    if rec.bool_copies:
        copy.append("brow = bst[r]")
        copy += [f"brow[{name(sl, 'SL')}] = {name(src, 'RS')}" for sl, src in rec.bool_copies]

    def block(lines: list[str], indent: int) -> str:
        pad = " " * indent
        return "".join(pad + ln + "\n" for ln in lines) if lines else pad + "pass\n"

    src = "def _factory(ns):\n"
    src += "".join(f"    {k} = ns[{k!r}]\n" for k in ns)
    src += "    def advance(r0, r1):\n"
    src += "        for r in range(r0, r1):\n"
    if plan.m == 1:
        src += "            k = r - 1\n" + block(step, 12)
    else:
        src += "            for k in range((r - 1) * m, r * m):\n" + block(step, 16)
    src += block(record + copy, 12)
    src += "        return None\n"
    src += "    def tail(k0, k1):\n"
    src += "        r = n_rows\n"
    src += "        for k in range(k0, k1):\n" + block(step, 12)
    src += "        return None\n"
    src += "    def copy_row(r):\n" + block(copy, 8)
    src += "    return advance, tail, copy_row\n"
    glb: dict[str, Any] = {}
    exec(compile(src, f"<cosim loop {plan.system.name}>", "exec"), glb)
    advance, tail, copy_row = glb["_factory"](ns)
    return Loop(advance, tail, copy_row, tv, halt, src)
