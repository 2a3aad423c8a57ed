"""What the tests share: the repo's paths, the time limits, and ways to run and wait on etcnet."""

import os
import subprocess
from dataclasses import dataclass
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Limits:
    """Every time limit of the tests, in one place and generous (2 shared cores): a test waits
    on a structured event (a JSON line, a token, a reply, an exit) and fails only past these."""

    start: float = 90.0    # from launch to the first telemetry sample of a run
    run: float = 180.0     # a whole run of the paper's example at scale 4, report included
    event: float = 30.0    # one awaited event (a line in a file, a token, a process gone)
    command: float = 60.0  # a CLI command that must fail fast (bad input)


LIMITS = Limits()
SCENARIOS = REPO / "scenarios"


def random_graph(N: int, rng: np.random.Generator, p: float = 0.3) -> np.ndarray:
    """A weighted digraph with a directed spanning tree rooted at agent 1."""
    from devkit.graphs import random_digraph

    return random_digraph(N, rng, p, (0.5, 2.0))


def etcnet(*args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    """Run the CLI as a user would, in a subprocess."""
    return subprocess.run([sys.executable, "-m", "supervisor", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO, env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kw)


def wait_for(predicate, timeout: float, what: str, poll: float = 0.01):
    """Poll ``predicate`` (a file, a process) until it returns something truthy."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def lines(path: Path) -> list[str]:
    """Complete lines of a file another process is still appending to.

    A line without its newline is still being written, so it is left for the next read.
    """
    if not path.exists():
        return []
    text = path.read_text()
    return text[:text.rfind("\n") + 1].splitlines()


def telemetry_past(folder: Path, step: int, agent: int | None = None, tail: int = 30):
    """A ``wait_for`` predicate: a telemetry line of ``agent`` (any if None) at ``step`` or later
    among the last ``tail`` lines of the run folder's ``telemetry.jsonl``."""
    import json

    def check() -> bool:
        return any(json.loads(x)["step"] >= step and agent in (None, json.loads(x)["agent"])
                   for x in lines(folder / "telemetry.jsonl")[-tail:])
    return check


def jsonl_has(path: Path, **match):
    """A ``wait_for`` predicate: a line of the JSON-lines file ``path`` holding every item of
    ``match`` (the supervisor's ``lifecycle.jsonl``: ``agent=6, to="lost"``, ``router="lost"``)."""
    import json

    def check() -> bool:
        return any(match.items() <= json.loads(x).items() for x in lines(path))
    return check


def agent_pids(run_dir: Path) -> dict[int, int]:
    """PIDs the supervisor logged for its agents."""
    import re

    pids = {}
    for line in lines(run_dir / "log.txt"):
        m = re.search(r"agent (\d+): pid (\d+)", line)
        if m:
            pids[int(m.group(1))] = int(m.group(2))
    return pids


def assert_gone(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            continue
        # a zombie is gone for good once reaped; anything else is an orphan
        state = Path(f"/proc/{pid}/stat").read_text().split()[2] if Path(f"/proc/{pid}").exists() else "X"
        assert state in ("Z", "X"), f"process {pid} is still running (state {state})"


def odd_agent_out(ours: Path, theirs: list[str], run: str, out: Path, odd: int = 3
                  ) -> tuple[int, str, list[int]]:
    """An external supervisor of ``ours`` and six agents by hand, agent ``odd`` started with
    ``theirs`` (its scenario and flags) in place of ``ours``: the supervisor's exit code and
    stderr, and every agent's exit code (all are killed after); each agent's output is kept
    beside ``out``, in ``agent-<i>.out``."""
    from transport.config import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(ours), "--external",
                            "--run-id", run, "-l", endpoint, "--out", str(out), "--scale", "4"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    agents = [subprocess.Popen([sys.executable, "-m", "agent", *(theirs if i == odd else [str(ours)]),
                                "--id", str(i), "--run", run, "-e", endpoint], cwd=REPO,
                               stdout=(out.parent / f"agent-{i}.out").open("w"),
                               stderr=subprocess.STDOUT)
              for i in range(1, 7)]
    try:
        _, err = sup.communicate(timeout=LIMITS.run)
        codes = [a.wait(timeout=LIMITS.event) for a in agents]
    finally:
        for p in [sup, *agents]:
            p.kill()
    return sup.returncode, err, codes


def assert_equal_to_reference(s: dict, steps: int = 2000) -> None:
    """A complete run of ``steps`` steps (the paper's example: 2000): equal to the reference
    where no record was late, in consensus anyway.

    A late record (a host stall, a slow link) changes the control applied meanwhile, so only a
    run without one must match the reference's events and final error.
    """
    assert s["final_step"] == steps
    if sum(s["late_records"]) == 0:
        assert s["events"] == s["reference"]["events"]
        assert abs(s["consensus_error_final"] - s["reference"]["consensus_error_final"]) < 1e-9
    assert s["consensus_error_final"] < max(1e-2, 2 * s["reference"]["consensus_error_final"])
