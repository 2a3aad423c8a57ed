"""A child process for the session-settings tests: a router and a client with etcnet's settings.

``python -m tests.lib.zenoh_pair CFG SIZE``: both sessions' configurations are made with
transport/config.py ``make_config`` and the ``--cfg`` entries ``CFG`` (a JSON list); the client
puts ``SIZE`` bytes once the router's subscriber matches. Printed as one JSON line once the sample
has arrived (or 10 s passed): ``delivered``, the ``.zenoh`` shared-memory mappings of this
process, its threads' names and the ``ZENOH_RUNTIME`` it ran with.
"""

import json
import os
import subprocess
import sys
import threading

from tests.lib.runs import REPO


def pair(cfg: list[str], size: int, env: dict[str, str] | None = None) -> dict:
    """Run the child (in ``env``, or this process's environment) and return what it printed."""
    out = subprocess.run([sys.executable, "-m", "tests.lib.zenoh_pair", json.dumps(cfg), str(size)],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(cfg: list[str], size: int) -> None:
    import zenoh  # the child's only: the tests that call pair() never load Zenoh for it

    from transport.config import free_port, make_config
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.open(make_config("router", [], [ep], None, cfg))
    client = zenoh.open(make_config("client", [ep], [], None, cfg))
    got, matched = threading.Event(), threading.Event()
    sub = router.declare_subscriber("pair/check", lambda sample: got.set())
    pub = client.declare_publisher("pair/check")
    listener = pub.declare_matching_listener(lambda status: status.matching and matched.set())
    if pub.matching_status.matching:
        matched.set()
    ok = matched.wait(10)
    pub.put(bytes(size))
    ok = ok and got.wait(10)
    maps = sum(".zenoh" in line for line in open("/proc/self/maps"))
    names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
    listener.undeclare(); sub.undeclare(); pub.undeclare(); client.close(); router.close()
    print(json.dumps({"delivered": ok, "maps": maps, "names": names,
                      "env": os.environ.get("ZENOH_RUNTIME")}))


if __name__ == "__main__":
    main(json.loads(sys.argv[1]), int(sys.argv[2]))
