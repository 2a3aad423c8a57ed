"""Rules of one's own in the reference (docs/rules.md): the examples reduced to built-ins bit for
bit, what they change, periodic with a period, a notebook's rule class."""

import numpy as np
import pytest

from protocol.reference import simulate
from protocol.rules import Rule
from protocol.scenario import load
from tests.lib.runs import SCENARIOS

DYNAMIC = "examples.rules.dynamic:DynamicThreshold"
RELATIVE = "examples.rules.relative:RelativeThreshold"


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


def test_a_notebook_rule_class_runs_in_the_reference():
    class EveryThird(Rule):  # defined here, not importable by name elsewhere
        prediction = "sampled"

        def fires(self, b, memory):
            return b.step % 3 == 0, memory

    sc = load(SCENARIOS / "paper.toml").replace(run={"T": 0.3}).with_rule(EveryThird)
    assert simulate(sc)[0]["events"] == [10] * 6
