"""The agent runtime without Zenoh: in-memory link and queue, fake clock, no sleep."""

import time

import pytest

from agent.memory import FakeClock, Idle, MemoryInbound, MemoryLink
from agent.node import AgentNode, AgentOptions
from protocol import keys
from protocol.bodies import Handshake, Start, Stop, Summary
from protocol.fingerprint import fingerprint
from protocol.messages import Control, Expect, Status, decode, encode
from tests.wire import bad_data, envelope, valid_bodies

RUN = "mem1"


def _agent(paper, agent=1, **opts):
    clock = FakeClock()
    inbound = MemoryInbound(clock)
    links = []

    def connect(put, clock_reply, neighbours):
        links.append(MemoryLink(put, clock_reply, neighbours))
        return links[0]

    node = AgentNode(paper, AgentOptions(agent, RUN, stop_grace=0.0, **opts), connect, clock, inbound)
    return node, inbound, links[0], clock


def _control(body) -> bytes:
    return encode(Control(RUN, body))


def _statuses(link, paper):
    ex = Expect(RUN, None, paper.n, None, paper.N, paper.run.steps)
    return [decode(p, ex, Status).body for p in link.published["status"]]


def test_hostile_control_is_counted_and_a_stop_still_works(paper):
    node, inbound, link, clock = _agent(paper)
    bad = [envelope(RUN, b.KIND, d) for b in valid_bodies(clock.time()) if b.KIND in
           ("handshake", "start", "stop") for d in bad_data(b)]
    for payload in bad:
        inbound.put("control", None, payload)
    inbound.put("control", None, _control(Stop("end")))
    began = time.monotonic()
    assert node.main() == 0
    assert time.monotonic() - began < 1.0 and clock.t == 0.0  # no time passed, none waited
    assert sum(node.inbox.rejected.values()) == len(bad) > 50
    (summary,) = _statuses(link, paper)
    assert isinstance(summary, Summary) and summary.step == 0 and summary.rejected == node.inbox.rejected


def test_a_start_before_the_handshake_is_not_kept(paper):
    node, inbound, link, clock = _agent(paper)
    inbound.put("control", None, _control(Start(clock.time() + 1.0, 4.0)))
    inbound.put("control", None, _control(Handshake(fingerprint(paper))))
    with pytest.raises(Idle):  # handshake begun: now it waits for its neighbours' relays
        node.main()
    assert node.controls == [] and node.ignored_controls == 1
    assert len(link.published["handshake"]) == 1  # its first relay round went out


def test_supervisor_gone_for_the_grace_stops_the_agent(paper):
    node, inbound, link, clock = _agent(paper, supervisor_grace=5.0)
    key = keys.supervisor_alive(RUN)
    inbound.put("supervisor", None, (key, True))
    inbound.put("supervisor", None, (key, False))
    assert node.main() == 0
    assert clock.t == pytest.approx(5.0)  # it waited exactly the grace, on the fake clock
    (summary,) = _statuses(link, paper)
    assert summary.supervisor_lost and summary.supervisor_outages == 1


def test_a_neighbour_back_after_an_outage_is_asked_for_what_it_sent(paper):
    node, inbound, link, clock = _agent(paper)
    j = node.neighbours[0]
    alive = keys.agent_key(RUN, j, "alive")
    inbound.put("alive", None, (alive, True))   # seen once
    inbound.put("alive", None, (alive, False))  # gone with the router
    inbound.put("alive", None, (alive, True))   # back: what it sent meanwhile may be lost
    inbound.put("control", None, _control(Stop("end")))
    node.main()
    assert link.fetches == [(j, 0)]


def test_a_scenario_mismatch_answers_ready_with_its_hash_and_goes_no_further(paper):
    node, inbound, link, clock = _agent(paper)
    inbound.put("control", None, _control(Handshake("0" * 16)))
    inbound.put("control", None, _control(Stop("refused")))
    assert node.main() == 0
    ready, summary = _statuses(link, paper)
    assert ready.hash == fingerprint(paper) and link.published["handshake"] == []
