"""Names that become one path component (a system, scenario, campaign, comparison or
component name under an output root): one rule, checked wherever such a name enters."""

from __future__ import annotations

from typing import Any

__all__ = ["name_problem", "NAME_RULE"]

#: The rule, as the messages state it.
NAME_RULE = "a name must be one path component: not empty, no '/' or '\\', not '.' or '..', not absolute"


def name_problem(name: Any) -> str | None:
    """Why ``name`` cannot be one path component, or None if it can."""
    if not isinstance(name, str):
        return f"must be a string, not {type(name).__name__} ({NAME_RULE})"
    if not name.strip():
        return f"is empty ({NAME_RULE})"
    if "/" in name or "\\" in name:
        return f"contains a path separator ({NAME_RULE})"
    if name in (".", ".."):
        return f"is a relative directory ({NAME_RULE})"
    if "\x00" in name:
        return f"contains a NUL character ({NAME_RULE})"
    if len(name.encode("utf-8", "surrogateescape")) > 255:
        return f"is longer than 255 bytes ({NAME_RULE})"
    return None
