"""Rerunnable: the README's screenshots of the three report pages, ``docs/report-run.png``,
``docs/report-comparison.png`` and ``docs/report-campaign.png``.

    python scripts/report_screenshots.py [--work DIR] [--reuse] [--only run|comparison|campaign]

Runs ``python -m cosim run paper --stop-time 20``, ``compare paper --stop-time 20`` and
``campaign robustness --runs 20 --stop-time 5`` into a work folder (a temporary one unless
``--work``), opens each ``report.html`` in Debian's chromium (playwright, its executable path, no
network), screenshots the top of the page at 1200 x 900 and writes it as a palette PNG (Pillow,
which matplotlib brings) so that each stays under about 150 KB.  Prints each page's size and the
time from navigation to the plots drawn.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
COMMANDS = {
    "run": ["run", "paper", "--stop-time", "20"],
    "comparison": ["compare", "paper", "--stop-time", "20"],
    "campaign": ["campaign", "robustness", "--runs", "20", "--stop-time", "5"],
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", help="work folder (default: a temporary one)")
    ap.add_argument("--only", choices=tuple(COMMANDS), action="append", help="only these pages")
    ap.add_argument("--reuse", action="store_true",
                    help="a folder of --work that holds outputs already is not run again: its report is rewritten")
    args = ap.parse_args(argv)
    from PIL import Image
    from playwright.sync_api import sync_playwright

    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="report-shots-"))
    work.mkdir(parents=True, exist_ok=True)
    pages = {}
    for kind in args.only or COMMANDS:
        out = work / kind
        if args.reuse and (out / "report.html").exists():
            subprocess.run([sys.executable, "-m", "cosim", "report", str(out)], check=True, cwd=ROOT)
            pages[kind] = out / "report.html"
            continue
        cmd = [sys.executable, "-m", "cosim", *COMMANDS[kind], "--out", str(out)]
        if kind == "campaign" and out.exists():
            cmd.append("--overwrite")
        print("$", " ".join(cmd[1:]), flush=True)
        subprocess.run(cmd, check=True, cwd=ROOT)
        pages[kind] = out / "report.html"
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                                                    viewport={"width": 1200, "height": 900})
        for kind, path in pages.items():
            page = ctx.new_page()
            page.route("**/*", lambda r: r.continue_() if r.request.url.startswith(("file:", "data:"))
                       else r.abort())
            t0 = time.perf_counter()
            page.goto(path.resolve().as_uri(), wait_until="load")
            page.wait_for_function("() => document.querySelectorAll('.js-plotly-plot').length > 0")
            load = time.perf_counter() - t0
            if kind == "run":  # the picked-variable plot and the funnels are the point of the page
                page.locator("#funnel-plot").scroll_into_view_if_needed()
            raw = work / f"{kind}-raw.png"
            page.screenshot(path=str(raw))
            dest = ROOT / "docs" / f"report-{kind}.png"
            img = Image.open(raw).convert("RGB").resize((900, 675), Image.LANCZOS)
            img.quantize(colors=64).save(dest, optimize=True)
            print(f"{kind}: {path} {path.stat().st_size / 1e6:.2f} MB, loaded and drawn in {load:.2f} s; "
                  f"{dest.relative_to(ROOT)} {dest.stat().st_size / 1e3:.0f} KB")
            page.close()
        ctx.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
