"""``python -m cosim run``: co-simulate one scenario and write its results, summary and figures."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..build import paths
from ..outputs import RUN_FILES, failure_record, write_outputs
from ..usage import load_args, path_name

HELP = "run a scenario and write results and figures"


class Progress:
    """A one-line progress bar on a terminal; silent in CI or when piped."""

    def __init__(self, stop: float, enabled: bool):
        self.stop = stop
        self.enabled = enabled

    def __call__(self, t_sim: float, t_wall: float) -> None:
        if not self.enabled:
            return
        frac = min(1.0, t_sim / self.stop) if self.stop > 0 else 1.0
        bar = "#" * int(30 * frac)
        rtf = t_sim / t_wall if t_wall > 0 else 0.0
        sys.stderr.write(f"\r[{bar:<30}] t = {t_sim:8.2f} / {self.stop:g} s   {rtf:6.1f}x real time")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def add_arguments(r: argparse.ArgumentParser) -> None:
    """Options of ``run``."""
    r.add_argument("scenario", nargs="?", default="paper", help="built-in name or TOML file (default: paper)")
    r.add_argument("--stop-time", type=float)
    r.add_argument("--step", type=float)
    r.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"))
    r.add_argument("--set", action="append", metavar="COMP.PARAM=VALUE", help="override a parameter (repeatable)")
    r.add_argument("--out", help="output directory (default: <home>/runs/<name>)")


def main(args: argparse.Namespace) -> int:
    """Run the scenario; 0 done, 1 failed run, 130/143 interrupted."""
    from ..build import ensure_built
    from ..engine.io import DirectoryLock, check_writable
    from ..engine.master import EXIT_STATUS, CosimError, Halt, run, stop_on_signals

    system = load_args(args)
    out = Path(args.out) if args.out else paths.home() / "runs" / path_name("system.name", system.name)
    check_writable(out, RUN_FILES)
    show = sys.stderr.isatty() and not os.environ.get("CI")
    bar = Progress(system.stop_time, show)
    halt = Halt()
    written: dict = {}

    def finish(result) -> None:  # before teardown: an FMU that dies in fmi2FreeInstance costs no file
        bar.close()
        written["summary"] = write_outputs(result, system, out)

    # The lock and the signal handlers cover the run and every file it writes:
    # a second run to the same directory is refused, and an interrupt while
    # the files are written lets them finish (they are renamed into place).
    with DirectoryLock(out, f"cosim run {system.name}"), stop_on_signals(halt):
        ensure_built()
        try:
            result = run(system, out_dir=out, progress=bar, halt=halt, finished=finish)
        except CosimError as exc:
            bar.close()
            print(f"cosim: run failed: {exc}", file=sys.stderr)
            if exc.result is not None:
                write_outputs(exc.result, system, out, failure=failure_record(exc))
                print(f"cosim: the {len(exc.result.data)} rows recorded up to the failure, and summary.json "
                      f"with the failure, are in {out}", file=sys.stderr)
            return 1
        summary = written.get("summary") or write_outputs(result, system, out)
    if result.interrupted:
        print(f"cosim: interrupted by {result.interrupted} at t = {result.time_reached:.6g} s; the "
              f"{len(result.data)} rows recorded so far are in {out} (summary.json marks the run as "
              f"interrupted)", file=sys.stderr)
        return EXIT_STATUS.get(result.interrupted, 1)
    ss = summary.get("steady_state", {})
    peaks = ", ".join(f"{k}: {v['peak_abs_xi']:.3f}" for k, v in summary["funnel"].items())
    print(f"{system.name}: {result.steps} steps of {system.step:g} s ({system.algorithm}) in "
          f"{result.wall_time:.1f} s, {summary.get('real_time_factor', 0):.1f}x real time, "
          f"{summary.get('us_per_macro_step', 0):.1f} us per macro-step")
    print(f"  funnel held: {summary['funnel_held']} (violations: {summary['violations']}); peak |xi|: {peaks}")
    if "e_d_min" in ss:
        print(f"  steady state (t >= {ss['from_time']:.1f} s): e_d in [{ss['e_d_min']:.4f}, {ss['e_d_max']:.4f}] m, "
              f"max|e_o| = {ss['abs_e_o_max']:.2e}, max|e_t| = {ss['abs_e_t_max']:.2e}; "
              f"paper specs met: {ss['meets_paper_specs']}")
    print(f"  written: {out}/results.csv, summary.json, " + ", ".join(summary.get("figures", [])))
    return 0
