"""Command line of the co-simulation: ``python -m cosim`` or ``auv-cosim``.

    python -m cosim run [SCENARIO|FILE.toml] [--stop-time T] [--step H]
                        [--algorithm jacobi|gauss-seidel] [--set comp.param=value ...]
                        [--out DIR]
    python -m cosim list
    python -m cosim info FMU
    python -m cosim export SCENARIO --format ssp|osp|container --out DIR [--algorithm A] [--set ...]
    python -m cosim verify [SCENARIO] [--stop-time T] [--out DIR]
    python -m cosim campaign [NAME|SCENARIO] [--spec FILE.toml] [--runs N] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

from . import scenarios
from . import paths

SCENARIOS = scenarios.DIR


def scenario_path(name: str) -> Path:
    """A built-in scenario name (``paper``) or a path to a TOML file; exits with the reason if neither."""
    try:
        return scenarios.scenario_path(name)
    except FileNotFoundError as exc:
        raise SystemExit(f"cosim: {exc}") from None


def _parse_sets(items) -> dict:
    out = {}
    for item in items or ():
        if "=" not in item:
            raise SystemExit(f"cosim: --set {item!r} must look like component.parameter=value")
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


def load(args) -> "System":  # noqa: F821
    from .engine.system import apply_overrides

    system = scenarios.load(args.scenario)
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


def controller_params(system) -> dict:
    """Parameters of the first PpcController component (for funnels and specs)."""
    for c in system.components:
        if Path(str(c.fmu)).stem == "PpcController":
            return c.name, dict(c.parameters)
    return "controller", {}


def write_outputs(result, system, out: Path, error: str | None = None) -> dict:
    """summary.json, trajectory.png and errors.png for a (possibly partial) result."""
    from .analysis import settling_time, summarize
    from .plots import errors_figure, trajectory_figure
    from auvppc.control import PpcParams

    cname, cp = controller_params(system)
    extra = {"scenario": system.name, "algorithm": system.algorithm, "step": system.step,
             "stop_time": system.stop_time}
    if error:
        extra["error"] = error
    summary = summarize(result.data, cp, controller=cname, wall_time=result.wall_time,
                        steps=result.steps, extra=extra)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if len(result.data) > 1:
        names = result.data.dtype.names
        comp = {Path(str(c.fmu)).stem: c.name for c in system.components}
        plant = comp.get("AuvPlant", comp.get("Remus100Plant", "plant"))
        ref, dist = comp.get("ReferenceTrajectory", "reference"), comp.get("OceanDisturbance", "disturbance")
        if f"{plant}.pose.x" in names and f"{ref}.ref.x" in names:
            trajectory_figure(result.data, out / "trajectory.png", title=f"{system.name}: trajectory",
                              plant=plant, reference=ref, disturbance=dist)
        if f"{cname}.err.e_d" in names:
            P = PpcParams(**{k: v for k, v in cp.items() if k != "strict"})
            errors_figure(result.data, out / "errors.png", cp, steady_from=settling_time(P),
                          controller=cname, title=f"{system.name}: tracking errors and funnels")
        alloc = next((c for c in system.components if Path(str(c.fmu)).stem == "WrenchAllocator"), None)
        if alloc is not None and f"{alloc.name}.cmd.n" in names:  # actuator loop: commands vs limits
            from .plots import actuator_figure
            actuator_figure(result.data, out / "actuators.png", limits=alloc.parameters, controller=cname,
                            allocator=alloc.name, plant=comp.get("Remus100Plant", "plant"),
                            title=f"{system.name}: demanded vs achieved wrench, commands vs limits")
    return summary


def cmd_run(args) -> int:
    from .build import ensure_built
    from .engine.master import CosimError, run

    ensure_built()
    system = load(args)
    out = Path(args.out) if args.out else paths.home() / "runs" / system.name
    out.mkdir(parents=True, exist_ok=True)
    show = sys.stderr.isatty() and not os.environ.get("CI")
    bar = Progress(system.stop_time, show)
    try:
        result = run(system, out_dir=out, progress=bar)
    except CosimError as exc:
        bar.close()
        print(f"cosim: run failed: {exc}", file=sys.stderr)
        if getattr(exc, "result", None) is not None:
            write_outputs(exc.result, system, out, error=str(exc))
            print(f"cosim: partial results written to {out}", file=sys.stderr)
        return 1
    bar.close()
    summary = write_outputs(result, system, out)
    ss = summary.get("steady_state", {})
    peaks = ", ".join(f"{k}: {v['peak_abs_xi']:.3f}" for k, v in summary["funnel"].items())
    print(f"{system.name}: {result.steps} steps of {system.step:g} s ({system.algorithm}) in "
          f"{result.wall_time:.1f} s, {summary.get('real_time_factor', 0):.1f}x real time")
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


def cmd_info(args) -> int:
    from fmpy import read_model_description

    path = Path(args.fmu)
    if not path.exists():
        cand = paths.fmu_dir() / f"{args.fmu}.fmu"
        if not cand.exists():
            from .build import MODELS, ensure_built
            if args.fmu in MODELS:
                ensure_built()
        path = cand
    if not path.exists():
        raise SystemExit(f"cosim: no FMU {args.fmu!r} (a path, or one of the built models)")
    md = read_model_description(str(path))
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
    from .project import export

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
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "home", None):
        os.environ[paths.ENV_HOME] = str(Path(args.home).expanduser().resolve())
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    return args.func(args)
