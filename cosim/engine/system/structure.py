"""The structural checks of a system that need no FMU (:func:`check_structure`): names, step and
stop time, algorithm and order, per-component rates, connection syntax, recording settings."""

from __future__ import annotations

import math

from ..names import name_problem
from .model import ALGORITHMS, MULTIPLE_RTOL, System
from .model import _NAME_RE, _is_number, _suggest

def _fmt(x: float) -> str:
    return f"{x:.12g}"


def check_structure(system: System) -> list[str]:
    """Problems that need no FMU: names, step, stop time, interval, algorithm, order.

    Returns
    -------
    list of str
        One message per problem, each starting with ``system.location``.
    """
    loc = system.location
    out: list[str] = []
    names = [c.name for c in system.components]
    if not names:
        out.append(f"{loc}: the system has no components")
    seen: set[str] = set()
    problem = name_problem(system.name)
    if problem:
        out.append(f"{loc}: system.name = {system.name!r} {problem}")
    for c in system.components:
        if not isinstance(c.name, str) or not _NAME_RE.match(c.name):
            out.append(f"{loc}: [components.{c.name}] component names must be plain names without dots")
        if c.name in seen:
            out.append(f"{loc}: [components.{c.name}] defined twice")
        seen.add(c.name)
    step, start, stop = system.step, system.start_time, system.stop_time
    ok_times = True
    for key, v in (("step", step), ("start_time", start), ("stop_time", stop)):
        if not _is_number(v) or not math.isfinite(v):
            out.append(f"{loc}: system.{key} = {v!r} must be a finite number")
            ok_times = False
    if ok_times:
        if step <= 0:
            out.append(f"{loc}: system.step = {_fmt(step)} must be > 0")
        elif stop <= start:
            out.append(f"{loc}: system.stop_time = {_fmt(stop)} must be > start_time = {_fmt(start)}")
        else:
            n = (stop - start) / step
            k = round(n)
            if abs(k * step - (stop - start)) > MULTIPLE_RTOL * (stop - start) or k < 1:
                lo, hi = math.floor(n), math.ceil(n)
                cands = [start + j * step for j in (lo, hi) if j >= 1]
                out.append(f"{loc}: system.stop_time = {_fmt(stop)} is not start_time + an integer multiple of "
                           f"step = {_fmt(step)} ({n:.6f} steps); nearest valid stop times: "
                           + " and ".join(_fmt(c) for c in cands))
            iv = system.output_interval
            if iv is not None:
                if not _is_number(iv) or not math.isfinite(iv) or iv <= 0:
                    out.append(f"{loc}: recording.interval = {iv!r} must be a number > 0")
                else:
                    m = iv / step
                    mk = round(m)
                    if mk < 1 or abs(mk * step - iv) > MULTIPLE_RTOL * iv:
                        lo, hi = max(1, math.floor(m)), max(1, math.ceil(m))
                        cands = sorted({lo * step, hi * step})
                        out.append(f"{loc}: recording.interval = {_fmt(iv)} is not a positive integer multiple of "
                                   f"step = {_fmt(step)}; nearest valid intervals: "
                                   + " and ".join(_fmt(c) for c in cands))
            for c in system.components:
                out += _rate_problems(loc, c, step, stop - start)
    tol, its = system.tolerance, system.max_iterations
    if not _is_number(tol) or not math.isfinite(tol) or tol <= 0:
        out.append(f"{loc}: system.tolerance = {tol!r} must be a number > 0")
    if not (isinstance(its, int) and not isinstance(its, bool)) or its < 1:
        out.append(f"{loc}: system.max_iterations = {its!r} must be an integer >= 1")
    if system.algorithm not in ALGORITHMS:
        out.append(f"{loc}: system.algorithm = {system.algorithm!r} is unknown; use one of "
                   + ", ".join(repr(a) for a in ALGORITHMS) + _suggest(str(system.algorithm), ALGORITHMS))
    if system.order is not None:
        order = list(system.order)
        for o in order:
            if o not in names:
                out.append(f"{loc}: system.order names unknown component {o!r}{_suggest(str(o), names)}")
        dup = sorted({o for o in order if order.count(o) > 1})
        if dup:
            out.append(f"{loc}: system.order lists " + ", ".join(repr(d) for d in dup) + " more than once")
        missing = [n for n in names if n not in order]
        if missing:
            out.append(f"{loc}: system.order misses component" + ("s " if len(missing) > 1 else " ")
                       + ", ".join(repr(m) for m in missing) + " (list every component once)")
    for i, c in enumerate(system.connections):
        p = c.syntax_problem()
        if p:
            out.append(f"{loc}: connections[{i}] {str(c)!r}: {p}")
    if not isinstance(system.record, tuple) or not all(isinstance(r, str) for r in system.record):
        out.append(f"{loc}: recording.variables must be a list of strings")
    return out


def _rate_problems(loc: str, c, step: float, span: float) -> list[str]:
    """A component ``step``: a positive integer multiple of the system step that divides the run."""
    cs = c.step
    if cs is None:
        return []
    label = f"[components.{c.name}] step"
    if not _is_number(cs) or not math.isfinite(cs) or cs <= 0:
        return [f"{loc}: {label} = {cs!r} must be a number > 0 (an integer multiple of system.step)"]
    m = cs / step
    k = round(m)
    if k < 1 or abs(k * step - cs) > MULTIPLE_RTOL * cs:
        cands = sorted({max(1, math.floor(m)) * step, max(1, math.ceil(m)) * step})
        return [f"{loc}: {label} = {_fmt(cs)} is not a positive integer multiple of system.step = {_fmt(step)}; "
                "nearest valid steps: " + " and ".join(_fmt(x) for x in cands)]
    n = round(span / step)
    if n % k:
        return [f"{loc}: {label} = {_fmt(cs)} ({k} system steps) does not divide stop_time - start_time = "
                f"{_fmt(span)} ({n} steps); make the run a multiple of {_fmt(cs)} s, e.g. stop_time = "
                f"start_time + {_fmt((n // k + 1) * k * step)}"]
    return []


# --------------------------------------------------------------------------- model descriptions

