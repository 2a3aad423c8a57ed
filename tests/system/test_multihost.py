"""Several hosts: network namespaces joined by veth pairs and a bridge.

Router in one namespace, agents 1-3 in a second, 4-6 in a third, the supervisor
in a fourth; they reach each other only through the namespaces' interfaces.
"""

import json
import shutil
import subprocess

import pytest

from tests.lib.runs import assert_equal_to_reference, assert_gone
from supervisor.credentials import make_secrets
from devkit.netns import HOSTS, ROUTER_PORT, Namespaces, run_across

pytestmark = [pytest.mark.slow, pytest.mark.netns]


def _bed(hosts=HOSTS):
    bed = Namespaces(hosts)
    try:
        bed.up()
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        bed.close()
        pytest.skip(f"network namespaces not permitted here: {exc}")
    yield bed
    bed.close()
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(ns in left for ns in bed.made), left


@pytest.fixture
def testbed():
    yield from _bed()


@pytest.fixture
def two_routers():
    yield from _bed(("router", "router2", "agentsA", "agentsB", "super"))


def test_two_routers_connected_to_each_other(two_routers, tmp_path):
    # agents 1-3 and the supervisor on one router, agents 4-6 on a second one that connects to
    # the first: every record between the halves crosses both routers
    out = tmp_path / "run"
    code, agents = run_across(two_routers, out, "tworouters1", scale=4)
    assert code == 0 and agents == [0] * 6, (tmp_path / "tworouters1.log").read_text()[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["agents_lost"] == [] and s["consensus_error_final"] < 1e-2
    assert_equal_to_reference(s)
    two_routers.close()
    assert_gone([p.pid for p in two_routers.procs])


def test_paper_example_across_four_hosts(testbed, tmp_path):
    out = tmp_path / "run"
    code, agents = run_across(testbed, out, "multihost1", scale=4)
    assert code == 0 and agents == [0] * 6, (tmp_path / "multihost1.log").read_text()[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["agents_lost"] == [] and s["consensus_error_final"] < 1e-2
    assert_equal_to_reference(s)
    testbed.close()
    assert_gone([p.pid for p in testbed.procs])


@pytest.mark.skipif(shutil.which("nft") is None, reason="nftables (nft) is not installed")
def test_50_ms_delay_and_5_percent_loss_still_reach_consensus(testbed, tmp_path):
    out = tmp_path / "run"
    code, agents = run_across(testbed, out, "netem1", scale=1, delay_ms=50, loss=0.05)
    assert code == 0 and agents == [0] * 6, (tmp_path / "netem1.log").read_text()[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["final_step"] == 2000 and s["agents_lost"] == []
    assert sum(s["late_records"]) > 0           # 50 ms is five steps: every record is late
    assert s["consensus_error_final"] < 1e-2 and s["settle_time"] is not None
    assert sum(s["unrecovered"]) == 0           # every gap, if any, was refetched
    assert min(c["rtt"] for c in s["clocks"].values()) > 0.09  # 4 proxy hops of 25 ms
    testbed.close()
    assert_gone([p.pid for p in testbed.procs])


def test_secure_run_across_four_hosts(testbed, tmp_path):
    out = tmp_path / "run"
    code, agents = run_across(testbed, out, "multisecure1", scale=4, secure=tmp_path / "secrets")
    assert code == 0 and agents == [0] * 6, (tmp_path / "multisecure1.log").read_text()[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["agents_lost"] == [] and s["rejected"] == {}
    assert_equal_to_reference(s)
    # from the supervisor's host: with the supervisor's credentials a session opens, without
    # any it is refused (exit 3), so the refusal is the router's, not the network's
    for creds, expected in ((tmp_path / "secrets" / "supervisor.cred", 0), (None, 3)):
        extra = (f"client_credentials(*read_credentials(Path({str(creds)!r})))" if creds else "()")
        probe = ("import sys, zenoh; from pathlib import Path; "
                 "from transport.config import make_config; "
                 "from supervisor.credentials import read_credentials; "
                 "from transport.settings import client_credentials; "
                 f"c = make_config('client', ['tcp/{testbed.addr['router']}:{ROUTER_PORT}'], [], None, [], "
                 f"{extra}); c.insert_json5('connect/timeout_ms', '2000')\n"
                 "try:\n    zenoh.open(c).close()\nexcept zenoh.ZError:\n    sys.exit(3)")
        probe_proc = testbed.spawn("super", ["-c", probe], subprocess.DEVNULL)
        assert probe_proc.wait(timeout=30) == expected, creds
    testbed.close()
    assert_gone([p.pid for p in testbed.procs])


@pytest.fixture
def testbed5():
    yield from _bed(HOSTS + ("watcher",))


def test_watch_a_secure_run_from_a_fifth_host(testbed5, tmp_path):
    """etcnet watch in its own namespace sees the run's telemetry and never disturbs it."""
    secrets = make_secrets(tmp_path / "secrets", 6)
    endpoint = f"tcp/{testbed5.addr['router']}:{ROUTER_PORT}"
    log = (tmp_path / "watch.log").open("w")
    watcher = testbed5.spawn("watcher", ["-m", "supervisor", "watch", "watch1", "-e", endpoint,
                                         "--credentials", str(secrets.cred("supervisor")),
                                         "--for", "200"], log)
    out = tmp_path / "run"
    code, agents = run_across(testbed5, out, "watch1", scale=4, secure=tmp_path / "secrets")
    assert code == 0 and agents == [0] * 6, (tmp_path / "watch1.log").read_text()[-3000:]
    assert watcher.wait(timeout=60) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["rejected"] == {} and s["rejected_at_supervisor"] == {}
    assert_equal_to_reference(s)  # the watcher changed nothing
    seen = (tmp_path / "watch.log").read_text().splitlines()
    dash = [line for line in seen if line.startswith("t=")]
    # every agent seen alive while it ran; the last line, drawn once every summary is in, may
    # come after the supervisor's stop has let some agents go (their tokens with them)
    assert "err@20.00" in dash[-1] and any("alive 6/6" in line for line in dash), seen[-5:]
    assert f"events {s['events_total']} " in dash[-1]
    # it may join after the t = 0 records (it starts with the router), never after the start
    records, rest = seen[-1].removeprefix("watch: ").split(" records, ")
    assert s["events_total"] <= int(records) <= s["events_total"] + 6, seen[-1]
    assert rest.startswith("6 summaries, 0 rejected"), seen[-1]
    testbed5.close()
    assert_gone([p.pid for p in testbed5.procs])
