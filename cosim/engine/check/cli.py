"""``check`` subcommand: ``add_arguments(parser)`` and ``main(args)`` for any
argparse front end (the project's ``python -m cosim check`` uses them).

Exit status: 0 if no required check failed (advisory checks may warn), 1 if
a required check failed (or, with ``--strict``, an advisory one warned), 2
if an FMU, an option or an option file cannot be used.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from ..io import DirectoryLock, OutputDirError, check_writable
from ..signals import Interrupted, raise_on_signals

__all__ = ["add_arguments", "main"]


def add_arguments(parser: argparse.ArgumentParser, default_out: str | None = None) -> None:
    """Options of ``check``."""
    from .model import Options

    d = Options()
    parser.add_argument("fmus", nargs="+", metavar="FMU", help="FMI 2.0 or 3.0 co-simulation FMU(s) to check")
    parser.add_argument("--out", default=default_out,
                        help="directory for report.json and report.md" + (f" (default: {default_out})"
                                                                          if default_out else ""))
    parser.add_argument("--only", default=None, metavar="CHECK,...",
                        help="comma-separated check ids or groups (e.g. sequence,state.get_set)")
    parser.add_argument("--stop-time", type=float, default=None,
                        help="stop time of every run [s] (default: the DefaultExperiment's, at most "
                             f"{d.max_steps} steps)")
    parser.add_argument("--step", type=float, default=None, help="communication step [s] (default: the "
                                                                 "DefaultExperiment's)")
    parser.add_argument("--inputs", default=None, metavar="FILE.csv",
                        help="input signals (time, then input names), applied at every communication point")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="parameters",
                        help="set a parameter in initialization mode of every run (repeatable)")
    parser.add_argument("--ref", default=None, metavar="FILE.csv",
                        help="cross-check reference <Model>_ref.csv (with <Model>_ref.opt beside it)")
    parser.add_argument("--timeout", type=float, default=d.timeout,
                        help=f"seconds any one child process may take (default {d.timeout:g})")
    parser.add_argument("--probe-timeout", type=float, default=d.probe_timeout,
                        help="seconds a probe that may hang (h = inf, calls out of order) may take; past it the "
                             f"advisory check warns 'did not return' (default {d.probe_timeout:g})")
    parser.add_argument("--strict", action="store_true",
                        help="advisory checks count: a warn makes the exit status 1")
    parser.add_argument("--jobs", type=int, default=d.jobs, help="child processes at a time")
    parser.add_argument("--lifecycles", type=int, default=d.lifecycles, help="memory.lifecycles: lifecycles measured")
    parser.add_argument("--list", action="store_true", help="list the checks and exit")


def main(args: argparse.Namespace) -> int:
    """Run ``check``: print a table, write the reports, return the exit status."""
    from .model import Options
    from .registry import select
    from .report import table, write_reports
    from .runner import OptionsError, check_fmus

    if getattr(args, "list", False):
        for c in select():
            print(f"{c.id:34s} {c.klass:9s} {c.title}  [{c.clause}]")
        return 0
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    try:
        select(only)  # an unknown check is a usage error, before the output folder is touched
    except ValueError as exc:
        print(f"check: {exc}", file=sys.stderr)
        return 2
    pairs = []
    for item in getattr(args, "parameters", None) or []:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            print(f"check: --set {item!r}: write NAME=VALUE, e.g. --set gm_tau=5", file=sys.stderr)
            return 2
        pairs.append((name.strip(), value.strip()))
    if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
        print(f"check: --out {args.out} is a file, not a directory; give a directory for report.json and report.md",
              file=sys.stderr)
        return 2
    try:
        opts = Options(stop_time=args.stop_time, step=args.step, inputs=args.inputs, ref=args.ref,
                       timeout=args.timeout, jobs=args.jobs, lifecycles=args.lifecycles, parameters=tuple(pairs),
                       probe_timeout=args.probe_timeout, strict=args.strict)
    except ValueError as exc:
        print(f"check: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else None
    with contextlib.ExitStack() as stack:
        if out is not None:  # before any check runs: a file there, or an unwritable folder, is one line
            try:
                check_writable(out, ("report.json", "report.md"))
                stack.enter_context(DirectoryLock(out, "check"))
            except OutputDirError as exc:
                print(f"check: --out: {exc}", file=sys.stderr)
                return 2
        stack.enter_context(raise_on_signals())
        try:
            report = check_fmus(args.fmus, opts, only)
        except OptionsError as exc:
            print(f"check: {exc}", file=sys.stderr)
            return 2
        except ValueError as exc:
            print(f"check: {exc}", file=sys.stderr)
            return 2
        except Interrupted as exc:
            report = getattr(exc, "report", None)
            if out is not None and report is not None:
                pj, pm = write_reports(report, out)
                print(f"check: interrupted by {exc.reason}; the finished checks are in {pj}, {pm} (marked "
                      f"interrupted)", file=sys.stderr)
            else:
                print(f"check: interrupted by {exc.reason}", file=sys.stderr)
            return exc.status
        print(table(report))
        if out is not None:
            pj, pm = write_reports(report, out)
            print(f"written: {pj}, {pm}")
    return report.exit_status
