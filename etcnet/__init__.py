"""etcnet as a library, for notebooks and scripts (docs/api.md).

Load a scenario, change it, simulate it (events, states and errors as numpy arrays), sweep
rules and thresholds, read a run folder of ``etcnet run``, write a trigger rule of one's own:
everything the command line does but the network run itself, without the command line.

>>> import etcnet
>>> sc = etcnet.load("scenarios/paper.toml").with_rule("predictor-rebase")
>>> etcnet.simulate(sc).events_total
0
"""

from etcnet.api import Result, SweepResult, check, load, read_run, scenario, simulate, sweep
from protocol.errors import EtcnetError, ScenarioError, TheoryError
from protocol.rules import PREDICTIONS, RULES, Boundary, Param, Rule
from protocol.scenario import Scenario

__all__ = ["Boundary", "EtcnetError", "PREDICTIONS", "Param", "RULES", "Result", "Rule",
           "Scenario", "ScenarioError", "SweepResult", "TheoryError", "check", "load",
           "read_run", "scenario", "simulate", "sweep"]
