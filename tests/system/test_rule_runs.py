"""Rules of one's own in other processes (docs/rules.md): found beside the scenario with its
source in the fingerprint, an installed entry point, the sweep, and the two example rules as
6-agent networks over Zenoh equal to the reference, and compared."""

import csv
import json
import os
import subprocess
import sys

import pytest

from protocol.reference import simulate
from protocol.scenario import load
from tests.lib.runs import LIMITS, REPO, SCENARIOS, assert_equal_to_reference, etcnet

DYNAMIC = "examples.rules.dynamic:DynamicThreshold"
RELATIVE = "examples.rules.relative:RelativeThreshold"
EXAMPLE = REPO / "examples" / "rules" / "dynamic.toml"


def test_a_rule_beside_the_scenario_file_is_found_and_its_source_is_in_the_fingerprint(tmp_path):
    for folder, comment in (("a", ""), ("b", "# another version\n")):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "mine.py").write_text(
            "from protocol.rules import Rule\n\n\nclass Mine(Rule):\n    prediction = 'sampled'\n"
            + comment)
        text = (EXAMPLE.read_text().replace('rule = "dynamic:DynamicThreshold"', 'rule = "mine:Mine"')
                .replace("lam = 1.0\ntheta = 1.0\n", ""))
        (tmp_path / folder / "s.toml").write_text(text)
    code = ("import sys, json; from protocol.fingerprint import fingerprint_parts; from protocol."
            "scenario import load; sc = load(sys.argv[1]); print(type(sc.trigger.instance).__name__, "
            "json.dumps(fingerprint_parts(sc)[1]))")
    out = [subprocess.run([sys.executable, "-c", code, str(tmp_path / f / "s.toml")], cwd=REPO,
                          capture_output=True, text=True, check=True).stdout.split(" ", 1)
           for f in ("a", "b")]
    assert out[0][0] == out[1][0] == "Mine"
    a, b = json.loads(out[0][1]), json.loads(out[1][1])
    assert {k for k in a if a[k] != b[k]} == {"rule_source"}  # the same scenario, another source
    assert a["rule"] == "mine:Mine"


def test_an_installed_rule_is_found_by_its_entry_point_name(tmp_path):
    pkg = tmp_path / "site"
    (pkg / "their_rules").mkdir(parents=True)
    (pkg / "their_rules" / "__init__.py").write_text(
        "from protocol.rules import Rule\n\n\nclass Hold(Rule):\n    prediction = 'none'\n")
    info = pkg / "their_rules-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: their-rules\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[etcnet.rules]\nhold = their_rules:Hold\n")
    res = subprocess.run([sys.executable, "-m", "supervisor", "simulate", str(SCENARIOS / "disturbed.toml"),
                          "--rule", "hold", "--json"], cwd=REPO, capture_output=True, text=True,
                         timeout=LIMITS.command, env={**os.environ, "PYTHONPATH": str(pkg)})
    assert res.returncode == 0, res.stderr
    held = json.loads(res.stdout)
    zero_input = simulate(load(SCENARIOS / "disturbed.toml").with_rule("zero-input"))[0]
    assert held["rule"] == "hold" and held["events_total"] > zero_input["events_total"]


# ---- the example rules everywhere: sweep, network, compare ------------------------------------
def test_sweep_runs_the_example_rules_and_the_periodic_family(tmp_path):
    out = tmp_path / "sw"
    rules = f"zero-input,{DYNAMIC},{RELATIVE}(sigma=0.1),periodic,periodic(prediction=sampled)"
    res = etcnet("sweep", str(SCENARIOS / "paper.toml"), "--sigma", "0.01", "--T", "4",
                 "--rules", rules, "--c0", "0.004,0.01,0.03", "--periods", "1,2,4,8", "--seeds",
                 "0-1", "--jobs", "2", "--levels", "1.3", "--out", str(out))
    assert res.returncode == 0, res.stderr
    rows = list(csv.DictReader((out / "runs.csv").open()))
    by = {r: [row for row in rows if row["rule"] == r] for r in rules.split(",")}
    assert len(by[DYNAMIC]) == len(by[f"{RELATIVE}(sigma=0.1)"]) == 3 * 2
    assert [int(r["period"]) for r in by["periodic"]] == [1, 1, 2, 2, 4, 4, 8, 8]
    for r in by["periodic"]:  # every agent once every p steps over 400 steps
        assert int(r["events"]) == 6 * (400 // int(r["period"]))
    assert len(by["periodic(prediction=sampled)"]) == 4 * 2
    table = (out / "table.md").read_text()
    for rule in rules.split(","):
        assert f"| `{rule}` |" in table, table
    for name in ("pareto-periodic.png", "pareto-periodic-prediction-sampled.png"):
        assert (out / name).stat().st_size > 0, name


def _net_run(out, scenario, *extra):
    res = etcnet("run", str(scenario), "--scale", "4", "--out", str(out), *extra,
                 timeout=LIMITS.run)
    assert res.returncode == 0, res.stdout + res.stderr
    return json.loads((out / "summary.json").read_text())


def _bit_for_bit(s):
    assert_equal_to_reference(s)
    assert s["events_total"] > 50  # the rule's own events ran over the network
    if sum(s["late_records"]) == 0:
        assert s["events_equal_reference"] and s["max_state_diff"] == 0.0


@pytest.mark.slow
def test_the_dynamic_rule_beside_its_scenario_runs_as_forked_agents_equal_to_the_reference(tmp_path):
    s = _net_run(tmp_path / "run", EXAMPLE)
    _bit_for_bit(s)
    assert s["rule"] == "dynamic:DynamicThreshold(lam=1.0,theta=1.0)"
    first = (tmp_path / "run" / "log.txt").read_text().splitlines()[0]  # the run's main line
    assert f"rule {s['rule']}, N = 6" in first, first
    assert (tmp_path / "run" / "dynamic.py").exists()  # the run folder reads back by itself
    import etcnet as api

    back = api.read_run(tmp_path / "run")
    assert back.events.tolist() == s["events"] and back.x.shape == (2001, 6, 2)


@pytest.mark.slow
def test_the_relative_rule_runs_as_subprocess_agents_equal_to_the_reference_and_compares(tmp_path):
    s = _net_run(tmp_path / "rel", SCENARIOS / "disturbed.toml", "--rule",
                 f"{RELATIVE}(sigma=0.05)", "--launcher", "subprocess")
    _bit_for_bit(s)
    first = (tmp_path / "rel" / "log.txt").read_text().splitlines()[0]
    assert f"rule {RELATIVE}(sigma=0.05), N = 6" in first, first
    base = _net_run(tmp_path / "base", SCENARIOS / "disturbed.toml", "--rule", "predictor-zoh")
    res = etcnet("compare", str(tmp_path / "base"), str(tmp_path / "rel"), "--figure",
                 str(tmp_path / "cmp.png"))
    assert res.returncode == 0, res.stderr
    assert f"rule {RELATIVE}(sigma=0.05)" in res.stdout and "rule predictor-zoh" in res.stdout
    line = next(x for x in res.stdout.splitlines() if x.startswith("events after t = 0"))
    assert line.split()[-3:-1] == [str(base["events_total"]), str(s["events_total"])]
