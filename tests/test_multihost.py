"""Several hosts: network namespaces joined by veth pairs and a bridge.

Router in one namespace, agents 1-3 in a second, 4-6 in a third, the supervisor
in a fourth; they reach each other only through the namespaces' interfaces.
"""

import json
import shutil
import subprocess

import pytest

from tests.conftest import assert_equal_to_reference, assert_gone
from tests.netns import ROUTER_PORT, Namespaces, run_across

pytestmark = [pytest.mark.slow, pytest.mark.netns]

@pytest.fixture
def testbed():
    bed = Namespaces()
    try:
        bed.up()
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        bed.close()
        pytest.skip(f"network namespaces not permitted here: {exc}")
    yield bed
    bed.close()
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(ns in left for ns in bed.made), left


def test_two_routers_connected_to_each_other(tmp_path):
    # agents 1-3 and the supervisor on one router, agents 4-6 on a second one that connects to
    # the first: every record between the halves crosses both routers
    bed = Namespaces(("router", "router2", "agentsA", "agentsB", "super"))
    try:
        bed.up()
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        bed.close()
        pytest.skip(f"network namespaces not permitted here: {exc}")
    try:
        out = tmp_path / "run"
        code, agents = run_across(bed, out, "tworouters1", scale=4)
        assert code == 0 and agents == [0] * 6, (tmp_path / "tworouters1.log").read_text()[-3000:]
        s = json.loads((out / "summary.json").read_text())
        assert s["agents_lost"] == [] and s["consensus_error_final"] < 1e-2
        assert_equal_to_reference(s)
    finally:
        bed.close()
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(ns in left for ns in bed.made), left
    assert_gone([p.pid for p in bed.procs])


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
                 "from supervisor.session import make_config; "
                 "from supervisor.secrets import read_credentials; "
                 "from protocol.netconfig import client_credentials; "
                 f"c = make_config('client', ['tcp/{testbed.addr['router']}:{ROUTER_PORT}'], [], None, [], "
                 f"{extra}); c.insert_json5('connect/timeout_ms', '2000')\n"
                 "try:\n    zenoh.open(c).close()\nexcept zenoh.ZError:\n    sys.exit(3)")
        probe_proc = testbed.spawn("super", ["-c", probe], subprocess.DEVNULL)
        assert probe_proc.wait(timeout=30) == expected, creds
    testbed.close()
    assert_gone([p.pid for p in testbed.procs])
