"""Every bench script docs/development.md lists starts as a user runs it.

``.venv/bin/python bench/NAME.py --help`` from outside the repo: a script that imports the
repo's own ``devkit/`` (not installed) before it puts the repo on ``sys.path``, or a module
that moved, fails here at its imports, not in the middle of somebody's measurement.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from tests.lib.runs import REPO

SECTION = (REPO / "docs" / "development.md").read_text().split("\n## Benchmarks\n")[1].split("\n## ")[0]
LISTED = re.findall(r"^\| `(\w+\.py)` \|", SECTION, re.M)


def test_the_table_lists_every_script():
    # helpers that only other benches start or import (no command line of their own)
    helpers = {"deliveries.py", "loads.py", "probe.py"}
    assert sorted(LISTED) == sorted(p.name for p in (REPO / "bench").glob("*.py")
                                    if p.name not in helpers)


@pytest.mark.parametrize("script", LISTED)
def test_help(script, tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "bench" / script), "--help"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120,
                       env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage:" in r.stdout.lower(), r.stdout[-2000:]
