"""``python -m cosim compare``: the arguments and the command (wired by :mod:`cosim.cli.compare`).

    python -m cosim compare SCENARIO [--controllers ppc,los-pid] [--stop-time T]
                            [--set comp.param=value ...] [--out DIR]
                            [--plants nominal|perturbed] [--workers N] [--model-error E]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "main", "parse_controllers"]


def parse_controllers(text: str) -> list[str]:
    """``"ppc,los-pid"`` -> ``["ppc", "los-pid"]``; ValueError naming the known keys."""
    from .swap import CONTROLLERS

    keys = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in keys if k not in CONTROLLERS]
    if bad or not keys:
        raise ValueError(f"--controllers {text!r}: unknown {bad or 'empty list'}; choose from "
                         f"{', '.join(CONTROLLERS)} (comma-separated)")
    if len(set(keys)) != len(keys):
        raise ValueError(f"--controllers {text!r}: a controller is named twice")
    return keys


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``compare``."""
    p.add_argument("scenario", help="built-in name (paper, remus100-fins, ...) or TOML file")
    p.add_argument("--controllers", default="ppc,los-pid",
                   help="comma-separated controllers to put in the controller's place (default: ppc,los-pid)")
    p.add_argument("--stop-time", type=float, help="shorter (or longer) horizon [s]")
    p.add_argument("--set", action="append", metavar="COMP.PARAM=VALUE",
                   help="override a parameter of the scenario (repeatable); a parameter of the scenario's "
                        "controller is dropped for a controller that does not declare it")
    p.add_argument("--out", help="output directory (default: <home>/comparisons/<scenario>)")
    p.add_argument("--plants", choices=("nominal", "perturbed"), default="nominal",
                   help="nominal: the scenario as it is; perturbed: the slender plants with masses and "
                        "dampings x0.5 and x2 (plants.json, plants.md)")
    p.add_argument("--workers", type=int, default=2, help="worker processes for --plants perturbed (default 2)")
    p.add_argument("--model-error", type=float, default=0.0, metavar="E",
                   help="relative error of the nominal model LOS-PID's tuning rule uses: every mass and "
                        "damping x(1 + E) (default 0; 0.2 tunes LOS-PID on a 20 %% heavier, 20 %% more damped "
                        "vehicle)")


def main(args: argparse.Namespace) -> int:
    """Run the comparison; 0 if every controller's run completed, 1 otherwise (the files are written)."""
    from ..analysis.metrics import write_json
    from ..build import ensure_built
    from ..usage import UsageError, load_args, parse_sets, path_name, scenario_path
    from ..engine.io import DirectoryLock, check_writable, write_text
    from ..build.paths import home
    from ..engine.master import EXIT_STATUS, Halt, stop_on_signals
    from .runner import COMPARISON_FILES, compare

    try:
        controllers = parse_controllers(args.controllers)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    import math

    if not (math.isfinite(args.model_error) and args.model_error > -1.0):
        raise UsageError(f"--model-error {args.model_error!r}: must be a number > -1 (0.2: masses and "
                         f"dampings x1.2)")
    err = args.model_error
    perturbed = args.plants == "perturbed"
    name = path_name("scenario", scenario_path(args.scenario).stem)
    stem = f"{name}-plants" if perturbed else name
    if err:
        stem += f"-model-error-{err:g}"
    out = Path(args.out) if args.out else home() / "comparisons" / stem
    files = ("plants.json", "plants.md") if perturbed else COMPARISON_FILES
    check_writable(out, files)
    halt = Halt()
    with DirectoryLock(out, f"cosim compare {name}"), stop_on_signals(halt):
        ensure_built()
        if perturbed:
            from .plants import markdown, study

            try:
                rec = study(scenario_path(args.scenario), controllers, stop_time=args.stop_time,
                            workers=args.workers, overrides=parse_sets(args.set), model_error=err)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
            write_json(out / "plants.json", rec)
            write_text(out / "plants.md", markdown(rec))
            for k in controllers:
                rs = [r for r in rec["rows"] if r["controller"] == k]
                print(f"{k}: funnel held on {sum(1 for r in rs if r.get('held'))} of {len(rs)} plants, "
                      f"completed {sum(1 for r in rs if r.get('completed'))}")
            print(f"  written: {out}/plants.json, plants.md ({rec['wall_time_s']:.0f} s)")
            return 0
        system = load_args(args)
        try:
            rec = compare(system, controllers, out, model_error=err, halt=halt)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        from ..report import report_beside

        page = report_beside(out)  # a warning, never a failed comparison
    if rec.get("interrupted"):
        i = rec["interrupted"]
        print(f"cosim compare: interrupted by {i['reason']}" + (f" during {i['controller']}" if i["controller"] else "")
              + (f"; not run: {', '.join(i['not_run'])}" if i["not_run"] else "")
              + f"; what ran is in {out} (comparison.json marks it interrupted)", file=sys.stderr)
        return EXIT_STATUS.get(i["reason"], 1)
    ok = True
    for k, c in rec["controllers"].items():
        m = c["metrics"]
        ok = ok and c["completed"]
        if not m.get("samples"):
            print(f"{k}: no rows: {c['failure']['message'] if c['failure'] else ''}", file=sys.stderr)
            continue
        e = m["errors"]["e_d"]
        state = "completed" if c["completed"] else f"FAILED at t = {c['failure']['time']:.6g} s"
        rms = "-" if e["rms_ss"] is None else f"{e['rms_ss']:.4f}"
        print(f"{k} ({c['model']}): {state}; funnel held: {m['funnel']['held']} "
              f"(exits d, o, t: {', '.join(str(v) for v in m['funnel']['exits'].values())}); "
              f"steady-state e_d RMS {rms} m; int |X| dt {m['effort']['X']['int_abs']:.4g} N s")
    print(f"  written: {out}/comparison.json, comparison.md, compare_errors.png, compare_effort.png, "
          f"{'report.html ' if page else ''}"
          f"and {', '.join(controllers)}/results.csv")
    return 0 if ok else 1
