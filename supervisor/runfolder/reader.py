"""A finished run folder read back: what ``replay``, ``compare`` and ``run.mcap`` are made from."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.errors import EtcnetError
from protocol.reference import consensus_error
from protocol.scenario import Scenario
from supervisor.runfolder.result import RunResult, common_states, from_summary
from supervisor.scenarios import scenario_from_args

SCENARIO_FILE = "scenario.toml"  # the run's scenario, copied into the folder at the start
# what run.mcap carries as attachments: enough to make the folder again
FILES = ("summary.json", SCENARIO_FILE, "agent_summaries.jsonl", "events.jsonl",
         "telemetry.jsonl", "log.txt")
# what etcnet simulate --out writes (supervisor/runfolder/files.py write_trace), a run never
SIMULATE_MARK = "trajectories.csv"
_STAMP = re.compile(r"^\[\s*([0-9.]+)s\] (.*)$")


def read_jsonl(path: Path) -> list[dict]:
    """Every complete JSON line of ``path`` (none if it is missing)."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@dataclass(frozen=True)
class RunFolder:
    """The files of one run, parsed."""

    path: Path
    summary: dict
    scenario: Scenario
    summaries: dict[int, dict]
    events: list[dict]
    telemetry: list[dict]
    log: list[tuple[float, str]]  # (seconds after summary["log_wall0"], line)

    @property
    def h(self) -> float:
        return self.scenario.run.h

    def wall_at(self, step: int) -> float:
        """The nominal wall instant of a step boundary (t0 + t / scale)."""
        t0 = self.summary.get("t0") or 0.0
        return t0 + step * self.h / self.summary["scale"]

    def sim_at(self, wall: float) -> float:
        t0 = self.summary.get("t0")
        return 0.0 if t0 is None else (wall - t0) * self.summary["scale"]

    def result(self) -> RunResult:
        """What the run produced, as ``etcnet run`` had it when it wrote this folder."""
        return from_summary(self.scenario, self.path / SCENARIO_FILE, self.path, self.summary,
                            self.summaries, self.events)

    def consensus(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(t, ||delta(t)||)`` of every step up to the last one every agent reached."""
        x, _ = common_states(self.scenario, self.summaries)
        if x is None:
            return None
        return np.arange(x.shape[0]) * self.h, consensus_error(x)


def load_run(path: Path) -> RunFolder:
    """Read a run folder; the error names the missing file."""
    path = Path(path)
    need = path / "summary.json"
    if (path / SIMULATE_MARK).exists() and not (path / SCENARIO_FILE).exists():
        raise EtcnetError(f"{path}: a folder of etcnet simulate --out (CSV files of the reference), "
                          "not a run folder of etcnet run: the reference's numbers are in its "
                          "summary.json, and every run folder's report.md has them beside the network's")
    if not need.exists():
        raise EtcnetError(f"{path}: not a run folder (no summary.json)")
    summary = json.loads(need.read_text())
    if not (path / SCENARIO_FILE).exists():
        raise EtcnetError(f"{path}: not a run folder of etcnet run (no {SCENARIO_FILE})")
    sc = scenario_from_args(str(path / SCENARIO_FILE), summary["rule"], summary["init"], force=True)
    summaries = {int(r["agent"]): r for r in read_jsonl(path / "agent_summaries.jsonl")}
    log = []
    if (path / "log.txt").exists():
        for line in (path / "log.txt").read_text().splitlines():
            m = _STAMP.match(line)
            if m:
                log.append((float(m.group(1)), m.group(2)))
    return RunFolder(path, summary, sc, summaries, read_jsonl(path / "events.jsonl"),
                     read_jsonl(path / "telemetry.jsonl"), log)
