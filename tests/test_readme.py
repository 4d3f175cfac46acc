"""The README's promises: its interface tables equal the FMUs' variables, and
its two commands are the ones .ci/run executes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_readme_contract_tables_match_the_fmus():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "contract_table.py")], check=True,
                         capture_output=True, text=True).stdout
    readme = (ROOT / "README.md").read_text()
    block = readme.split("<!-- contract:begin -->\n", 1)[1].split("<!-- contract:end -->", 1)[0]
    assert block.strip() == out.strip(), "README interface tables are stale: paste scripts/contract_table.py output"


def test_readme_commands_are_what_ci_runs():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -e ".[test]" && python -m pytest' in readme
    assert 'pip install -e ".[test]"' in ci and "python -m pytest" in ci
    assert "pip install -e . && python -m cosim run paper" in readme


def test_the_lowest_versions_ci_step_pins_the_declared_floors():
    """.ci/run's second step installs exactly the lower bounds of pyproject.toml."""
    import re
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    floors = dict(re.match(r"([A-Za-z0-9_.-]+)>=([0-9.]+)", d).groups() for d in deps)
    ci = (ROOT / ".ci" / "run").read_text()
    pins = dict(re.findall(r'"([A-Za-z0-9_.-]+)==([0-9.]+)"', ci))
    assert {k: pins.get(k) for k in floors} == floors
