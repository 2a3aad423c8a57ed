"""What both sides' callbacks read off a Zenoh sample, and how every etcnet topic is put."""

from __future__ import annotations

import zenoh

# every etcnet publication: reliable, and a full queue blocks the sender rather than dropping
BLOCK = dict(congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)


def payload(sample: zenoh.Sample) -> bytes:
    """The sample's payload as bytes."""
    return sample.payload.to_bytes()


def liveliness(sample: zenoh.Sample) -> tuple[str, bool]:
    """A liveliness sample as ``(key, is_put)``: True for a token's PUT, False for its DELETE."""
    return str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
