"""Command line of the co-simulation: ``python -m cosim`` or ``auv-cosim``.

    python -m cosim run [SCENARIO|FILE.toml] [--stop-time T] [--step H]
                        [--algorithm jacobi|gauss-seidel] [--set comp.param=value ...]
                        [--out DIR]
    python -m cosim list
    python -m cosim info FMU
    python -m cosim export SCENARIO --format ssp|osp|container --out DIR [--algorithm A] [--set ...]
    python -m cosim verify [SCENARIO] [--stop-time T] [--out DIR]
    python -m cosim campaign [NAME|SCENARIO] [--spec FILE.toml] [--runs N] [--workers 2] [--out DIR]
    python -m cosim compare SCENARIO [--controllers ppc,los-pid] [--stop-time T] [--out DIR]
                            [--plants nominal|perturbed] [--workers N]
    python -m cosim check FMU [FMU ...] [--out DIR] [--only CHECK,...] [--stop-time T] [--step H]
                          [--inputs FILE.csv] [--ref FILE.csv]
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from . import scenarios
from .build import paths

SCENARIOS = scenarios.DIR


class UsageError(ValueError):
    """A mistake on the command line (exit status 2, one line, no traceback)."""


def scenario_path(name: str) -> Path:
    """A built-in scenario name (``paper``) or a path to a TOML file."""
    try:
        return scenarios.scenario_path(name)
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None


def _parse_sets(items) -> dict:
    out = {}
    for item in items or ():
        if "=" not in item:
            raise UsageError(f"--set {item!r} must look like component.parameter=value")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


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


def load(args):
    from .engine.system import apply_overrides

    system = scenarios.load(scenario_path(args.scenario))
    over = _parse_sets(getattr(args, "set", None))
    if getattr(args, "stop_time", None) is not None:
        over["system.stop_time"] = args.stop_time
    if getattr(args, "step", None) is not None:
        over["system.step"] = args.step
    if getattr(args, "algorithm", None):
        over["system.algorithm"] = args.algorithm
    if over:
        system = apply_overrides(system, over)
    return system


#: Files ``run`` writes into its output directory.
RUN_FILES = ("results.csv", "system.toml", "summary.json", "trajectory.png", "errors.png", "actuators.png")


def failure_record(exc) -> dict:
    """The ``failure`` entry of ``summary.json`` for a :class:`CosimError`."""
    from .engine.errors import status_name

    msgs = [str(m) for m in exc.messages[-10:]]
    return {"component": exc.component, "call": exc.call, "time": exc.time,
            "status": status_name(exc.status), "detail": exc.detail or None, "messages": msgs,
            "message": str(exc), **({"crash": exc.crash} if getattr(exc, "crash", None) else {})}


def write_outputs(result, system, out: Path, failure: dict | None = None) -> dict:
    """summary.json, trajectory.png and errors.png for a (possibly partial, possibly empty) result,
    each written atomically."""
    from .analysis.metrics import settling_time, summarize, write_json
    from .engine.io import atomic_path
    from .analysis.plots import errors_figure, trajectory_figure
    from auvppc.control import PpcParams

    from .analysis.roles import controller_params, roles

    cname, cp = controller_params(system)
    extra = {"scenario": system.name, "algorithm": system.algorithm, "step": system.step,
             "stop_time": system.stop_time, "time_reached": result.time_reached,
             "completed": failure is None and result.interrupted is None}
    if failure:
        extra["failure"] = failure
    if result.interrupted:
        extra["interrupted"] = {"reason": result.interrupted, "time_reached": result.time_reached,
                                "macro_steps": result.steps, "in_call": result.in_call}
    summary = summarize(result.data, cp, controller=cname, wall_time=result.wall_time,
                        steps=result.steps, extra=extra)
    write_json(out / "summary.json", summary)
    if len(result.data) > 1:
        names = result.data.dtype.names
        found = roles(system)
        plant, ref, dist = (found.get(r, r) for r in ("plant", "reference", "disturbance"))
        if f"{plant}.pose.x" in names and f"{ref}.ref.x" in names:
            with atomic_path(out / "trajectory.png") as tmp:
                trajectory_figure(result.data, tmp, title=f"{system.name}: trajectory",
                                  plant=plant, reference=ref, disturbance=dist)
        if f"{cname}.err.e_d" in names:
            P = PpcParams(**{k: v for k, v in cp.items() if k != "strict"})
            with atomic_path(out / "errors.png") as tmp:
                errors_figure(result.data, tmp, cp, steady_from=settling_time(P),
                              controller=cname, title=f"{system.name}: tracking errors and funnels")
        alloc = system.component(found["allocator"]) if "allocator" in found else None
        if alloc is not None and f"{alloc.name}.cmd.n" in names:  # actuator loop: commands vs limits
            from .analysis.plots import actuator_figure
            with atomic_path(out / "actuators.png") as tmp:
                actuator_figure(result.data, tmp, limits=alloc.parameters, controller=cname,
                                allocator=alloc.name, plant=plant,
                                title=f"{system.name}: demanded vs achieved wrench, commands vs limits")
    return summary


def seconds(text: str) -> float:
    """An argparse type: a positive, finite number of seconds."""
    import math

    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds (e.g. 60)")
    return v


def cmd_run(args) -> int:
    from .build import ensure_built
    from .engine.io import DirectoryLock, check_writable
    from .engine.master import EXIT_STATUS, CosimError, Halt, run, stop_on_signals

    system = load(args)
    out = Path(args.out) if args.out else paths.home() / "runs" / system.name
    check_writable(out, RUN_FILES)
    show = sys.stderr.isatty() and not os.environ.get("CI")
    bar = Progress(system.stop_time, show)
    halt = Halt()
    # The lock and the signal handlers cover the run and every file it writes:
    # a second run to the same directory is refused, and an interrupt while
    # the files are written lets them finish (they are renamed into place).
    with DirectoryLock(out, f"cosim run {system.name}"), stop_on_signals(halt):
        ensure_built()
        try:
            result = run(system, out_dir=out, progress=bar, halt=halt, supervise=not args.in_process,
                         call_timeout=args.call_timeout)
        except CosimError as exc:
            bar.close()
            print(f"cosim: run failed: {exc}", file=sys.stderr)
            if exc.result is not None:
                write_outputs(exc.result, system, out, failure=failure_record(exc))
                print(f"cosim: the {len(exc.result.data)} rows recorded up to the failure, and summary.json "
                      f"with the failure, are in {out}", file=sys.stderr)
            return 1
        bar.close()
        summary = write_outputs(result, system, out)
    if result.interrupted:
        c = result.in_call
        inside = f" while {c['component']} was inside {c['call']} (it did not return; stopped)" if c else ""
        print(f"cosim: interrupted by {result.interrupted} at t = {result.time_reached:.6g} s{inside}; the "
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
    print(f"  written: {out}/results.csv, summary.json, trajectory.png, errors.png")
    return 0


def cmd_list(args) -> int:
    import tomllib

    for p in sorted(SCENARIOS.glob("*.toml")):
        first = ""
        for line in p.read_text().splitlines():
            if line.startswith("#") and line.strip("# "):
                first = line.strip("# ")
                break
        d = tomllib.loads(p.read_text())["system"]
        print(f"{p.stem:12s} {d['stop_time']:g} s at {d['step']:g} s, {d.get('algorithm', 'gauss-seidel')}: {first}")
    return 0


def read_fmu_description(path: Path):
    """The model description of the FMU at ``path``; a :class:`UsageError` naming the file if it is none."""
    from .engine.fmi import FmuUnreadable, read_description

    try:
        return read_description(path)
    except FmuUnreadable as exc:
        raise UsageError(str(exc)) from None


def cmd_info(args) -> int:
    path = Path(args.fmu)
    if not path.exists():
        cand = paths.fmu_dir() / f"{args.fmu}.fmu"
        if not cand.exists():
            from .build import MODELS, ensure_built
            if args.fmu in MODELS:
                ensure_built()
        path = cand
    if not path.exists():
        raise UsageError(f"no FMU {args.fmu!r}: give a path to an .fmu file, or one of the built models")
    if path.is_dir():
        raise UsageError(f"{path}: is a directory; give a path to an .fmu file")
    md = read_fmu_description(path)
    print(f"{md.modelName} {md.version or ''}: {md.description or ''}")
    print(f"  FMI {md.fmiVersion}, generated by {md.generationTool}")
    de = md.defaultExperiment
    if de:
        print(f"  default experiment: start {de.startTime}, stop {de.stopTime}, step {de.stepSize}")
    print(f"  {'name':22s} {'causality':10s} {'type':8s} {'unit':8s} {'start':>12s}  description")
    for v in md.modelVariables:
        print(f"  {v.name:22s} {v.causality:10s} {v.type:8s} {(v.unit or ''):8s} {str(v.start or ''):>12s}  "
              f"{v.description or ''}")
    return 0


def cmd_export(args) -> int:
    from .build.project import export

    over = _parse_sets(args.set)
    if args.algorithm:
        over["system.algorithm"] = args.algorithm
    paths = export(scenario_path(args.scenario), args.format, Path(args.out), overrides=over or None)
    for p in paths:
        print(p)
    return 0


def cmd_verify(args) -> int:
    from .verify import main as verify_main

    return verify_main(args)


def cmd_campaign(args) -> int:
    from .campaign import main as campaign_main

    return campaign_main(args)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m cosim", description="AUV prescribed performance co-simulation")
    ap.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    ap.add_argument("--home", metavar="DIR", help="root of built FMUs, runs, studies and campaigns (default: $AUV_COSIM_HOME, else artifacts/ in a checkout, else ~/.local/share/auv-ppc-cosim)")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario and write results and figures")
    r.add_argument("scenario", nargs="?", default="paper", help="built-in name or TOML file (default: paper)")
    r.add_argument("--stop-time", type=float)
    r.add_argument("--step", type=float)
    r.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"))
    r.add_argument("--set", action="append", metavar="COMP.PARAM=VALUE", help="override a parameter (repeatable)")
    r.add_argument("--out", help="output directory (default: <home>/runs/<name>)")
    r.add_argument("--call-timeout", type=seconds, metavar="S",
                   help="fail the run when one FMI call takes longer than S seconds (default: no limit)")
    r.add_argument("--in-process", action="store_true",
                   help="run the FMUs in this process, not in a supervised child: slightly faster, but a crash "
                        "or hang of an FMU's native code loses the run (README, 'Off the happy path')")
    r.set_defaults(func=cmd_run)
    sub.add_parser("list", help="list the built-in scenarios").set_defaults(func=cmd_list)
    i = sub.add_parser("info", help="show an FMU's variables with units")
    i.add_argument("fmu", help="path to an .fmu, or a built model name (AuvPlant, ...)")
    i.set_defaults(func=cmd_info)
    e = sub.add_parser("export", help="export a scenario as SSP, OSP or a single container FMU")
    e.add_argument("scenario")
    e.add_argument("--format", choices=("ssp", "osp", "container"), required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"))
    e.add_argument("--set", action="append", metavar="COMP.PARAM=VALUE", help="override a parameter (repeatable)")
    e.set_defaults(func=cmd_export)
    v = sub.add_parser("verify", help="convergence and step-limit studies against the continuous reference")
    v.add_argument("scenario", nargs="?", default="paper")
    v.add_argument("--stop-time", type=float)
    v.add_argument("--out", help="output directory (default: <home>/verification)")
    v.add_argument("--quick", action="store_true", help="a reduced study for smoke tests")
    v.set_defaults(func=cmd_verify)
    from .campaign import add_arguments as campaign_arguments

    c = sub.add_parser("campaign", help="robustness campaign over perturbed parameters (docs/campaigns.md)")
    campaign_arguments(c)
    c.set_defaults(func=cmd_campaign)
    from .compare import cli as compare_cli

    m = sub.add_parser("compare", help="the same scenario with each controller in the controller's place "
                                       "(docs/baseline.md)")
    compare_cli.add_arguments(m)
    m.set_defaults(func=compare_cli.main)
    from .engine.check import cli as check_cli

    k = sub.add_parser("check", help="FMI 2.0 co-simulation compliance checklist on any FMU (docs/check.md)")
    check_cli.add_arguments(k, default_out=str(paths.home() / "checks"))
    k.set_defaults(func=check_cli.main)
    return ap


def _user_errors() -> tuple[type, ...]:
    """Exceptions that are the user's to fix: one line, exit status 2, no traceback."""
    from .engine.errors import SystemDescriptionError
    from .engine.io import OutputDirError

    errors: list[type] = [UsageError, SystemDescriptionError, OutputDirError, FileNotFoundError]
    try:
        from .campaign import CampaignSpecError

        errors.append(CampaignSpecError)
    except ImportError:  # pragma: no cover
        pass
    return tuple(errors)


def main(argv=None) -> int:
    """Run a command; return its exit status (0 ok, 1 failed run, 2 user error, 130/143 interrupted).

    A user error (scenario, TOML, ``--set``, FMU file, output directory) is
    printed as one line with its location and gives status 2; anything else
    is a bug and keeps its traceback.
    """
    args = build_parser().parse_args(argv)
    if getattr(args, "home", None):
        os.environ[paths.ENV_HOME] = str(Path(args.home).expanduser().resolve())
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except _user_errors() as exc:
        text = str(exc)
        if isinstance(exc, FileNotFoundError) and exc.filename:
            text = f"{exc.filename}: {exc.strerror or 'no such file'}"
        print(f"cosim {args.command}: {text}", file=sys.stderr)
        return 2


def entry() -> None:
    """The console script and ``python -m cosim``: :func:`main`, then exit without the
    interpreter's finalizers (:func:`cosim.engine.fmi.hard_exit`)."""
    from .engine.fmi import hard_exit

    hard_exit(main())
