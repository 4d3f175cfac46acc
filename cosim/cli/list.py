"""``python -m cosim list``: the built-in scenarios, one line each."""

from __future__ import annotations

import argparse

HELP = "list the built-in scenarios"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``list`` takes no options."""


def main(args: argparse.Namespace) -> int:
    """Print each built-in scenario: name, horizon, step, algorithm and its first comment line."""
    import tomllib

    from .. import scenarios

    for p in sorted(scenarios.DIR.glob("*.toml")):
        text = p.read_text(encoding="utf-8")
        first = next((line.strip("# ") for line in text.splitlines() if line.startswith("#") and line.strip("# ")),
                     "")
        d = tomllib.loads(text)["system"]
        print(f"{p.stem:12s} {d['stop_time']:g} s at {d['step']:g} s, {d.get('algorithm', 'gauss-seidel')}: {first}")
    return 0
