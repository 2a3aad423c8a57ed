"""What both sides' callbacks read off a Zenoh sample, and how every etcnet topic is put."""

from __future__ import annotations

import zenoh

# every etcnet publication: reliable, and a full queue blocks the sender rather than dropping
BLOCK = dict(congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
# the same for Session.put (reliable is its default). Every etcnet message is put on the session,
# not through a declared publisher: since Zenoh 1.0 a declared publisher filters its writes on
# the subscribers the router has told it of so far, and a put made before that news arrived is
# dropped without a word (Zenoh's 1.0 release notes); a session put always goes to the router,
# which knows every subscriber whose token we saw. (A 200-agent start that
# stalls is another loss, docs/design.md section 8: sessions the router closed under load.)
PUT = dict(congestion_control=zenoh.CongestionControl.BLOCK)


def payload(sample: zenoh.Sample) -> bytes:
    """The sample's payload as bytes."""
    return sample.payload.to_bytes()


def liveliness(sample: zenoh.Sample) -> tuple[str, bool]:
    """A liveliness sample as ``(key, is_put)``: True for a token's PUT, False for its DELETE."""
    return str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
