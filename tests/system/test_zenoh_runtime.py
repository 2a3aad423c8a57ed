"""etcnet's sessions run Zenoh's rx work on its app runtime, unless the user set ZENOH_RUNTIME.

A child process makes its configuration with etcnet's settings (transport/config.py
``make_config``), opens a router and a client, delivers one sample from the client to the
router's subscriber and lists its own threads by name. With etcnet's default there is no ``rx-``
thread (the handover of transport/settings.py ``RUNTIME``); with the user's own
``ZENOH_RUNTIME`` asking for one rx worker there is exactly one: the check can fail both ways.
"""

import json
import os
import subprocess
import sys

import pytest

from tests.lib.runs import REPO

pytestmark = pytest.mark.slow

CHILD = r"""
import json, os, threading
import zenoh
from transport.config import free_port, make_config
ep = f"tcp/127.0.0.1:{free_port()}"
router = zenoh.open(make_config("router", [], [ep], None, []))
client = zenoh.open(make_config("client", [ep], [], None, []))
got, matched = threading.Event(), threading.Event()
sub = router.declare_subscriber("runtime/check", lambda sample: got.set())
pub = client.declare_publisher("runtime/check")
listener = pub.declare_matching_listener(lambda status: status.matching and matched.set())
if pub.matching_status.matching:
    matched.set()
ok = matched.wait(10)
pub.put(b"x")
ok = ok and got.wait(10)
names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
listener.undeclare(); sub.undeclare(); pub.undeclare(); client.close(); router.close()
print(json.dumps({"delivered": ok, "names": names, "env": os.environ.get("ZENOH_RUNTIME")}))
"""


def _child(runtime: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    if runtime is not None:
        env["ZENOH_RUNTIME"] = runtime
    out = subprocess.run([sys.executable, "-c", CHILD], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _rx(names: list[str]) -> list[str]:
    return [n for n in names if n.startswith("rx-")]


def test_the_rx_runtime_is_handed_over_to_the_app_runtime():
    from transport.settings import RUNTIME

    got = _child(None)
    assert got["delivered"]
    assert got["env"] == RUNTIME
    assert _rx(got["names"]) == []
    assert any(n.startswith("app-") for n in got["names"])


def test_a_runtime_the_user_set_is_kept():
    got = _child("(rx: (worker_threads: 1))")
    assert got["delivered"]
    assert got["env"] == "(rx: (worker_threads: 1))"
    assert _rx(got["names"]) == ["rx-0"]
