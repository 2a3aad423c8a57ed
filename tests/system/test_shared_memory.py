"""etcnet's sessions use no Zenoh shared memory, even for a put above Zenoh's 3 KB threshold.

A child process (tests/lib/zenoh_pair.py) opens a router and a client with etcnet's settings
(transport/settings.py), the client puts 64 KB (a summary's size at N = 100) once the router's
subscriber matches, and the child counts the ``.zenoh`` shared-memory files it has mapped once
the sample has arrived. With ``--cfg transport/shared_memory/enabled:true`` the same child maps
them: the count can fail.
"""

import pytest

from tests.lib.zenoh_pair import pair

pytestmark = pytest.mark.slow


def _child(cfg: list[str]) -> dict:
    return pair(cfg, 65536)


def test_a_put_above_the_threshold_maps_no_shared_memory():
    default = _child([])
    assert default["delivered"]
    assert default["maps"] == 0


def test_the_check_sees_shared_memory_when_it_is_turned_on():
    on = _child(["transport/shared_memory/enabled:true"])
    assert on["delivered"]
    assert on["maps"] > 0
