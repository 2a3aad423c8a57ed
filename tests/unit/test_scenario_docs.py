"""The scenario tables of README.md and docs/cli.md give every key, its default or that it is
required, as protocol/scenario.py has them."""

import dataclasses
import re

import pytest

from protocol.scenario import REQUIRED, SCHEMA, TOP_LEVEL, RunSpec, TriggerSpec
from tests.lib.runs import REPO

# the scalar defaults ([trigger.params] is the rule's own table: its default said in words)
DEFAULTS = {("trigger", f.name): f.default for f in dataclasses.fields(TriggerSpec)
            if isinstance(f.default, (str, float))}
DEFAULTS |= {("run", f.name): f.default for f in dataclasses.fields(RunSpec)}
DEFAULTS[("predictor", "init")] = "relay"


def _rows(text: str) -> dict[tuple[str, str], str]:
    """(section, key) -> default cell of the table headed ``| section | key | default | what |``."""
    start = text.index("| section | key | default | what |")
    rows, section = {}, None
    for line in text[start:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        section = cells[0].strip("`[]") or section
        names = re.findall(r"`([A-Za-z0-9]+)`", cells[1])
        values = [v.strip().strip("`") for v in cells[2].split(",")] if len(names) > 1 else [cells[2]]
        for k, name in enumerate(names):
            rows[("top level" if section == "top level" else section, name)] = values[min(k, len(values) - 1)]
    return rows


@pytest.mark.parametrize("doc", ["README.md", "docs/cli.md"])
def test_every_scenario_key_has_its_default_or_is_required(doc):
    rows = _rows((REPO / doc).read_text())
    keys = {(s, k) for s, ks in SCHEMA.items() for k in ks} | {("top level", k) for k in TOP_LEVEL}
    assert set(rows) == keys, set(rows) ^ keys
    for (section, key), cell in rows.items():
        if key in REQUIRED.get(section, ()) or section == "graph":
            assert cell.startswith("required"), (section, key, cell)
        elif (section, key) in DEFAULTS:
            want = DEFAULTS[(section, key)]
            assert cell.strip("`") == (want if isinstance(want, str) else format(want, "g")), (section, key, cell)
        else:  # K, c, name, description: said in words
            assert cell and cell != "required", (section, key, cell)
