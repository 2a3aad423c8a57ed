"""Rules of one's own (protocol/rules.py, docs/rules.md): the contract, loading by name, the
fingerprint, and the two example rules in the reference, the sweep and a network over Zenoh."""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from protocol.errors import ScenarioError
from protocol.fingerprint import fingerprint, halves
from protocol.reference import simulate
from protocol.rules import BUILTIN, Rule, split_spec
from protocol.scenario import load
from tests.conftest import LIMITS, REPO, SCENARIOS, assert_equal_to_reference, etcnet

DYNAMIC = "examples.rules.dynamic:DynamicThreshold"
RELATIVE = "examples.rules.relative:RelativeThreshold"
EXAMPLE = REPO / "examples" / "rules" / "dynamic.toml"


def test_the_built_in_rules_are_rule_objects_with_their_models():
    want = {"predictor": ("predictor", "state", False), "zero-input": ("zero-input", "state", False),
            "periodic": ("zero-input", "state", False), "predictor-zoh": ("sampled", "state", False),
            "predictor-rebase": ("sampled", "input", True)}
    paper = load(SCENARIOS / "paper.toml")
    for name, (prediction, error, rebase) in want.items():
        rule = paper.with_rule(name).trigger.instance
        assert isinstance(rule, BUILTIN[name]) and isinstance(rule, Rule)
        assert (rule.prediction, rule.error, rule.rebase) == (prediction, error, rebase)


@pytest.mark.parametrize("user,builtin", [
    (f"{RELATIVE}(sigma=0)", "predictor-zoh"),  # no relative part: the static rule, planned ahead
    (f"{RELATIVE}(sigma=0,prediction=zero-input)", "zero-input"),
    (f"{DYNAMIC}(theta=1e12)", "zero-input"),  # no margin spent: the static rule, step by step
])
@pytest.mark.parametrize("name", ["paper", "disturbed"])
def test_a_user_rule_that_reduces_to_a_built_in_gives_its_results_bit_for_bit(name, user, builtin):
    sc = load(SCENARIOS / f"{name}.toml")
    (s1, t1), (s2, t2) = simulate(sc.with_rule(user)), simulate(sc.with_rule(builtin))
    assert s1["events"] == s2["events"] and np.array_equal(t1.x, t2.x)


def test_the_example_rules_change_what_they_say_they_change():
    sc = load(SCENARIOS / "disturbed.toml")
    events = {r: simulate(sc.with_rule(r))[0]["events_total"]
              for r in ("zero-input", "predictor-zoh", DYNAMIC, RELATIVE)}
    assert events[DYNAMIC] < events["zero-input"]  # the saved margin spent: later events
    assert events[RELATIVE] < events["predictor-zoh"]  # a wider threshold away from consensus


def test_periodic_takes_a_period_with_a_phase_per_agent():
    sc = load(SCENARIOS / "paper.toml").replace(run={"T": 1.0})
    summary, trace = simulate(sc.with_rule("periodic(period=4)"))
    phases = [(i * 4) // 6 for i in range(6)]
    for i, steps in enumerate(trace.event_steps):
        assert steps == [s for s in range(1, 101) if s % 4 == phases[i]]
    assert simulate(sc.with_rule("periodic"))[0]["events"] == [100] * 6  # every step, as before


def test_a_rule_beside_the_scenario_file_is_found_and_its_source_is_in_the_fingerprint(tmp_path):
    for folder, comment in (("a", ""), ("b", "# another version\n")):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "mine.py").write_text(
            "from protocol.rules import Rule\n\n\nclass Mine(Rule):\n    prediction = 'sampled'\n"
            + comment)
        text = (EXAMPLE.read_text().replace('rule = "dynamic:DynamicThreshold"', 'rule = "mine:Mine"')
                .replace("lam = 1.0\ntheta = 1.0\n", ""))
        (tmp_path / folder / "s.toml").write_text(text)
    code = ("import sys; from protocol.fingerprint import fingerprint; from protocol.scenario "
            "import load; sc = load(sys.argv[1]); print(type(sc.trigger.instance).__name__, "
            "fingerprint(sc))")
    out = [subprocess.run([sys.executable, "-c", code, str(tmp_path / f / "s.toml")], cwd=REPO,
                          capture_output=True, text=True, check=True).stdout.split()
           for f in ("a", "b")]
    assert out[0][0] == out[1][0] == "Mine"
    (ha, ra), (hb, rb) = halves(out[0][1]), halves(out[1][1])
    assert ha == hb and ra != rb  # the same scenario, another rule source


def test_the_fingerprint_tells_rule_parameters_apart_but_not_defaults():
    paper = load(SCENARIOS / "paper.toml")
    base = fingerprint(paper.with_rule("periodic"))
    assert fingerprint(paper.with_rule("periodic(period=1)")) == base
    other = fingerprint(paper.with_rule("periodic(period=3)"))
    assert halves(other)[0] == halves(base)[0] and other != base


def test_rule_specs_read_back_and_keep_the_file_parameters():
    assert split_spec("periodic(period=12, prediction=sampled)") == \
        ("periodic", {"period": 12, "prediction": "sampled"})
    sc = load(EXAMPLE)
    assert sc.trigger.instance.lam == 1.0 and sc.with_rule(sc.trigger.rule).trigger == sc.trigger
    again = sc.with_rule(sc.trigger.spec)
    assert again.trigger == sc.trigger and fingerprint(again) == fingerprint(sc)
    with pytest.raises(ScenarioError, match="trigger.params.lam: expected a finite number > 0"):
        sc.with_rule(f"{sc.trigger.rule}(lam=-1)")


class _Plain(Rule):
    pass


@pytest.mark.parametrize("attrs,named", [
    ({"prediction": "magic"}, "prediction is one of"),
    ({"error": "both"}, "error is one of"),
    ({"rebase": True, "prediction": "zero-input"}, "rebase = False, or True with a prediction"),
    ({"params": {"k": 3}}, "params: a mapping of names to Param"),
    ({"fires": lambda self, b, m: True}, "fires() -> (bool, memory)"),
    ({"start": lambda self, agent, N: 1 / 0}, "ZeroDivisionError"),
])
def test_a_rule_that_breaks_the_contract_is_refused_in_one_line_at_load(attrs, named):
    broken = type("Broken", (_Plain,), attrs)
    with pytest.raises(ScenarioError, match="^trigger.rule: expected ") as exc:
        load(SCENARIOS / "paper.toml").with_rule(broken)
    assert named in str(exc.value) and "\n" not in str(exc.value)


def test_a_notebook_rule_class_runs_in_the_reference():
    class EveryThird(Rule):  # defined here, not importable by name elsewhere
        prediction = "sampled"

        def fires(self, b, memory):
            return b.step % 3 == 0, memory

    sc = load(SCENARIOS / "paper.toml").replace(run={"T": 0.3}).with_rule(EveryThird)
    assert simulate(sc)[0]["events"] == [10] * 6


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
    assert (tmp_path / "run" / "dynamic.py").exists()  # the run folder reads back by itself
    import etcnet as api

    back = api.read_run(tmp_path / "run")
    assert back.events.tolist() == s["events"] and back.x.shape == (2001, 6, 2)


@pytest.mark.slow
def test_the_relative_rule_runs_as_subprocess_agents_equal_to_the_reference_and_compares(tmp_path):
    s = _net_run(tmp_path / "rel", SCENARIOS / "disturbed.toml", "--rule",
                 f"{RELATIVE}(sigma=0.05)", "--launcher", "subprocess")
    _bit_for_bit(s)
    base = _net_run(tmp_path / "base", SCENARIOS / "disturbed.toml", "--rule", "predictor-zoh")
    res = etcnet("compare", str(tmp_path / "base"), str(tmp_path / "rel"), "--figure",
                 str(tmp_path / "cmp.png"))
    assert res.returncode == 0, res.stderr
    assert f"rule {RELATIVE}(sigma=0.05)" in res.stdout and "rule predictor-zoh" in res.stdout
    line = next(x for x in res.stdout.splitlines() if x.startswith("events after t = 0"))
    assert line.split()[-3:-1] == [str(base["events_total"]), str(s["events_total"])]
