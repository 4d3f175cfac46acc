#!/usr/bin/env python
"""Build the four FMUs into artifacts/fmus/ (or --dest) and validate them.

    python build_fmus.py [--dest DIR] [--force]

Unchanged sources (same SHA-256) are not rebuilt.  Exit status 1 lists the
fmpy validation problems of any FMU that fails.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent / "fmu_sources"))

from cosim.build import BuildError, build_all
from cosim.build.paths import fmu_dir  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dest", type=Path, default=fmu_dir(), help="output directory (default: %(default)s)")
    ap.add_argument("--force", action="store_true", help="rebuild even if the sources are unchanged")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        reports = build_all(args.dest, force=args.force)
    except BuildError as exc:
        print(f"build_fmus: {exc}", file=sys.stderr)
        return 1
    for r in reports:
        state = f"built in {r.seconds:.2f} s" if r.built else "up to date, skipped"
        print(f"{r.path}: {state}, fmpy validation clean")
    print(f"total {time.perf_counter() - t0:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
