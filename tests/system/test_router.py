"""``etcnet router --exit-after-run``: a router that serves one run ends with its supervisor."""

import subprocess
import sys

import pytest
import zenoh

from protocol.wire import keys
from transport.config import free_port, make_config
from tests.lib.runs import REPO

pytestmark = pytest.mark.slow


def _router(*flags: str) -> tuple[subprocess.Popen, int]:
    """An ``etcnet router`` on a free port with ``flags``, once it says it listens."""
    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l",
                               f"tcp/127.0.0.1:{port}", *flags], cwd=REPO,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = router.stdout.readline()
    assert "listening" in line, line
    return router, port


def test_router_exits_0_once_the_runs_supervisor_has_come_and_gone():
    router, port = _router("--exit-after-run", "r1")
    try:
        conf = make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])
        with zenoh.open(conf) as s:
            # another run's supervisor coming and going is none of its business
            s.liveliness().declare_token(keys.supervisor_alive("r0")).undeclare()
            token = s.liveliness().declare_token(keys.supervisor_alive("r1"))
            # the router has seen it once a liveliness query through it answers
            assert list(s.liveliness().get(keys.supervisor_alive("r1"), timeout=5.0))
            assert router.poll() is None
            token.undeclare()
            assert router.wait(timeout=20) == 0
        assert "supervisor of run r1 is gone" in router.stdout.read()
    finally:
        router.kill()
        router.wait()


def test_router_under_rt_priority_puts_its_zenoh_threads_under_fifo():
    import os

    router, _port = _router("--rt-priority", "3")
    try:
        line = router.stdout.readline()
        assert "Zenoh threads under SCHED_FIFO at priority 3" in line, line
        task = f"/proc/{router.pid}/task"
        policy = {}
        for tid in os.listdir(task):
            with open(f"{task}/{tid}/comm") as f:
                policy[f.read().strip()] = os.sched_getscheduler(int(tid))
        assert any(name.startswith("app-") for name in policy), policy
        for name, p in policy.items():  # Zenoh's threads under FIFO, its Python threads not
            assert (p == os.SCHED_FIFO) == name.startswith(("rx-", "tx-", "app-", "acc-", "net-")), policy
    finally:
        router.terminate()
        router.wait(timeout=20)
