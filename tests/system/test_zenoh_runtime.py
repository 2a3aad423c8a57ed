"""etcnet's sessions run Zenoh's rx work on its app runtime, unless the user set ZENOH_RUNTIME.

A child process (tests/lib/zenoh_pair.py) makes its configuration with etcnet's settings
(transport/config.py ``make_config``), opens a router and a client, delivers one sample from the client to the
router's subscriber and lists its own threads by name. With etcnet's default there is no ``rx-``
thread (the handover of transport/settings.py ``RUNTIME``); with the user's own
``ZENOH_RUNTIME`` asking for one rx worker there is exactly one: the check can fail both ways.
"""

import os

import pytest

from tests.lib.zenoh_pair import pair

pytestmark = pytest.mark.slow


def _child(runtime: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    if runtime is not None:
        env["ZENOH_RUNTIME"] = runtime
    return pair([], 1, env)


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
