"""``python -m cosim compare``: each controller in the controller's place (:mod:`cosim.compare.cli`)."""

from __future__ import annotations

import argparse

HELP = "the same scenario with each controller in the controller's place (docs/baseline.md)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """:func:`cosim.compare.cli.add_arguments`."""
    from ..compare.cli import add_arguments as compare_arguments

    compare_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """:func:`cosim.compare.cli.main`."""
    from ..compare.cli import main as compare_main

    return compare_main(args)
