"""docs/api.md runs: its Python blocks, in order, in one fresh interpreter, from the repository's
root, as a notebook would run them (``import etcnet`` from the installed package)."""

import re
import subprocess
import sys

import pytest

from tests.conftest import LIMITS, REPO

pytestmark = pytest.mark.slow  # its last block is a network run of six agents
PAGE = REPO / "docs" / "api.md"


def blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", PAGE.read_text(), flags=re.S | re.M)


def test_the_api_page_has_a_block_for_each_thing_it_offers():
    text = "\n".join(blocks())
    for call in ("etcnet.load(", ".with_rule(", ".replace(", "etcnet.simulate(", "etcnet.sweep(",
                 "etcnet.read_run(", "etcnet.Rule", "etcnet.scenario("):
        assert call in text, call


def test_every_block_of_the_api_page_runs(tmp_path):
    script = tmp_path / "api_page.py"
    script.write_text("\n\n".join(blocks()))
    res = subprocess.run([sys.executable, str(script)], cwd=REPO, capture_output=True, text=True,
                         timeout=LIMITS.run)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    print(res.stdout)
    assert "| `predictor-rebase` |" in res.stdout and "refused: trigger.params.period" in res.stdout
