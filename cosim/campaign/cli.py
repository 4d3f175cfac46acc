"""``python -m cosim campaign``: options and the command.  See docs/campaigns.md."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .report import _finite, _g, rebuild_reports
from .run import CampaignInterrupted, replay, run_campaign
from .spec import BUILTIN_SPECS, CampaignSpec, CampaignSpecError, _default_out, load_spec
from .store import CampaignStateError

__all__ = ["add_arguments", "main"]



def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m cosim campaign``."""
    parser.add_argument("scenario", nargs="?", default=None,
                        help="base scenario (built-in name or TOML file), overriding the spec's; or, without "
                             "--spec, a built-in campaign name (" + ", ".join(BUILTIN_SPECS) + ")")
    parser.add_argument("--spec", default=None,
                        help="campaign TOML file or built-in campaign name (default: model-uncertainty)")
    parser.add_argument("--runs", type=int, default=None, help="number of runs (lhs/random sampling)")
    parser.add_argument("--stop-time", type=float, default=None, help="stop time of every run [s]")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: the spec's, 2)")
    parser.add_argument("--seed", type=int, default=None, help="sampling seed (same seed, same rows)")
    parser.add_argument("--out", default=None, help="output directory (default: artifacts/campaigns/<name>)")
    parser.add_argument("--show-spec", action="store_true",
                        help="print the campaign spec as written (TOML, before --runs etc.) and exit")
    parser.add_argument("--report-only", action="store_true",
                        help="rebuild summary.json, campaign.md and the figures from the rows in the output "
                             "directory, without running (same spec options as the run; missing runs are named)")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted campaign in --out: check its manifest, run the missing runs")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a previous campaign in a non-empty --out")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run on a dask.distributed cluster: a scheduler address (tcp://host:8786) or 'local' "
                             "(a LocalCluster of --workers processes)")
    parser.add_argument("--replay", metavar="RUN", type=int, default=None,
                        help="re-simulate run RUN of the campaign in --out alone, with its full recording and "
                             "figures (in <out>/replay-RUN/), and compare its figures with its row")


def _spec_from_args(args) -> CampaignSpec:
    name = args.spec
    scenario = args.scenario
    if name is None and scenario in BUILTIN_SPECS:
        name, scenario = scenario, None
    spec = load_spec(name or "model-uncertainty")
    changes: dict[str, Any] = {}
    if scenario is not None:
        changes["scenario"] = scenario
        changes["base_dir"] = None
    if args.runs is not None:
        if spec.sampling == "grid":
            raise CampaignSpecError([f"--runs {args.runs}: the campaign {spec.name!r} is a grid of "
                                     f"{spec.n_runs} points; --runs applies to lhs/random sampling"])
        changes["runs"] = args.runs
    if args.stop_time is not None:
        changes["stop_time"] = args.stop_time
    if args.workers is not None:
        changes["workers"] = args.workers
    if args.seed is not None:
        changes["seed"] = args.seed
    spec = spec.replace(**changes) if changes else spec
    if spec.workers < 1 or (spec.runs is not None and spec.runs < 1):
        raise CampaignSpecError(["--workers and --runs must be >= 1"])
    return spec


def _replay_spec(args: argparse.Namespace, out: Path) -> CampaignSpec:
    """The spec of the campaign in ``out`` for ``--replay``: rebuilt from its manifest;
    any option given must agree with it (a replay of another sample is no replay)."""
    from .run import _manifest, _read_manifest
    from .store import MANIFEST, manifest_differences

    if not (out / MANIFEST).exists():
        return _spec_from_args(args)
    ms = _read_manifest(out)["spec"]
    given = [o for o, v in (("--spec", args.spec), ("--runs", args.runs), ("--seed", args.seed),
                            ("--stop-time", args.stop_time), ("scenario", args.scenario)) if v is not None]
    if given:
        spec = _spec_from_args(args)
    elif ms.get("name") in BUILTIN_SPECS:
        spec = load_spec(ms["name"])
        changes: dict[str, Any] = {"seed": ms.get("seed"), "stop_time": ms.get("stop_time")}
        if spec.sampling != "grid":
            changes["runs"] = ms.get("runs")
        if ms.get("scenario") != spec.scenario:
            changes.update(scenario=ms.get("scenario"), base_dir=None)
        spec = spec.replace(**changes)
    else:
        raise CampaignStateError(f"{out / MANIFEST}: the campaign {ms.get('name')!r} came from a spec file; "
                                 f"give it with --spec FILE (and the options it ran with)")
    diff = manifest_differences(ms, _manifest(spec, {})["spec"])
    if diff:
        raise CampaignStateError(f"--replay: {', '.join(given) or 'the spec'} differ(s) from the campaign in {out} "
                                 f"({MANIFEST}):\n  " + "\n  ".join(diff)
                                 + "\n  (replay reads the manifest: drop these options, or give the ones it ran with)")
    return spec


def main(args: argparse.Namespace) -> int:
    """``python -m cosim campaign``: run a campaign, print a line per run and the summary."""
    import sys

    from ..engine.io import DirectoryLock

    try:
        if getattr(args, "replay", None) is not None:
            out = Path(args.out) if args.out else _default_out() / _spec_from_args(args).name
            spec = _replay_spec(args, out)
            with DirectoryLock(out, f"cosim campaign --replay {args.replay}"):
                rep = replay(spec, out, args.replay)
            print(f"replay of run {rep.run}: {rep.row.get('outcome')}, peak |xi| = {_g(rep.row.get('peak_max'), '.6g')}"
                  f" -> {rep.out_dir}")
            if rep.campaign_row is None:
                print("no campaign row for this run yet: nothing to compare")
            elif rep.differences:
                print("DIFFERS from the campaign row:\n  " + "\n  ".join(rep.differences))
                return 1
            else:
                print("figures of merit bitwise equal to the campaign row (timing columns excluded)")
            return 0
        spec = _spec_from_args(args)
        if getattr(args, "show_spec", False):
            name = args.spec or (args.scenario if args.scenario in BUILTIN_SPECS else "model-uncertainty")
            text = BUILTIN_SPECS.get(name)
            print(text if text is not None else Path(name).read_text(encoding="utf-8"), end="")
            return 0
        out = Path(args.out) if args.out else _default_out() / spec.name
        if getattr(args, "report_only", False):
            if not any((out / n).exists() for n in ("rows", "campaign.parquet", "campaign.csv")):
                print(f"cosim campaign: --report-only: no rows in {out}", file=sys.stderr)
                return 2
            with DirectoryLock(out, f"cosim campaign --report-only {spec.name}"):
                written = rebuild_reports(spec, out)
                from ..report import report_beside

                page = report_beside(out)
            print("written: " + ", ".join(str(p) for p in written + ([page] if page else [])))
            return 0

        def progress(row, done, total):
            peak = row.get("peak_max")
            ex = f", first exit t = {row['first_exit_t']:.3f} s ({row['first_exit_channels']})" \
                if _finite(row.get("first_exit_t")) else ""
            print(f"[{done:3d}/{total}] run {row['run']:3d}: {row['outcome']:<11s} peak |xi| = "
                  f"{_g(peak, '.4g')} ({row.get('worst_channel') or '-'}){ex}, {_g(row.get('wall_s'), '.1f')} s",
                  flush=True)

        print(f"campaign {spec.name}: {spec.n_runs} runs of {spec.scenario} ({spec.sampling}, seed {spec.seed}), "
              f"{spec.workers} worker(s) -> {out}", flush=True)
        res = run_campaign(spec, out, progress=progress, resume=args.resume, overwrite=args.overwrite,
                           dask=args.dask)
        from ..report import report_beside

        page = report_beside(out)  # a warning, never a failed campaign
    except (CampaignSpecError, CampaignStateError) as exc:
        print(f"cosim campaign: {exc}", file=sys.stderr)
        return 2
    except CampaignInterrupted as exc:
        print(f"cosim campaign: interrupted (signal {exc.signum}): {exc.kept} of {exc.total} rows kept in {out}; "
              f"continue with the same command and --resume", file=sys.stderr)
        return 128 + int(exc.signum)
    s = res.summary
    print(f"done in {s['wall_time_s']:.1f} s: " + ", ".join(f"{k} {v}" for k, v in s["outcomes"].items() if v)
          + f"; pass rate {s['pass_rate_all']:.1%}")
    print("written: " + ", ".join(str(p) for p in list(res.files) + ([page] if page else [])))
    return 0
