"""What an agent sends: its records, its handshake relays and its statuses, with their counts."""

from __future__ import annotations

from typing import Any, Callable

from agent.refetch import SentLog
from protocol.wire.bodies import Ready, Summary, Telemetry
from protocol.core import Record
from protocol.handshake import HandshakeMsg
from protocol.wire.messages import Event, Relay, Status, encode


class Publisher:
    """Encodes and publishes on the link; keeps what a refetch or the summary needs.

    Parameters
    ----------
    link : object
        ``publish(topic, payload)`` (``transport.agent_link.AgentLink``, ``devkit.memnet.MemoryLink``).
    run, agent : str, int
        Who sends.
    wall : callable
        Wall-clock time of each record's publication (the latency bench reads it).
    before_record : callable
        ``before_record(seq, payload)``: called after a record is logged and before it is sent
        (noted on disk: a restarted agent must never reuse a sequence number).
    after_record : callable
        Called once the record is handed to the transport (the checkpoint, which need not
        delay the record).
    """

    def __init__(self, link: Any, run: str, agent: int, wall: Callable[[], float],
                 before_record: Callable[[int, bytes], None], after_record: Callable[[], None]) -> None:
        self.link, self.run, self.id, self.wall = link, run, agent, wall
        self.before_record, self.after_record = before_record, after_record
        self.sent = {"events": 0, "event_bytes": 0, "handshake": 0, "handshake_bytes": 0}
        self.sent_log = SentLog()
        self.pub_wall: list[float] = []
        self.relays: list[bytes] = []  # every relay sent, for a handshake asked again
        self.made: tuple[Record, bytes] | None = None  # a record encoded ahead (prepare)

    def prepare(self, rec: Record) -> None:
        """Encode ``rec`` now, ahead of its boundary (the core made it ahead: prepare_event)."""
        if self.made is None or self.made[0] is not rec:
            self.made = (rec, encode(Event.of(self.run, rec)))

    def record(self, rec: Record) -> None:
        made, self.made = self.made, None
        payload = made[1] if made is not None and made[0] is rec else encode(Event.of(self.run, rec))
        self.sent_log.add(rec.seq, payload)
        self.before_record(rec.seq, payload)
        self.pub_wall.append(self.wall())  # the instant it is handed to the transport
        self.link.publish("event", payload)
        self.sent["events"] += 1
        self.sent["event_bytes"] += len(payload)
        self.after_record()

    def relay(self, msg: HandshakeMsg) -> None:
        payload = encode(Relay.of(self.run, msg))
        self.relays.append(payload)
        self._relay(payload)

    def _relay(self, payload: bytes) -> None:
        self.link.publish("handshake", payload)
        self.sent["handshake"] += 1
        self.sent["handshake_bytes"] += len(payload)

    def handshake_again(self) -> None:
        """Every relay sent so far and the t = 0 record, once more: a session the router closed
        during the handshake lost what it sent and what was sent to it meanwhile (receivers
        keep one message per agent and round, and take a record they hold as a duplicate)."""
        for payload in self.relays:
            self._relay(payload)
        for payload in self.sent_log.since(0)[:1]:
            self.link.publish("event", payload)

    def status(self, body: Ready | Telemetry | Summary) -> None:
        self.link.publish("status", encode(Status(self.run, self.id, body)))
