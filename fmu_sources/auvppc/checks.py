"""Shared parameter checks for the core's frozen parameter dataclasses."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, Iterable


def field_type_problems(obj: Any, integers: Iterable[str] = ()) -> list[str]:
    """One message per dataclass field of ``obj`` that is not a finite number
    (or, for the names in ``integers``, not an integer); empty if all are."""
    ints = set(integers)
    out = []
    for f in fields(obj):
        val = getattr(obj, f.name)
        if f.name in ints:
            if not isinstance(val, int) or isinstance(val, bool):
                out.append(f"{f.name} = {val!r} must be an integer")
        elif not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val):
            out.append(f"{f.name} = {val!r} is not a finite number")
    return out
