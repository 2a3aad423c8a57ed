"""The rule API (protocol/rules.py, docs/rules.md) in process: the built-ins as rule objects,
rule specs, the contract refused at load, the rule's parts of the fingerprint."""

import hashlib

import pytest

from protocol.errors import ScenarioError
from protocol.fingerprint import BUILTIN_SOURCE, difference, fingerprint, fingerprint_parts
from protocol.rules import BUILTIN, Rule, split_spec
from protocol.scenario import load
from tests.lib.runs import REPO, SCENARIOS

DYNAMIC = "examples.rules.dynamic:DynamicThreshold"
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


def _differ(a, b) -> set[str]:
    return {k for k in a if a[k] != b[k]}


def test_the_fingerprint_tells_rule_parameters_apart_but_not_defaults():
    paper = load(SCENARIOS / "paper.toml")
    base, parts = fingerprint_parts(paper.with_rule("periodic"))
    assert fingerprint(paper.with_rule("periodic(period=1)")) == base
    other, other_parts = fingerprint_parts(paper.with_rule("periodic(period=3)"))
    assert other != base and _differ(parts, other_parts) == {"rule_params"}
    assert difference(parts, other_parts) == "rule params of periodic"


def test_the_fingerprint_parts_name_the_rule_and_its_source():
    paper = load(SCENARIOS / "paper.toml")
    _, builtin = fingerprint_parts(paper)
    assert (builtin["rule"], builtin["rule_source"]) == ("predictor", BUILTIN_SOURCE)
    _, user = fingerprint_parts(paper.with_rule(f"{DYNAMIC}(lam=2)"))
    source = hashlib.sha256((REPO / "examples" / "rules" / "dynamic.py").read_bytes()).hexdigest()
    assert user["rule"] == DYNAMIC and user["rule_source"] == source[:len(user["rule_source"])]
    # another rule's name says it all: its parameters and source are not named beside it
    assert difference(builtin, user) == f"rule {DYNAMIC} (not predictor)"
    assert _differ(builtin, user) == {"rule", "rule_params", "rule_source"}
    ours = {**user, "rule_source": "0" * len(user["rule_source"])}
    assert difference(ours, user) == (f"rule source {user['rule_source']} (not "
                                      f"{ours['rule_source']}) of {DYNAMIC}")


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
