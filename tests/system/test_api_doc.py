"""docs/api.md runs: its Python blocks, in order, in one fresh interpreter, from the repository's
root, as a notebook would run them (``import etcnet`` from the installed package; the code given
with ``-c``, a main module without a file as a notebook's: a sweep's worker processes do not
import it again)."""

import re
import subprocess
import sys

import pytest

from tests.lib.runs import LIMITS, REPO

pytestmark = pytest.mark.slow  # its last block is a network run of six agents
PAGE = REPO / "docs" / "api.md"


def blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", PAGE.read_text(), flags=re.S | re.M)


def test_the_api_page_has_a_block_for_each_thing_it_offers():
    text = "\n".join(blocks())
    for call in ("etcnet.load(", ".with_rule(", ".replace(", "etcnet.simulate(", "etcnet.sweep(",
                 "etcnet.read_run(", "etcnet.Rule", "etcnet.scenario("):
        assert call in text, call


def test_every_block_of_the_api_page_runs():
    res = subprocess.run([sys.executable, "-c", "\n\n".join(blocks())], cwd=REPO,
                         capture_output=True, text=True, timeout=LIMITS.run)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    print(res.stdout)
    assert "| `predictor-rebase` |" in res.stdout and "refused: trigger.params.period" in res.stdout
