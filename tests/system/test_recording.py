"""run.mcap, the live Foxglove server, replay and compare, on a real network run of the paper."""

import contextlib
import json
import re
import subprocess
import sys
from collections import Counter

import pytest

from tests.lib.runs import REPO, SCENARIOS, etcnet, lines

pytestmark = pytest.mark.slow

def _watch_foxglove(port: int, topics: set[str], timeout: float = 30.0):
    """etcnet foxglove-probe's client: server info, advertised channels, one message of each topic."""
    from supervisor.tools.foxglove_client import probe

    seen = probe(f"ws://127.0.0.1:{port}", topics, timeout=timeout)
    assert not seen.timed_out, (sorted(seen.data), topics)
    return seen


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """The paper at scale 4 with --foxglove 0, watched by a websocket client while it runs."""
    out = tmp_path_factory.mktemp("rec") / "run"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                             "--scale", "4", "--out", str(out), "--foxglove", "0"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        port = None
        for line in proc.stdout:
            m = re.search(r"foxglove: serving ws://127\.0\.0\.1:(\d+)", line)
            if m:
                port = int(m.group(1))
                break
        assert port, "no foxglove line"
        seen = _watch_foxglove(port, {"/network/consensus", "/agent/1/state", "/agent/3/counters"})
        rest = proc.stdout.read()
        assert proc.wait(timeout=120) == 0, rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return out, json.loads((out / "summary.json").read_text()), seen


def test_foxglove_live_server_serves_the_run(live_run):
    out, summary, seen = live_run
    assert seen.info["name"] == "etcnet"
    ch = seen.channels["/network/consensus"]
    assert ch["encoding"] == "json" and ch["schemaName"] == "etcnet.ConsensusError"
    assert "error" in json.loads(ch["schema"])["properties"]
    assert {"/agent/1/state", "/agent/3/counters"} <= set(seen.channels)
    log_time, msg = seen.data["/network/consensus"]
    assert log_time == round(msg["t"] * 1e9) and msg["error"] > 0 and msg["wall"] > 1e9
    _, state = seen.data["/agent/1/state"]
    assert state["agent"] == 1 and len(state["x"]) == 2 and state["threshold"] > 0
    assert seen.data["/agent/3/counters"][1]["agent"] == 3


def _read_mcap(path):
    from mcap.reader import make_reader

    count, first = Counter(), {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            count[channel.topic] += 1
            first.setdefault(channel.topic, (schema, channel, message))
            if channel.topic == "/network/consensus":
                first.setdefault("consensus_steps", set()).add(json.loads(message.data)["step"])
        attachments = {a.name for a in make_reader(open(path, "rb")).iter_attachments()}
    return count, first, attachments


def test_run_mcap_counts_match_the_summary(live_run):
    out, summary, _ = live_run
    count, first, attachments = _read_mcap(out / "run.mcap")
    for i, n in enumerate(summary["events"], start=1):
        assert count[f"/agent/{i}/event"] == n, i
    assert count["/network/events"] == summary["events_total"]
    telemetry = [json.loads(line) for line in lines(out / "telemetry.jsonl")]
    instants = {r["step"] for r in telemetry}
    assert first["consensus_steps"] == instants and count["/network/consensus"] == len(instants)
    for i in range(1, 7):
        assert count[f"/agent/{i}/counters"] == sum(r["agent"] == i for r in telemetry)
        assert count[f"/agent/{i}/state"] == len(instants)
    log = lines(out / "log.txt")
    assert "wrote run.mcap" in log[-1]  # the one line written after the recording
    assert count["/log"] == len(log) - 1
    busiest = 1 + summary["events"].index(max(summary["events"]))
    schema, channel, message = first[f"/agent/{busiest}/event"]
    assert schema.encoding == "jsonschema" and schema.name == "etcnet.AgentEvent"
    ev = json.loads(message.data)
    assert message.log_time == round(ev["t"] * 1e9) and len(ev["thetahat"]) == 10
    mine = next(json.loads(line) for line in lines(out / "agent_summaries.jsonl")
                if json.loads(line)["agent"] == busiest)
    assert ev["step"] == mine["event_steps"][0]  # sim-time order: the first event first
    assert {"summary.json", "scenario.toml", "agent_summaries.jsonl"} <= attachments


def test_replay_reproduces_the_report(live_run, tmp_path):
    out, summary, _ = live_run
    res = etcnet("replay", str(out), "--out", str(tmp_path / "again"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "again" / "report.md").read_text() == (out / "report.md").read_text()
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert again == summary
    assert "t=" in res.stdout and "err@20.00" in res.stdout  # the dashboard, played to the end
    res = etcnet("replay", str(out / "run.mcap"), "--out", str(tmp_path / "from-mcap"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "from-mcap" / "report.md").read_text() == (out / "report.md").read_text()


def test_compare_prints_both_runs_and_the_difference(live_run, tmp_path):
    from tests.lib.synthetic import write_run

    out, summary, _ = live_run
    ref = write_run(tmp_path / "reference", scenario=SCENARIOS / "paper.toml", rule="predictor")
    fig = tmp_path / "overlay.png"
    res = etcnet("compare", str(out), str(ref), "--figure", str(fig))
    assert res.returncode == 0, res.stderr
    other = json.loads((ref / "summary.json").read_text())
    row = next(line for line in res.stdout.splitlines() if line.startswith("events after t = 0"))
    a, b, diff = row.split()[-3:]
    assert (int(a), int(b), int(diff)) == (summary["events_total"], other["events_total"],
                                          other["events_total"] - summary["events_total"])
    row = next(line for line in res.stdout.splitlines() if line.startswith("final consensus error"))
    a, b, diff = (float(v) for v in row.split()[-3:])
    assert a == pytest.approx(summary["consensus_error_final"], rel=1e-3)
    assert diff == pytest.approx(other["consensus_error_final"] - summary["consensus_error_final"],
                                 rel=1e-2, abs=1e-6)
    assert fig.stat().st_size > 10_000


@contextlib.contextmanager
def _replaying_into_foxglove(out, folder, speed: str):
    """``etcnet replay --foxglove 0`` of ``out`` at ``speed``: its port, then its clean exit."""
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "replay", str(out), "--out",
                             str(folder), "--speed", speed, "--foxglove", "0"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        yield int(re.search(r"ws://127\.0\.0\.1:(\d+)", proc.stdout.readline()).group(1))
        assert proc.wait(timeout=120) == 0, proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_replay_into_foxglove(live_run, tmp_path):
    out, summary, _ = live_run
    with _replaying_into_foxglove(out, tmp_path / "again", "2") as port:
        busiest = 1 + summary["events"].index(max(summary["events"]))
        seen = _watch_foxglove(port, {"/network/events", f"/agent/{busiest}/event"})
    _, ev = seen.data[f"/agent/{busiest}/event"]
    steps = json.loads(next(line for line in lines(out / "agent_summaries.jsonl")
                            if json.loads(line)["agent"] == busiest))["event_steps"]
    assert ev["step"] in steps and len(ev["thetahat"]) == 10
    assert seen.data["/network/events"][1]["total"] >= 1


def test_foxglove_port_taken_is_a_clear_error(live_run, tmp_path):
    import foxglove

    out, _, _ = live_run
    server = foxglove.start_server(port=0, context=foxglove.Context())
    port = server.port
    try:
        res = etcnet("replay", str(out), "--out", str(tmp_path / "r"), "--foxglove", str(port))
    finally:
        server.stop()
    assert res.returncode == 2 and f"--foxglove {port}: cannot serve" in res.stderr


def test_foxglove_probe_lists_the_channels_and_prints_messages(live_run, tmp_path):
    """`etcnet foxglove-probe`: a --foxglove server checked without the Foxglove app."""
    out, _, _ = live_run
    with _replaying_into_foxglove(out, tmp_path / "again", "4") as port:
        res = etcnet("foxglove-probe", f"ws://127.0.0.1:{port}", "--topic", "/network/consensus",
                     "--timeout", "30")
    assert res.returncode == 0, res.stderr
    said = res.stdout.splitlines()
    assert any(line.startswith("channel /agent/6/state (") for line in said), said[:20]
    assert any(line.startswith("/network/consensus t=") for line in said), said[-5:]
    assert re.fullmatch(r"foxglove-probe: \d+ channels, \d+ messages", said[-1]), said[-1]


def test_replay_at_a_speed_draws_the_figures_while_it_plays(live_run, tmp_path, monkeypatch):
    """--speed S plays T / S of wall time, and the figures are drawn meanwhile, not after."""
    import time
    from pathlib import Path

    from supervisor.view import playback

    out, summary, _ = live_run
    spans: dict[str, tuple[float, float]] = {}

    def timed(name, f):
        def wrapper(*a, **k):
            began = time.monotonic()
            try:
                return f(*a, **k)
            finally:
                spans[name] = (began, time.monotonic())
        return wrapper

    monkeypatch.setattr(playback, "play", timed("play", playback.play))
    monkeypatch.setattr(playback, "rerender", timed("render", playback.rerender))
    began = time.monotonic()
    _, net = playback.replay(Path(out), tmp_path / "again", speed=4.0)
    took = time.monotonic() - began
    play, render = (spans[k][1] - spans[k][0] for k in ("play", "render"))
    print(f"\nreplay --speed 4 of T = 20 s: {took:.2f} s (play {play:.2f} s, figures and report "
          f"{render:.2f} s meanwhile)")
    assert net == summary
    assert 20 / 4 - 0.05 <= play < 20 / 4 + 2.0  # the pacing: T / S
    assert spans["render"][0] < spans["play"][1]  # drawn while it played
    assert took < play + render - 0.5 * min(play, render)
