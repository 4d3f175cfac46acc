"""report.html of a run, a comparison, a campaign and a foreign system, loaded in headless Chromium.

Each folder is written by the command line exactly as a user runs it (short runs: paper at
--stop-time 5, compare 5 s, a campaign of 20 runs of 3 s); the hook writes report.html.  In the
browser (Debian's ``chromium`` driven by playwright through its executable path, a fresh profile):
no console error, no request to anything but file: and data: URLs (every request is routed and
any other is aborted and recorded), the plots are plotly graphs with traces, picking another
variable in a list redraws its plot with that variable, and a screenshot is kept under tmp_path
(its path is printed).  The assertions are on the page's DOM and plot objects, not on its HTML text.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

pytestmark = pytest.mark.slow


def _need_browser():
    if not CHROMIUM.exists():
        if os.environ.get("CI"):
            pytest.fail("/usr/bin/chromium is missing: .ci/run installs Debian's chromium")
        pytest.skip("Debian's chromium is not installed (apt-get install -y chromium)")
    return pytest.importorskip("playwright.sync_api")


def cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m cosim ARGS`` in a child process (as a user runs it); fails the test on a non-zero exit."""
    p = subprocess.run([sys.executable, "-m", "cosim", *args], cwd=cwd, capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, f"cosim {' '.join(args)} exited {p.returncode}:\n{p.stdout}\n{p.stderr}"
    return p


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    api = _need_browser()
    profile = tmp_path_factory.mktemp("chromium-profile")
    with api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(str(profile), executable_path=str(CHROMIUM), headless=True,
                                                    args=ARGS, viewport={"width": 1280, "height": 900})
        ctx.set_default_timeout(180_000)  # a loaded 2-core machine parses 5 MB of plotly.js slowly
        yield ctx
        ctx.close()


class Page:
    """A report page opened in the browser, with what it asked for and what it logged."""

    def __init__(self, ctx, path: Path):
        self.errors: list[str] = []
        self.foreign: list[str] = []
        self.page = ctx.new_page()

        def route(r):
            url = r.request.url
            if url.startswith(("file:", "data:", "blob:")):
                r.continue_()
            else:
                self.foreign.append(url)
                r.abort()

        self.page.route("**/*", route)
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(path.resolve().as_uri(), wait_until="load")
        self.page.wait_for_function("() => document.querySelectorAll('.js-plotly-plot').length > 0")

    def traces(self, plot_id: str) -> list[dict]:
        """Name and number of points of each trace of the plotly graph ``#plot_id``."""
        return self.page.evaluate(
            "(id) => document.getElementById(id).data.map(d => ({name: d.name, n: (d.x || []).length}))", plot_id)

    def pick(self, select_id: str, value: str) -> None:
        self.page.select_option(f"#{select_id}", value)

    def shot(self, tmp_path: Path, name: str) -> Path:
        out = tmp_path / f"{name}.png"
        self.page.screenshot(path=str(out), full_page=True)
        print(f"screenshot: {out}")
        return out

    def check_clean(self) -> None:
        assert not self.foreign, f"the page asked the network for {self.foreign}"
        assert not self.errors, f"console errors: {self.errors}"


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("reports")


def test_run_page(browser, work, tmp_path):
    out = work / "run"
    cosim("run", "paper", "--stop-time", "5", "--out", str(out), cwd=work)
    pg = Page(browser, out / "report.html")
    # the diagram: a box per component, an arrow per connection, each labelled with a type and units
    assert pg.page.locator("#system-diagram g.component").count() == 4
    assert pg.page.locator("#system-diagram path.edge").count() == 6
    labels = pg.page.locator("#system-diagram text.edge-label").all_text_contents()
    assert any("LinearVelocity" in s and "m/s" in s for s in labels), labels
    # the plots: the funnel figure (3 errors, each with its band) and the picked variable
    ft = pg.traces("funnel-plot")
    assert [t["name"] for t in ft if t["name"] in ("e_d", "e_o", "e_t")] == ["e_d", "e_o", "e_t"]
    assert all(t["n"] > 100 for t in ft)
    before = pg.traces("var-plot")
    assert before[-1]["name"] == "controller.err.e_d" and before[-1]["n"] == 501
    assert {t["name"] for t in before[:-1]} == {"lower bound", "upper bound"}  # the funnel around the error
    pg.pick("var-select", "plant.nu.u")
    pg.page.wait_for_function("() => document.getElementById('var-plot').data.slice(-1)[0].name === 'plant.nu.u'")
    after = pg.traces("var-plot")
    assert len(after) == 1 and after[0]["n"] == 501
    verdict = pg.page.locator("#verdicts").inner_text()
    assert "funnel held" in verdict
    assert "python -m cosim run" in pg.page.locator("#command").inner_text()
    assert pg.page.locator("#fmu-log").count() == 1
    pg.shot(tmp_path, "run")
    pg.check_clean()


def test_comparison_page(browser, work, tmp_path):
    out = work / "compare"
    cosim("compare", "paper", "--stop-time", "5", "--out", str(out), cwd=work)
    pg = Page(browser, out / "report.html")
    heads = pg.page.locator("#metrics-table thead th").all_inner_texts()
    assert heads[1:] == ["ppc", "los-pid"]
    assert pg.page.locator("#metrics-table tbody tr").count() > 20
    names = [t["name"] for t in pg.traces("error-plot")]
    assert "ppc" in names and "los-pid" in names and "PPC's funnel" in names
    first = pg.page.evaluate("() => document.getElementById('effort-plot').data[0].y.slice(0, 5)")
    pg.pick("effort-select", "N")
    pg.page.wait_for_function("(f) => JSON.stringify(document.getElementById('effort-plot').data[0].y.slice(0, 5))"
                              " !== JSON.stringify(f)", arg=first)
    title = pg.page.evaluate("() => document.getElementById('effort-plot').layout.title.text")
    assert title.startswith("N ")
    assert {t["name"] for t in pg.traces("effort-int-plot")} == {"ppc", "los-pid"}
    pg.shot(tmp_path, "comparison")
    pg.check_clean()


def test_campaign_page(browser, work, tmp_path):
    out = work / "campaign"
    cosim("campaign", "robustness", "--runs", "20", "--stop-time", "3", "--out", str(out), cwd=work)
    pg = Page(browser, out / "report.html")
    rows = pg.page.locator("#runs-table tbody tr")
    assert rows.count() == 20
    outcomes = pg.page.eval_on_selector_all("#runs-table tbody tr", "rs => rs.map(r => r.dataset.outcome)")
    pick = sorted(set(outcomes))[0]
    pg.pick("outcome-filter", pick)
    shown = pg.page.eval_on_selector_all("#runs-table tbody tr", "rs => rs.filter(r => r.style.display !== 'none')"
                                                                 ".map(r => r.dataset.outcome)")
    assert shown and set(shown) == {pick} and len(shown) == outcomes.count(pick)
    pg.pick("outcome-filter", "")
    # sorting by run, descending after two clicks
    head = pg.page.locator("#runs-table thead th", has_text="run").first
    head.click()
    head.click()
    runs = pg.page.eval_on_selector_all("#runs-table tbody tr", "rs => rs.map(r => +r.dataset.run)")
    assert runs == sorted(runs, reverse=True)
    # each parameter against peak |xi|: one point per run with a finite peak, hover with the replay command
    npts = pg.page.evaluate("() => document.getElementById('peak-plot').data.reduce((s, d) => s + d.x.length, 0)")
    assert npts == 20
    hover = pg.page.evaluate("() => document.getElementById('peak-plot').data[0].text[0]")
    assert "--replay" in hover and hover.startswith("run ")
    params = pg.page.eval_on_selector_all("#param-select option", "os => os.map(o => o.value)")
    assert len(params) >= 2
    x0 = pg.page.evaluate("() => document.getElementById('peak-plot').layout.xaxis.title.text")
    pg.pick("param-select", params[1])
    pg.page.wait_for_function("(p) => document.getElementById('peak-plot').layout.xaxis.title.text === p",
                              arg=params[1])
    assert x0 == params[0]
    assert pg.page.locator("#wilson-table tbody tr").count() >= 1
    assert pg.page.locator("#worst-table tbody tr").count() >= 1
    pg.shot(tmp_path, "campaign")
    pg.check_clean()


def test_foreign_page(browser, work, tmp_path, toy_fmu_dir):
    toml = work / "toy.toml"
    fmus = {m: (toy_fmu_dir / f"{m}.fmu").as_posix() for m in ("ToySource", "ToyGain", "ToyIntegrator")}
    toml.write_text(f'''connections = ["integ.x -> gain.u", "src.y -> gain.w", "gain.y -> integ.u"]
[system]
name = "toy"
step = 0.01
stop_time = 2.0
[recording]
variables = ["src.*", "gain.*", "integ.*"]
[components.src]
fmu = "{fmus['ToySource']}"
[components.gain]
fmu = "{fmus['ToyGain']}"
[components.integ]
fmu = "{fmus['ToyIntegrator']}"
''')
    out = work / "toy"
    cosim("run", str(toml), "--out", str(out), cwd=work)
    pg = Page(browser, out / "report.html")
    assert pg.page.locator("#funnel-plot").count() == 0  # no AUV figures
    assert pg.page.locator("#funnel-table").count() == 0
    options = pg.page.eval_on_selector_all("#var-select option", "os => os.map(o => o.value)")
    assert "src.y" in options and "integ.x" in options
    assert not any(o.startswith(("controller.", "plant.")) for o in options)
    pg.pick("var-select", "integ.x")
    pg.page.wait_for_function("() => document.getElementById('var-plot').data.slice(-1)[0].name === 'integ.x'")
    assert pg.traces("var-plot")[-1]["n"] == 201
    assert pg.page.locator("#system-diagram g.component").count() == 3
    pg.shot(tmp_path, "foreign")
    pg.check_clean()
