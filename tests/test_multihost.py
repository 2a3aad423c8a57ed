"""Several hosts: network namespaces joined by veth pairs and a bridge.

Router in one namespace, agents 1-3 in a second, 4-6 in a third, the supervisor
in a fourth; they reach each other only through the namespaces' interfaces.
"""

import json
import os
import signal
import subprocess
import sys

import pytest

from tests.conftest import REPO, SCENARIOS, assert_gone

pytestmark = [pytest.mark.slow, pytest.mark.netns]

SUBNET = "10.231.7"
HOSTS = ("router", "agentsA", "agentsB", "super")


def _ip(*args: str, ns: str | None = None) -> None:
    cmd = ["ip", "netns", "exec", ns, "ip", *args] if ns else ["ip", *args]
    subprocess.run(cmd, check=True, capture_output=True, timeout=20)


class Namespaces:
    """Namespaces ``etc<pid><host>`` on a bridge in a switch namespace; removed on close."""

    def __init__(self) -> None:
        tag = f"etc{os.getpid() % 100000}"
        self.switch = f"{tag}sw"
        self.ns = {h: f"{tag}{h[:5]}{k}" for k, h in enumerate(HOSTS)}
        self.addr = {h: f"{SUBNET}.{k + 1}" for k, h in enumerate(HOSTS)}
        self.made: list[str] = []
        self.procs: list[subprocess.Popen] = []

    def up(self) -> None:
        _ip("netns", "add", self.switch)
        self.made.append(self.switch)
        _ip("link", "add", "br0", "type", "bridge", ns=self.switch)
        _ip("link", "set", "br0", "up", ns=self.switch)
        for k, host in enumerate(HOSTS):
            ns = self.ns[host]
            _ip("netns", "add", ns)
            self.made.append(ns)
            inner, outer = f"eth{k}x{os.getpid() % 1000}", f"sw{k}x{os.getpid() % 1000}"
            _ip("link", "add", inner, "type", "veth", "peer", "name", outer)
            _ip("link", "set", inner, "netns", ns)
            _ip("link", "set", outer, "netns", self.switch)
            _ip("link", "set", outer, "master", "br0", "up", ns=self.switch)
            _ip("addr", "add", f"{self.addr[host]}/24", "dev", inner, ns=ns)
            _ip("link", "set", inner, "up", ns=ns)
            _ip("link", "set", "lo", "up", ns=ns)

    def spawn(self, host: str, argv: list[str], log) -> subprocess.Popen:
        proc = subprocess.Popen(["ip", "netns", "exec", self.ns[host], sys.executable, *argv],
                                cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.procs.append(proc)
        return proc

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "delete", ns], capture_output=True, timeout=20)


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


def test_paper_example_across_four_hosts(testbed, tmp_path):
    run, router = "multihost1", f"tcp/{testbed.addr['router']}:7447"
    scenario = str(SCENARIOS / "paper.toml")
    logs = (tmp_path / "logs.txt").open("w")
    testbed.spawn("router", ["-m", "supervisor", "router", "-l", router], logs)
    agents = [testbed.spawn("agentsA" if i <= 3 else "agentsB",
                            ["-m", "agent", scenario, "--id", str(i), "--run", run, "-e", router], logs)
              for i in range(1, 7)]
    out = tmp_path / "run"
    sup = testbed.spawn("super", ["-m", "supervisor", "run", scenario, "--external", "--run-id", run,
                                  "-e", router, "--scale", "4", "--out", str(out)], logs)
    assert sup.wait(timeout=180) == 0, (tmp_path / "logs.txt").read_text()[-3000:]
    for a in agents:
        assert a.wait(timeout=30) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["final_step"] == 2000 and s["agents_lost"] == []
    assert s["consensus_error_final"] < 1e-2
    if sum(s["late_records"]) == 0:
        assert s["events"] == s["reference"]["events"]
        assert abs(s["consensus_error_final"] - s["reference"]["consensus_error_final"]) < 1e-9
    testbed.close()
    assert_gone([p.pid for p in testbed.procs])
