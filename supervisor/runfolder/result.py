"""What a network run produced and how it ended: built by the run when it ends, written and read
back by the run folder (``summary.json`` holds it), so that a replay is ``load -> result -> report``.

Every ending writes the run folder; ``summary.json`` carries ``ending``, ``signal`` (for an
interrupted run), ``ending_detail`` and ``exit_code``.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from protocol.scenario import Scenario

# beyond this many agents a view (dashboard table, report table, log line) shows the few worth
# a look and totals, not every agent
COLLAPSE_ABOVE = 20


@dataclass(frozen=True)
class Ending:
    """One way a run ends."""

    name: str
    code: int
    text: str


ENDINGS = {e.name: e for e in (
    Ending("complete", 0, "Complete: every agent reached T and sent its summary"),
    Ending("error", 1, "Ended by an unexpected error"),
    Ending("refused", 3, "Start refused"),
    Ending("lost", 4, "Reached T without every agent: agents lost or summaries missing"),
    Ending("join_timeout", 5, "Not started: the agents did not all join in time"),
    Ending("agent_died", 5, "Not started: an agent process exited before the start"),
    Ending("interrupted", 130, "Interrupted"),
)}


def exit_code(ending: str, signame: str | None) -> int:
    """The documented exit code (README): 128 + the signal number for an interrupted run."""
    if ending == "interrupted" and signame:
        return 128 + signal.Signals[signame].value
    return ENDINGS[ending].code


def sentence(net: dict, steps: int) -> str:
    """The report's line on how the run ended."""
    e = ENDINGS[net["ending"]]
    text = f"**{e.text}**"
    if net["ending"] == "interrupted":
        text += f" ({net.get('signal') or 'signal'}): partial run, up to step {net.get('final_step')} of {steps}"
    if net.get("ending_detail"):
        text += f": {net['ending_detail']}"
    return text + f". Exit code {net['exit_code']}."


@dataclass(frozen=True)
class RunResult:
    """Everything the report, the figures and ``summary.json`` are made of.

    ``summaries`` are the agents' own summaries (full-precision states and counters), keyed by
    agent id; ``lifecycle`` is each agent's last lifecycle state as the supervisor saw it
    (``supervisor/run/lifecycle.py``); ``restarts`` are the restarts as ``summary.json`` lists
    them; wall instants are seconds of the supervisor's clock.
    """

    scenario: Scenario
    scenario_path: Path
    out: Path
    run_id: str
    scale: float
    summaries: dict[int, dict]
    lifecycle: list[str]
    t0: float | None = None
    log_wall0: float | None = None
    # steps of the events the supervisor saw, per agent (an agent without a summary has no other)
    events_seen: dict[int, list[int]] = field(default_factory=dict)
    agents_lost: list[int] = field(default_factory=list)
    outages: list[tuple[float, float | None]] = field(default_factory=list)
    restarts: list[dict] = field(default_factory=list)
    clocks: dict[int, dict] = field(default_factory=dict)
    ending: str = "complete"
    signal: str | None = None
    ending_detail: str | None = None
    rejected_at_supervisor: dict[str, int] = field(default_factory=dict)
    # the agents' id claims: {"granted": n, "refused": {reason: n}} (supervisor/run/claims.py)
    claims: dict = field(default_factory=dict)

    def status(self, agent: int) -> str:
        """From the agent's lifecycle: lost (liveliness gone without a summary), died (its
        process exited before it joined), complete (summary at T), stopped (a summary before T:
        stopped on purpose), missing (no summary, never seen to leave)."""
        state = self.lifecycle[agent - 1]
        if state in ("lost", "died"):
            return state
        summary = self.summaries.get(agent)
        if summary is None:
            return "missing"
        return "complete" if summary["step"] == self.scenario.run.steps else "stopped"

    def event_steps(self) -> list[list[int]]:
        """Each agent's event steps after t = 0: its own account, else what the supervisor saw."""
        return [self.summaries[i]["event_steps"] if i in self.summaries
                else sorted(self.events_seen.get(i, [])) for i in range(1, self.scenario.N + 1)]


def common_states(sc: Scenario, summaries: dict[int, dict]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(steps+1, N, n) plant states and (steps+1, N) ``||e_i||`` up to the last common step."""
    if len(summaries) < sc.N:
        return None, None
    last = min(s["step"] for s in summaries.values())
    x = np.stack([np.asarray(summaries[i]["x"]).reshape(-1, sc.n)[:last + 1]
                  for i in range(1, sc.N + 1)], axis=1)
    e = np.stack([np.asarray(summaries[i]["e"])[:last + 1] for i in range(1, sc.N + 1)], axis=1)
    return x, e


def from_summary(sc: Scenario, scenario_path: Path, out: Path, s: dict,
                 summaries: dict[int, dict], events: list[dict]) -> RunResult:
    """The result a run folder holds: its ``summary.json`` (``s``), its agents' summaries and
    the events the supervisor logged. Folders written before a key existed get what the run
    would have said then (complete or interrupted; lost or stopped)."""
    N = sc.N
    ending = s.get("ending", "interrupted" if s.get("interrupted") else "complete")
    lost = set(s["agents_lost"])
    status = s.get("agent_status", [])
    lifecycle = s.get("agent_lifecycle") or [
        "lost" if i in lost else "died" if i <= len(status) and status[i - 1] == "died"
        else "stopped" if i in summaries else "expected" for i in range(1, N + 1)]
    seen: dict[int, list[int]] = {}
    for r in events:
        if r["step"] > 0:
            seen.setdefault(r["agent"], []).append(r["step"])
    return RunResult(
        scenario=sc, scenario_path=scenario_path, out=out, run_id=s["run_id"], scale=s["scale"],
        summaries=summaries, lifecycle=list(lifecycle), t0=s.get("t0"), log_wall0=s.get("log_wall0"),
        events_seen=seen, agents_lost=sorted(lost),
        outages=[(o["start"], o["end"]) for o in s["router_outages"]], restarts=list(s["restarts"]),
        clocks={int(k): v for k, v in s["clocks"].items()}, ending=ending, signal=s.get("signal"),
        ending_detail=s.get("ending_detail") or s.get("refused"),
        rejected_at_supervisor=dict(s["rejected_at_supervisor"]), claims=dict(s.get("claims", {})))
