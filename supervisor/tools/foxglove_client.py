"""``etcnet foxglove-probe [URL]``: check a ``--foxglove`` server without the Foxglove app.

A plain WebSocket client of the Foxglove protocol (subprotocol ``foxglove.sdk.v1``, what the
SDK's server of ``etcnet run``/``watch``/``replay --foxglove`` speaks): it reads the server's
info and advertised channels, subscribes, and takes messages (opcode 1: subscription id, log
time in ns, JSON payload) until it has one of each wanted topic, or ``count`` messages of any.
"""

from __future__ import annotations

import asyncio
import json
import struct
from dataclasses import dataclass, field
from typing import Callable

SUBPROTOCOL = "foxglove.sdk.v1"  # what the SDK's server (foxglove-sdk 0.30) accepts
MESSAGE_DATA = 1  # the binary opcode of a message on a subscription


@dataclass
class Seen:
    """What the probe saw: the server's info, every channel by topic, messages by topic."""

    info: dict | None = None
    channels: dict[str, dict] = field(default_factory=dict)
    data: dict[str, tuple[int, dict]] = field(default_factory=dict)  # the first of each topic
    messages: int = 0
    timed_out: bool = False

    def enough(self, topics: set[str] | None, count: int) -> bool:
        return set(self.data) >= topics if topics else self.messages >= count


def probe(url: str, topics: set[str] | None = None, count: int = 5, timeout: float = 10.0,
          say: Callable[[str], None] = lambda line: None) -> Seen:
    """Listen at ``url`` until one message of each of ``topics`` (all topics when None: until
    ``count`` messages) or ``timeout`` s (``timed_out``); OSError when nothing answers."""
    seen = Seen()
    try:
        asyncio.run(asyncio.wait_for(_listen(url, topics, count, seen, say), timeout))
    except TimeoutError:
        seen.timed_out = True
    return seen


async def _listen(url: str, topics: set[str] | None, count: int, seen: Seen,
                  say: Callable[[str], None]) -> None:
    import websockets

    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
        subscribed: dict[int, str] = {}
        while not seen.enough(topics, count):
            msg = await ws.recv()
            if isinstance(msg, bytes):
                _take(msg, subscribed, seen, say)
                continue
            op = json.loads(msg)
            if op["op"] == "serverInfo":
                seen.info = op
                say(f"server {op.get('name')!r}, capabilities {op.get('capabilities', [])}")
            elif op["op"] == "advertise":
                new = _advertised(op["channels"], topics, subscribed, seen, say)
                if new:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))


def _advertised(channels: list[dict], topics: set[str] | None, subscribed: dict[int, str],
                seen: Seen, say: Callable[[str], None]) -> list[dict]:
    """Note each channel; the subscriptions to ask for (one per wanted channel)."""
    new = []
    for ch in channels:
        seen.channels[ch["topic"]] = ch
        say(f"channel {ch['topic']} ({ch.get('schemaName')}, {ch.get('encoding')})")
        if topics is None or ch["topic"] in topics:
            subscribed[ch["id"]] = ch["topic"]
            new.append({"id": ch["id"], "channelId": ch["id"]})
    return new


def _take(msg: bytes, subscribed: dict[int, str], seen: Seen, say: Callable[[str], None]) -> None:
    if msg[0] != MESSAGE_DATA:
        return
    sub, log_time = struct.unpack_from("<IQ", msg, 1)
    topic, payload = subscribed.get(sub, f"subscription {sub}"), json.loads(msg[13:])
    seen.messages += 1
    seen.data.setdefault(topic, (log_time, payload))
    say(f"{topic} t={log_time / 1e9:.3f} s {json.dumps(payload)[:120]}")
