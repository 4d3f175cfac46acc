"""``python -m cosim run``: co-simulate one scenario and write its results, summary and figures."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..build import paths
from ..outputs import RUN_FILES, failure_record, is_project_system, write_outputs
from ..usage import load_args, path_name, seconds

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
    r.add_argument("scenario", nargs="?", default="paper",
                   help="built-in name, TOML file, SSP archive or OspSystemStructure.xml (default: paper)")
    r.add_argument("--stop-time", type=float)
    r.add_argument("--step", type=float)
    r.add_argument("--algorithm", choices=("jacobi", "gauss-seidel", "gauss-seidel-iterative"))
    r.add_argument("--set", action="append", metavar="COMP.PARAM=VALUE", help="override a parameter (repeatable)")
    r.add_argument("--out", help="output directory (default: <home>/runs/<name>)")
    r.add_argument("--call-timeout", type=seconds, metavar="S",
                   help="fail the run when one FMI call takes longer than S seconds (default: no limit)")
    r.add_argument("--in-process", action="store_true",
                   help="run the FMUs in this process, not in a supervised child: slightly faster, but a crash "
                        "or hang of an FMU's native code loses the run (README, 'Off the happy path')")


def main(args: argparse.Namespace) -> int:
    """Run the scenario; 0 done, 1 failed run, 130/143 interrupted."""
    from ..build import ensure_built
    from ..engine.io import DirectoryLock, check_writable
    from ..analysis.roles import roles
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
        if any(c.is_bare for c in system.components) or roles(system):  # the project's FMUs
            ensure_built()
        try:
            result = run(system, out_dir=out, progress=bar, halt=halt, finished=finish,
                         supervise=not args.in_process, call_timeout=args.call_timeout)
        except CosimError as exc:
            bar.close()
            print(f"cosim: run failed: {exc}", file=sys.stderr)
            if exc.result is not None:
                s = write_outputs(exc.result, system, out, failure=failure_record(exc))
                print(f"cosim: the {len(exc.result.data)} rows recorded up to the failure are in {out}; "
                      f"{written_line(out, s)} (summary.json with the failure)", file=sys.stderr)
            return 1
        summary = written.get("summary") or write_outputs(result, system, out)
    if result.interrupted:
        c = result.in_call
        inside = f" while {c['component']} was inside {c['call']} (it did not return; stopped)" if c else ""
        print(f"cosim: interrupted by {result.interrupted} at t = {result.time_reached:.6g} s{inside}; the "
              f"{len(result.data)} rows recorded so far are in {out} (summary.json marks the run as "
              f"interrupted); {written_line(out, summary)}", file=sys.stderr)
        return EXIT_STATUS.get(result.interrupted, 1)
    us = result.wall_time / result.steps * 1e6 if result.steps else 0.0
    rtf = result.steps * system.step / result.wall_time if result.wall_time > 0 else 0.0
    print(f"{system.name}: {result.steps} steps of {system.step:g} s ({system.algorithm}) in "
          f"{result.wall_time:.1f} s, {rtf:.1f}x real time, {us:.1f} us per macro-step")
    if not is_project_system(system):
        _print_generic(summary)
    else:
        ss = summary.get("steady_state", {})
        if summary.get("funnel"):
            peaks = ", ".join(f"{k}: {v['peak_abs_xi']:.3f}" for k, v in summary["funnel"].items())
            print(f"  funnel held: {summary['funnel_held']} (violations: {summary['violations']}); "
                  f"peak |xi|: {peaks}")
        if "e_d_min" in ss:
            print(f"  steady state (t >= {ss['from_time']:.1f} s): e_d in [{ss['e_d_min']:.4f}, "
                  f"{ss['e_d_max']:.4f}] m, max|e_o| = {ss['abs_e_o_max']:.2e}, max|e_t| = "
                  f"{ss['abs_e_t_max']:.2e}; paper specs met: {ss['meets_paper_specs']}")
    print(f"  {written_line(out, summary)}")
    return 0


def written_line(out: Path, summary: dict) -> str:
    """``written: DIR/results.csv, system.toml, summary.json, <the figures written>``."""
    from ..engine.master import OUTPUT_FILES

    names = list(OUTPUT_FILES) + ["summary.json"] + list(summary.get("figures", [])) + list(summary.get("files", []))
    return f"written: {out}/{names[0]}, " + ", ".join(names[1:])


def _print_generic(summary: dict) -> None:
    comps = ", ".join(f"{n} ({c.get('model_name', '?')}, FMI {c.get('fmi_version', '?')}): {c['status']}"
                      for n, c in summary["components"].items())
    print(f"  t = {summary['time_reached']:.6g} s of {summary['stop_time']:g} s reached; {comps}")
    if summary.get("ended"):
        e = summary["ended"]
        print(f"  {e['component']} ended the simulation at t = {e['time']:.6g} s (its last successful time); the "
              f"results are complete up to t = {e['time_reached']:.6g} s")
    print(f"  {len(summary['variables'])} recorded variables ({summary['samples']} samples each): "
          f"minimum, maximum and final value of each in summary.json")
