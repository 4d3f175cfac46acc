"""``python -m cosim export``: a scenario as an SSP archive, an OSP structure or one container FMU."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..usage import parse_sets, scenario_path

HELP = "export a scenario as SSP, OSP or a single container FMU"


def add_arguments(e: argparse.ArgumentParser) -> None:
    """Options of ``export``."""
    e.add_argument("scenario")
    e.add_argument("--format", choices=("ssp", "osp", "container"), required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--algorithm", choices=("jacobi", "gauss-seidel", "gauss-seidel-iterative"))
    e.add_argument("--set", action="append", metavar="COMP.PARAM=VALUE", help="override a parameter (repeatable)")


def main(args: argparse.Namespace) -> int:
    """Export, holding the output folder's lock; print the files written.  An interrupt
    leaves no half file (each is renamed into place) and exits 130/143."""
    from ..engine.io import DirectoryLock, check_writable
    from ..build.project import export
    from ..usage import raise_on_signals

    over = parse_sets(args.set)
    if args.algorithm:
        over["system.algorithm"] = args.algorithm
    out = check_writable(Path(args.out))
    with DirectoryLock(out, f"cosim export {args.format}"), raise_on_signals():
        written = export(scenario_path(args.scenario), args.format, out, overrides=over or None)
    for p in written:
        print(p)
    return 0
