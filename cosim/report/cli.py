"""``python -m cosim report DIR``: write ``report.html`` for an existing run, comparison or campaign folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``report``."""
    parser.add_argument("dir", help="a folder written by run, compare or campaign")


def main(args: argparse.Namespace) -> int:
    """Write the report; 0 on success, 2 if the folder is none of the three kinds."""
    from . import ReportError, kind_of, write_report

    try:
        kind = kind_of(Path(args.dir))
        path = write_report(Path(args.dir))
    except ReportError as exc:
        print(f"cosim report: {exc}", file=sys.stderr)
        return 2
    print(f"{kind} report: {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0
