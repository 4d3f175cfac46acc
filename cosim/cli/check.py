"""``python -m cosim check``: the FMI 2.0 compliance checklist (:mod:`cosim.engine.check.cli`), with
the project's default output folder."""

from __future__ import annotations

import argparse

HELP = "FMI 2.0/3.0 co-simulation compliance checklist on any FMU (docs/check.md)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """:func:`cosim.engine.check.cli.add_arguments`, reports in ``<home>/checks`` by default."""
    from ..engine.check.cli import add_arguments as check_arguments

    check_arguments(parser, default_out="<home>/checks")


def main(args: argparse.Namespace) -> int:
    """:func:`cosim.engine.check.cli.main`, with ``<home>`` resolved only now (an unusable
    home is then one line of this command, not of every command's parser)."""
    from ..build import paths
    from ..engine.check.cli import main as check_main

    if args.out == "<home>/checks" and not getattr(args, "list", False):
        args.out = str(paths.home() / "checks")
    return check_main(args)
