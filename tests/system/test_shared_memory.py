"""etcnet's sessions use no Zenoh shared memory, even for a put above Zenoh's 3 KB threshold.

A child process opens a router and a client with etcnet's settings (transport/settings.py), the
client puts 64 KB (a summary's size at N = 100) once the router's subscriber matches, and the
child counts the ``.zenoh`` shared-memory files it has mapped once the sample has arrived. With
``--cfg transport/shared_memory/enabled:true`` the same child maps them: the count can fail.
"""

import json
import subprocess
import sys

import pytest

from tests.lib.runs import REPO

pytestmark = pytest.mark.slow

CHILD = r"""
import json, sys, threading
import zenoh
from transport.config import free_port, make_config
cfg = json.loads(sys.argv[1])
ep = f"tcp/127.0.0.1:{free_port()}"
router = zenoh.open(make_config("router", [], [ep], None, cfg))
client = zenoh.open(make_config("client", [ep], [], None, cfg))
got, matched = threading.Event(), threading.Event()
sub = router.declare_subscriber("shm/check", lambda sample: got.set())
pub = client.declare_publisher("shm/check")
listener = pub.declare_matching_listener(lambda status: status.matching and matched.set())
if pub.matching_status.matching:
    matched.set()
ok = matched.wait(10)
pub.put(bytes(65536))
ok = ok and got.wait(10)
maps = sum(".zenoh" in line for line in open("/proc/self/maps"))
listener.undeclare(); sub.undeclare(); pub.undeclare(); client.close(); router.close()
print(json.dumps({"delivered": ok, "maps": maps}))
"""


def _child(cfg: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(cfg)], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_put_above_the_threshold_maps_no_shared_memory():
    default = _child([])
    assert default["delivered"]
    assert default["maps"] == 0


def test_the_check_sees_shared_memory_when_it_is_turned_on():
    on = _child(["transport/shared_memory/enabled:true"])
    assert on["delivered"]
    assert on["maps"] > 0
