"""``python -m cosim report DIR``: write ``report.html`` for an existing run, comparison or campaign folder."""

from __future__ import annotations

import argparse

from ..report import cli as _report

HELP = "write report.html (one self-contained page) for a run, comparison or campaign folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``report``."""
    _report.add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Write the page; 0 written, 2 not a folder of ours."""
    return _report.main(args)
