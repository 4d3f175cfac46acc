#!/usr/bin/env python
"""Print the FMU interface contract (every variable) as Markdown tables.

    python scripts/contract_table.py > /tmp/contract.md

The README's "Interface contract" section is this output; a test checks that
the two agree, so the README cannot drift from the FMUs.  "declared range" is
the ``min``/``max`` of the model description (parameters only), which the FMU
also enforces at ``fmi2ExitInitializationMode``.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "fmu_sources")]

MODELS = ("AuvPlant", "PpcController", "OceanDisturbance", "ReferenceTrajectory")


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


def main() -> int:
    print("\n".join(table(m) for m in MODELS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
