#!/usr/bin/env python
"""Print the FMU interface contract (every variable) as Markdown tables.

    python scripts/contract_table.py > /tmp/contract.md
    python scripts/contract_table.py --ports      # the typed ports (OSP-IS groups) instead

The README's "Interface contract" section is this output (the ports table
between ``<!-- ports:begin -->`` and ``<!-- ports:end -->``, the variables
between ``<!-- contract:begin -->`` and ``<!-- contract:end -->``); tests
check that they agree, so the README cannot drift from the FMUs.  "declared range" is
the ``min``/``max`` of the model description (parameters only), which the FMU
also enforces at ``fmi2ExitInitializationMode``.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "fmu_sources"), str(ROOT / "fmu_sources" / "auvppc_models")]

MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory", "Remus100Plant", "WrenchAllocator",
          "LosPidController")


def _group(names: list[str]) -> str:
    return ", ".join(f"`{n}`" for n in names)


def table(model: str) -> str:
    mod = importlib.import_module(model)
    rows = []
    # fold runs of variables that share causality, type, unit and the description pattern
    for spec in mod.VARIABLES:
        start = "" if spec.start is None else repr(spec.start)
        lo, hi = getattr(spec, "min", None), getattr(spec, "max", None)
        rng = "" if lo is None and hi is None else f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        rows.append((spec.causality, spec.name, spec.kind, spec.unit or "", start, rng, spec.description))
    out = [f"#### {model}", "", "| causality | name | type | unit | default | declared range | description |",
           "|---|---|---|---|---|---|---|"]
    for c, n, k, u, s, r, d in rows:
        out.append(f"| {c} | `{n}` | {k} | {u} | {s} | {r} | {d} |")
    return "\n".join(out) + "\n"


def _members(port, units: dict[str, str]) -> str:
    from auvppc_fmi.ports import Member

    own = [m for m in port.members if isinstance(m, Member)]
    nested = [m for m in port.members if not isinstance(m, Member)]
    parts = []
    if own:
        def one(m):
            extra = ", ".join(x for x in (units.get(m.ref) or "", m.axis or "") if x)
            return f"`{m.ref}`" + (f" [{extra}]" if extra else "")
        parts.append(", ".join(one(m) for m in own))
    for n in nested:
        parts.append(f"{n.kind} `{n.name}`: {_members(n, units)}")
    return "; ".join(parts)


def ports_table() -> str:
    """One row per top-level port of every FMU: name, direction, type and members with unit and axis."""
    from auvppc_fmi.ports import ports_of

    out = ["| FMU | port | direction | type | members [unit, axis] |", "|---|---|---|---|---|"]
    for model in MODELS:
        specs = {v.name: v for v in importlib.import_module(model).VARIABLES}
        units = {n: v.unit for n, v in specs.items()}
        for port in ports_of(model):
            first = port
            while not hasattr(first, "ref"):
                first = first.members[0]
            out.append(f"| {model} | `{port.name}` | {specs[first.ref].causality} | {port.kind} | "
                       f"{_members(port, units)} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--ports"]:
        print(ports_table())
        return 0
    if args:
        print("usage: contract_table.py [--ports]", file=sys.stderr)
        return 2
    print("\n".join(table(m) for m in MODELS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
