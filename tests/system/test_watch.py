"""A run as a user finds it from outside: `pgrep -af etcnet` names every process, and
`etcnet watch` joining mid-run learns the run from its supervisor and counts from its t0."""

import re
import subprocess
import sys

import pytest

from tests.lib.runs import LIMITS, REPO, SCENARIOS, assert_gone, etcnet, telemetry_past, wait_for
from transport.config import free_port

pytestmark = pytest.mark.slow
RUN = "watched23"
JOIN_STEP = 800  # t = 8 s of ring10's 30 (scale 1): well into the run


@pytest.fixture(scope="module")
def ring10_run(tmp_path_factory):
    """ring10 (N = 10, T = 30 s) at scale 1, past step JOIN_STEP: (endpoint, run folder, process)."""
    out = tmp_path_factory.mktemp("ring10") / "run"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "ring10.toml"),
                             "--scale", "1", "--run-id", RUN, "-l", endpoint, "--out", str(out)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(telemetry_past(out, JOIN_STEP), LIMITS.start, f"telemetry past step {JOIN_STEP}")
        yield endpoint, out, proc
    finally:
        proc.kill()
        proc.wait()
    assert_gone([proc.pid])


def test_pgrep_lists_the_supervisor_and_every_agent_by_id(ring10_run):
    found = subprocess.run(["pgrep", "-af", "etcnet"], capture_output=True, text=True).stdout
    ours = [line.split(" ", 1)[1] for line in found.splitlines() if f"run {RUN}" in line]
    print("\n" + "\n".join(ours))
    assert sum(t.startswith(f"etcnet supervisor run {RUN} (ring10, predictor, N = 10)") for t in ours) == 1
    agents = sorted(int(m.group(1)) for t in ours if (m := re.fullmatch(rf"etcnet agent (\d+) run {RUN}", t)))
    assert agents == list(range(1, 11)), ours


def test_watch_mid_run_learns_the_run_and_counts_from_its_t0(ring10_run):
    endpoint, _, _ = ring10_run
    res = etcnet("watch", RUN, "-e", endpoint, "--for", "3", timeout=LIMITS.command)
    assert res.returncode == 0, res.stderr
    out = res.stdout.splitlines()
    assert f"watching run {RUN} (ring10, predictor, N = 10, T = 30 s)" in out[0], out[:3]
    dash = [line for line in out if line.startswith("t=")]
    assert dash and all("/30s" in line and "/10 " in line for line in dash), dash
    for line in dash:
        t, wall = map(float, re.search(r"t=\s*([\d.]+)/30s .* wall ([\d.]+)s", line).groups())
        if t >= JOIN_STEP / 100:
            # wall time of the run, not of the watcher (which joined after t = 8 s)
            assert wall >= 0.9 * t, line
    print(f"\n{dash[-1]}")


def test_every_file_of_the_run_folder_is_listed_in_docs_observing(ring10_run):
    _, out, proc = ring10_run
    assert proc.wait(timeout=LIMITS.run) == 0
    doc = (REPO / "docs" / "observing.md").read_text()
    table = doc[doc.index("## The run folder"):doc.index("**`summary.json`**")]
    # the first cell of each row of the table names its files
    listed = {name for row in table.splitlines() if row.startswith("| `")
              for name in re.findall(r"`([^`]+)`", row.split("|")[1])}
    for entry in out.iterdir():
        name = {"agents": "agents/agent-<i>.log"}.get(entry.name, entry.name) + \
            ("/" if entry.is_dir() and entry.name != "agents" else "")
        assert name in listed, (name, sorted(listed))
