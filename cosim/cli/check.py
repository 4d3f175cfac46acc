"""``python -m cosim check``: the FMI 2.0 compliance checklist (:mod:`cosim.engine.check.cli`), with
the project's default output folder."""

from __future__ import annotations

import argparse

HELP = "FMI 2.0 co-simulation compliance checklist on any FMU (docs/check.md)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """:func:`cosim.engine.check.cli.add_arguments`, reports in ``<home>/checks`` by default."""
    from .. import paths
    from ..engine.check.cli import add_arguments as check_arguments

    check_arguments(parser, default_out=str(paths.home() / "checks"))


def main(args: argparse.Namespace) -> int:
    """:func:`cosim.engine.check.cli.main`."""
    from ..engine.check.cli import main as check_main

    return check_main(args)
