"""Planning: everything the master decides before any FMU is loaded.

- the stepping order (Gauss-Seidel: ``System.order`` or derived from the
  declared output dependencies) and the initialization order;
- per component, the value-reference and value buffers of the calls the loop
  makes (outputs read every step, inputs set every step, variables only
  recorded) and the copies between them;
- the recording (:class:`~cosim.engine.master.recording.Recording`), after a
  check that it fits in memory, and the bound on the number of macro-steps.

Derived Gauss-Seidel order (when ``System.order`` is None).  For each
connection ``a.y -> b.u``: if ``y`` depends on an input of ``a`` (declared in
``ModelStructure/Outputs``; no ``dependencies`` attribute counts as "depends on
all inputs", and a component without inputs never has feedthrough), ``a`` steps
before ``b`` (``b`` uses what ``a`` just computed from its inputs at ``t_k``);
otherwise ``y`` is a state or a source signal and ``b`` steps first, so it sees
``y(t_k)``.  Ties keep the declaration order; a cycle is broken at the
component with the fewest unmet predecessors; a cycle of direct feedthrough
(an algebraic loop) is reported with its connections and the cut in
:attr:`Plan.loops`, which the master logs as a warning.
"""

from __future__ import annotations

import ctypes
import os
from ctypes import c_double, c_int, c_size_t, c_uint
from pathlib import Path
from typing import Any, Sequence, Union

import numpy as np

from ..errors import SystemDescriptionError
from ..system import Resolution, System, resolve
from .recording import Recording
from .schedule import BUILDERS

__all__ = ["Plan", "Buffer", "Unit", "execution_order", "initialization_order", "MAX_STEPS",
           "MAX_RECORD_BYTES", "limits", "resolved"]

#: Default bound on the macro-steps of one run (environment ``COSIM_MAX_STEPS``).
MAX_STEPS = 100_000_000
#: Default bound on the recording's memory [bytes] (environment ``COSIM_MAX_RECORD_BYTES``).
MAX_RECORD_BYTES = 2 * 1024 ** 3


def limits(max_steps: int | None = None, max_record_bytes: int | None = None) -> tuple[int, int]:
    """The effective bounds: the arguments, else the environment, else the defaults."""
    def pick(arg, env, default):
        if arg is not None:
            return int(arg)
        text = os.environ.get(env)
        if text:
            try:
                return int(float(text))
            except ValueError:
                raise SystemDescriptionError([f"environment: {env} = {text!r} is not a number"]) from None
        return default
    return (pick(max_steps, "COSIM_MAX_STEPS", MAX_STEPS),
            pick(max_record_bytes, "COSIM_MAX_RECORD_BYTES", MAX_RECORD_BYTES))


#: FMI type -> (kind, ctypes type, numpy dtype, get function, set function)
_KINDS = {
    "Real": ("R", c_double, np.float64, "fmi2GetReal", "fmi2SetReal"),
    "Integer": ("I", c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Enumeration": ("I", c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Boolean": ("B", c_int, np.int32, "fmi2GetBoolean", "fmi2SetBoolean"),
}
_KIND_INFO = {"R": (c_double, np.float64, "fmi2GetReal", "fmi2SetReal"),
              "I": (c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
              "B": (c_int, np.int32, "fmi2GetBoolean", "fmi2SetBoolean")}


class Buffer:
    """Value references and values of one FMI get or set call (one type)."""

    def __init__(self, kind: str, names: list[str], vrs: list[int], values=None):
        ctype, dtype, self.get_name, self.set_name = _KIND_INFO[kind]
        n = len(vrs)
        self.kind = kind
        self.names = names
        self.n = n
        self.itemsize = ctypes.sizeof(ctype)
        self.vr = (c_uint * n)(*vrs)
        self.nv = c_size_t(n)
        self.val = values if values is not None else (ctype * n)()
        self.view = np.frombuffer(self.val, dtype=dtype, count=n)
        self.bytes = self.view.view(np.uint8)
        self.pos = {name: i for i, name in enumerate(names)}

    def part(self, start: int, stop: int):
        """(vr, n, values) of entries ``start:stop``, sharing memory."""
        cnt = stop - start
        ctype = type(self.val)._type_
        vr = (c_uint * cnt).from_buffer(self.vr, start * 4)
        val = (ctype * cnt).from_buffer(self.val, start * self.itemsize)
        return vr, c_size_t(cnt), val


class Unit:
    """One component at run time."""

    def __init__(self, index: int, name: str, path: Path, md):
        self.index = index
        self.name = name
        self.path = path
        self.md = md
        self.inst = None               # the fmi.Instance, once loaded
        self.exited = False            # left initialization mode
        self.failed: int | None = None  # status of a failed call, if any
        self.conn: dict[str, Buffer] = {}      # outputs read every step
        self.rec: dict[str, Buffer] = {}       # variables only recorded
        self.rec_pre: dict[str, int] = {}      # rec[kind][:rec_pre] are not inputs
        self.inp: dict[str, Buffer] = {}       # inputs set every step
        self.copies: list[tuple[np.ndarray, np.ndarray]] = []
        self.sources: list["Unit"] = []


# --------------------------------------------------------------------------- orders


def _toposort(nodes: Sequence[str], edges: dict[tuple[str, str], list[str]], what: str,
              feedthrough: set[tuple[str, str]]) -> tuple[list[str], list[str], list[str]]:
    """Order ``nodes`` by ``edges`` (``(a, b)``: a before b, with the connections behind it).

    Returns the order, the notes on cycles broken without feedthrough, and the
    warnings on algebraic loops (a cut edge that is a ``feedthrough`` edge).
    """
    preds: dict[str, set[str]] = {n: set() for n in nodes}
    for a, b in edges:
        if a != b:
            preds[b].add(a)
    done: list[str] = []
    remaining = list(nodes)
    notes: list[str] = []
    loops: list[str] = []
    while remaining:
        placed = set(done)
        ready = [n for n in remaining if preds[n] <= placed]
        if ready:
            pick = ready[0]
        else:
            pick = min(remaining, key=lambda n: (len(preds[n] - placed), remaining.index(n)))
            unmet = sorted(preds[pick] - placed)
            cut = [c for a in unmet for c in edges[(a, pick)]]
            algebraic = [(a, pick) for a in unmet if (a, pick) in feedthrough]
            if algebraic:
                inside = sorted({c for (a, b), cs in edges.items() if (a, b) in feedthrough
                                 and a in remaining and b in remaining for c in cs})
                members = [n for n in remaining if any(c.startswith(n + ".") or f"-> {n}." in c for c in inside)]
                loops.append(f"{what}: algebraic loop (direct feedthrough) among {', '.join(members)} through "
                             f"{'; '.join(inside)}; cut at {'; '.join(cut)}: {pick} goes first and uses the "
                             f"previous value there (declare ModelStructure/Outputs dependencies, or give "
                             f"system.order)")
            else:
                notes.append(f"{what}: cycle among {', '.join(remaining)}; {pick} goes before "
                             f"{', '.join(unmet)} (cut at {'; '.join(cut)})")
        done.append(pick)
        remaining.remove(pick)
    return done, notes, loops


def resolved(system_or_res: Union[System, Resolution]) -> Resolution:
    """``system`` resolved against its FMUs (a Resolution passes through).

    Raises
    ------
    SystemDescriptionError
        With every problem :func:`cosim.engine.system.resolve` found.
    """
    if isinstance(system_or_res, Resolution):
        return system_or_res
    res = resolve(system_or_res)
    if res.errors:
        raise SystemDescriptionError(res.errors)
    return res


def _has_feedthrough(res: Resolution, comp: str, output: str) -> bool:
    return bool(res.feedthrough(comp).get(output, frozenset()))


def _init_order(res: Resolution) -> tuple[list[str], list[str], list[str]]:
    edges: dict[tuple[str, str], list[str]] = {}
    deps_cache = {c: res.feedthrough(c) for c in res.descriptions}
    for rc in res.connections:
        needed = set().union(*deps_cache[rc.dst].values()) if deps_cache[rc.dst] else set()
        if rc.dst_var.name in needed:
            edges.setdefault((rc.src, rc.dst), []).append(f"{rc.src}.{rc.src_var.name} -> {rc.dst}.{rc.dst_var.name}")
    # every edge here is "an output of b depends on this input", so a cycle is an algebraic loop
    return _toposort(res.system.component_names, edges, "initialization order", set(edges))


def _exec_order(res: Resolution) -> tuple[list[str], list[str], list[str]]:
    system = res.system
    if system.order is not None:
        return list(system.order), [], []
    edges: dict[tuple[str, str], list[str]] = {}
    ft: set[tuple[str, str]] = set()
    for rc in res.connections:
        text = f"{rc.src}.{rc.src_var.name} -> {rc.dst}.{rc.dst_var.name}"
        if _has_feedthrough(res, rc.src, rc.src_var.name):
            edges.setdefault((rc.src, rc.dst), []).append(text)
            ft.add((rc.src, rc.dst))
        else:
            edges.setdefault((rc.dst, rc.src), []).append(text)
    return _toposort(system.component_names, edges, "Gauss-Seidel order", ft)


def initialization_order(system: Union[System, Resolution]) -> list[str]:
    """The order in which components leave initialization mode.

    Topological in "``b`` needs ``a``": a connection ``a.y -> b.u`` where some
    output of ``b`` depends on ``u``; cycles are broken as in
    :func:`execution_order`.
    """
    return _init_order(resolved(system))[0]


def execution_order(system: Union[System, Resolution]) -> list[str]:
    """The Gauss-Seidel stepping order: ``system.order``, or derived (module docstring)."""
    return _exec_order(resolved(system))[0]


# --------------------------------------------------------------------------- the plan


class Plan:
    """What one run will do, decided from the resolved system alone.

    Raises
    ------
    SystemDescriptionError
        If the run would take more than ``max_steps`` macro-steps or its
        recording more than ``max_record_bytes`` (each message names the
        setting that would fit).
    """

    def __init__(self, res: Resolution, max_steps: int | None = None, max_record_bytes: int | None = None):
        self.res = res
        self.system = s = res.system
        self.t0 = float(s.start_time)
        self.h = float(s.step)
        self.n = s.n_steps
        self.m = s.output_steps
        self.n_rows = self.n // self.m + 1
        steps_limit, bytes_limit = limits(max_steps, max_record_bytes)
        if self.n > steps_limit:
            raise SystemDescriptionError([
                f"{s.location}: [system] stop_time - start_time = {s.stop_time - s.start_time:g} s at step "
                f"{s.step:g} s is {self.n:,} macro-steps, more than the limit of {steps_limit:,}; use a larger "
                f"step or a shorter stop_time, or raise the limit (COSIM_MAX_STEPS or max_steps=)"])
        self.units = [Unit(i, c.name, res.fmus[c.name], res.descriptions[c.name])
                      for i, c in enumerate(s.components)]
        self.by_name = {u.name: u for u in self.units}
        names = [c.name for c in s.components]
        self.order, notes, loops = _exec_order(res) if s.algorithm == "gauss-seidel" else (names, [], [])
        self.init_order, inotes, iloops = _init_order(res)
        #: Algebraic loops cut, one message each (the master logs them as warnings).
        self.loops = loops + iloops
        self.warnings = list(res.warnings) + notes + inotes + self.loops
        self.rates = {c.name: s.rate(c) for c in s.components}
        self.schedule = BUILDERS[s.algorithm](self.order, self.rates)
        self._plan_buffers()
        self._plan_record_buffers()
        self.recording = Recording(res.record, self.units, self.n_rows, _KINDS, bytes_limit, s)

    def _plan_buffers(self) -> None:
        """Per component: the outputs read every step, the inputs set every step and the
        copies between them (none where a destination's inputs are one contiguous
        block of a source's output buffer: that buffer is passed to the set call)."""
        res = self.res
        index = {u.name: {v.name: i for i, v in enumerate(u.md.modelVariables)} for u in self.units}
        conn_vars: dict[tuple[str, str], dict[str, Any]] = {}
        for rc in res.connections:
            kind = _KINDS[rc.src_var.type][0]
            conn_vars.setdefault((rc.src, kind), {})[rc.src_var.name] = rc.src_var
        for (comp, kind), vs in conn_vars.items():
            u = self.by_name[comp]
            names = sorted(vs, key=lambda n: index[comp][n])
            u.conn[kind] = Buffer(kind, names, [vs[n].valueReference for n in names])
        for u in self.units:
            ins = [rc for rc in res.connections if rc.dst == u.name]
            srcs = []
            for kind in "RIB":
                items = [rc for rc in ins if _KINDS[rc.dst_var.type][0] == kind]
                if not items:
                    continue
                # grouped by source, in source-buffer order, so copies coalesce into blocks
                src_pos = {id(rc): (self.by_name[rc.src], self.by_name[rc.src].conn[kind].pos[rc.src_var.name])
                           for rc in items}
                items.sort(key=lambda rc: (src_pos[id(rc)][0].index, src_pos[id(rc)][1]))
                names = [rc.dst_var.name for rc in items]
                vrs = [rc.dst_var.valueReference for rc in items]
                src_pos = [src_pos[id(rc)] for rc in items]
                runs = []  # (dst start, src unit, src start, count)
                for j, (su, p) in enumerate(src_pos):
                    if runs and runs[-1][1] is su and runs[-1][2] + runs[-1][3] == p:
                        runs[-1][3] += 1
                    else:
                        runs.append([j, su, p, 1])
                if len(runs) == 1:  # one contiguous block of one source: pass its buffer directly
                    _, su, p, cnt = runs[0]
                    sb = su.conn[kind]
                    ctype = type(sb.val)._type_
                    values = (ctype * cnt).from_buffer(sb.val, p * sb.itemsize)
                    u.inp[kind] = Buffer(kind, names, vrs, values)
                else:
                    buf = u.inp[kind] = Buffer(kind, names, vrs)
                    for j, su, p, cnt in runs:
                        u.copies.append((buf.view[j:j + cnt], su.conn[kind].view[p:p + cnt]))
                for su, _ in src_pos:
                    if su not in srcs:
                        srcs.append(su)
            u.sources = srcs


    def _plan_record_buffers(self) -> None:
        """Per component and kind: the variables read only at recording points
        (outputs and locals first, then inputs, which are read after the set)."""
        res = self.res
        index = {u.name: {v.name: i for i, v in enumerate(u.md.modelVariables)} for u in self.units}
        rec_vars: dict[tuple[str, str], list] = {}
        for comp, v in res.record:
            kind = _KINDS[v.type][0]
            u = self.by_name[comp]
            if kind in u.conn and v.name in u.conn[kind].pos:
                continue
            rec_vars.setdefault((comp, kind), []).append(v)
        for (comp, kind), vs in rec_vars.items():
            u = self.by_name[comp]
            pre = sorted((v for v in vs if v.causality != "input"), key=lambda v: index[comp][v.name])
            post = sorted((v for v in vs if v.causality == "input"), key=lambda v: index[comp][v.name])
            allv = pre + post
            u.rec[kind] = Buffer(kind, [v.name for v in allv], [v.valueReference for v in allv])
            u.rec_pre[kind] = len(pre)
