"""``python -m cosim verify``: the convergence and step-limit studies (:mod:`cosim.verify`)."""

from __future__ import annotations

import argparse

HELP = "convergence and step-limit studies against the continuous reference"


def add_arguments(v: argparse.ArgumentParser) -> None:
    """Options of ``verify``."""
    v.add_argument("scenario", nargs="?", default="paper")
    v.add_argument("--stop-time", type=float)
    v.add_argument("--out", help="output directory (default: <home>/verification)")
    v.add_argument("--quick", action="store_true", help="a reduced study for smoke tests")


def main(args: argparse.Namespace) -> int:
    """:func:`cosim.verify.main`."""
    from ..verify import main as verify_main

    return verify_main(args)
