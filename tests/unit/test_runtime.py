"""The agent runtime without Zenoh: runtimes on an in-memory bus and one fake clock, no sleep.

Every phase and fault of agent/runtime.py's state machine, driven by devkit/memnet.py's
discrete-event loop; a whole network is compared with the reference bit for bit.
"""

import time

import numpy as np
import pytest

from devkit.memnet import Idle, MemoryNet
from agent.phase import Phase
from agent.runtime import checkpoint_phase
from protocol.wire import keys
from protocol.wire.bodies import Handshake, Start, Stop, Summary
from protocol.fingerprint import fingerprint
from devkit.graphs import random_scenario_text
from protocol.wire.messages import Control, Expect, Status, decode, encode
from protocol.reference import Reference
from protocol.scenario import load
from protocol.threads import one_blas_thread
from tests.lib.wire_samples import bad_data, envelope, valid_bodies

RUN = "mem1"
SCALE = 4.0


def _net(sc, agents=None, **opts) -> MemoryNet:
    return MemoryNet(sc, RUN, agents, **{"stop_grace": 0.0, **opts})


def _control(body) -> bytes:
    return encode(Control(RUN, body))


def _statuses(net, agent=None):
    ex = Expect(RUN, None, net.sc.n, None, net.sc.N, net.sc.run.steps)
    return [decode(p, ex, Status).body for i, p in net.statuses if agent in (None, i)]


def _summaries(net) -> dict:
    ex = Expect(RUN, None, net.sc.n, None, net.sc.N, net.sc.run.steps)
    out = {}
    for i, p in net.statuses:
        body = decode(p, ex, Status).body
        if isinstance(body, Summary):
            out[i] = body
    return out


def _start(net, scale=SCALE) -> float:
    """What the supervisor does: handshake, every agent ready, a start half a second ahead."""
    net.control(Handshake(fingerprint(net.sc)))
    net.run(net.when(lambda rt: rt.phase is Phase.READY))
    t0 = net.clock.time() + 0.5
    net.control(Start(t0, scale))
    net.run(net.when(lambda rt: rt.phase is Phase.RUNNING))
    return t0


def _assert_reference(net, latency=0) -> None:
    """Every agent's states, errors and events equal the reference's, bit for bit."""
    with one_blas_thread():
        summary, trace = Reference(net.sc, latency).run()
    got = _summaries(net)
    assert sorted(got) == list(range(1, net.sc.N + 1))
    for i, s in got.items():
        assert s.step == net.sc.run.steps
        assert np.array_equal(np.reshape(s.x, (-1, net.sc.n)), trace.x[:, i - 1])
        assert np.array_equal(s.e, trace.error_norm[:, i - 1])
        assert list(s.event_steps) == trace.event_steps[i - 1]
        assert s.late == summary["late_records"][i - 1] and s.overruns == 0


def test_the_papers_six_agents_equal_the_reference_bit_for_bit(paper):
    net = _net(paper)
    t0 = _start(net)
    net.run()
    _assert_reference(net)
    # T ended the run: the fake clock stands one boundary after the last agent's last one
    # (the summaries wait for it), t0 + T / scale + a step plus its phase; every agent had its
    # own phase, all within a quarter of a step
    step = paper.run.h / SCALE
    offsets = sorted(rt.offset for rt in net.runtimes.values())
    assert len(set(offsets)) == 6 and 0.0 <= offsets[0] and offsets[-1] < step / 4
    assert net.clock.time() - t0 == pytest.approx(paper.run.T / SCALE + step + offsets[-1],
                                                  abs=1e-6)  # wall ulp
    assert sum(len(net.links[i].published["handshake"]) for i in net.links) > 0


def test_a_random_20_agent_digraph_equals_the_reference(tmp_path):
    path = tmp_path / "random20.toml"
    path.write_text(random_scenario_text(20, 1.0, seed=3))
    sc = load(path).with_rule("predictor")
    net = _net(sc)
    _start(net, scale=1.0)
    net.run()
    _assert_reference(net)


@pytest.mark.parametrize("rule,T", [("zero-input", 4.0), ("predictor", 20.0)])
def test_a_late_record_is_corrected_exactly(paper, rule, T):
    sc = paper.replace(run={"T": T}).with_rule(rule)
    net = _net(sc)
    _start(net)
    net.latency = 2.5 * sc.run.h / SCALE  # every record arrives two boundaries late
    net.run()
    _assert_reference(net, latency=2)
    assert sum(s.late for s in _summaries(net).values()) > 0


DYNAMIC = "examples.rules.dynamic:DynamicThreshold(prediction=predictor)"  # a memory planned ahead


@pytest.mark.parametrize("rule,steps_late", [("predictor", 0), ("predictor", 2.5),
                                              ("zero-input", 2.5), ("predictor-rebase", 0),
                                              (DYNAMIC, 0), (DYNAMIC, 2.5)])
def test_boundaries_let_pass_and_caught_up_change_nothing(paper, rule, steps_late):
    # woken as agent/driver.py wakes them (next_wake, catch_up before an item): the quiet
    # boundaries are let pass, and every state, error, event and late record is the same
    sc = paper.with_rule(rule)
    net = _net(sc, wake=True)
    _start(net)
    net.latency = steps_late * sc.run.h / SCALE
    net.run()
    _assert_reference(net, latency=int(steps_late))
    passed = sum(rt.let_pass for rt in net.runtimes.values())
    if rule == "zero-input":
        assert passed == 0  # state-only records are iterated step by step: nothing is known ahead
    else:
        assert passed > 0.5 * sc.N * sc.run.steps, passed  # most boundaries had nothing to do
    if steps_late:
        assert sum(s.late for s in _summaries(net).values()) > 0
    made = sum(rt.core.counters.made_ahead for rt in net.runtimes.values())
    ahead = sum(rt.core.counters.applied_ahead for rt in net.runtimes.values())
    if rule == "predictor":
        # most events were made at the boundary before (those a record came between, anew)
        events = sum(rt.core.counters.events for rt in net.runtimes.values())
        assert 0.5 * events < made <= events, (made, events)
        # on time, some records came between the two and were applied before the event (the
        # record made again there); late ones never are
        assert (ahead > 0) if not steps_late else (ahead == 0), ahead
    else:
        assert ahead == 0  # not made ahead, or a rule that reads its neighbours at the event
    if rule in ("zero-input", "predictor-rebase"):
        assert made == 0  # nothing planned, or a re-base at the event: made at the boundary


@pytest.mark.parametrize("steps_late", [0, 0.3])
def test_records_applied_before_an_own_event_change_nothing(tmp_path, steps_late):
    # 20 agents, about two events an agent a second: records that come between the boundary
    # that made an event ahead and the event are applied there (AgentCore.apply_ahead), the
    # record made again; every state, error and event is the reference's all the same
    path = tmp_path / "r20.toml"
    path.write_text(random_scenario_text(20, 4.0, seed=3, c1=0.002))
    sc = load(path)
    net = _net(sc, wake=True)
    _start(net)
    net.latency = steps_late * sc.run.h / SCALE
    net.run()
    _assert_reference(net)
    ahead = sum(rt.core.counters.applied_ahead for rt in net.runtimes.values())
    events = sum(rt.core.counters.events for rt in net.runtimes.values())
    assert events > 200 and ahead > 5, (events, ahead)
    # at latency 0 some records come before the receiver's boundary of their own stamp: they
    # wait there for the next, and that boundary is taken from the plan all the same
    # (AgentCore.quiet_ahead); at 0.3 of a step none comes so early (the phases: 1/4 at most)
    waiting = sum(rt.core.counters.planned_waiting for rt in net.runtimes.values())
    assert (waiting > 10) if not steps_late else (waiting == 0), waiting
    # every event was made at the boundary before, those a record due at it had come to first
    # too (applied there, the record made again: AgentRuntime._wake_step)
    made = sum(rt.core.counters.made_ahead for rt in net.runtimes.values())
    assert made == events, (made, events)


def test_every_step_lets_no_boundary_pass(paper):
    net = _net(paper.replace(run={"T": 2.0}), wake=True, coalesce=False)
    _start(net)
    net.run()
    _assert_reference(net)
    assert sum(rt.let_pass for rt in net.runtimes.values()) == 0


def test_a_stop_mid_run_ends_every_agent_within_the_same_instant(paper):
    net = _net(paper)
    _start(net)
    net.run(net.when(lambda rt: rt.core.s >= 100))
    at = net.clock.t
    net.control(Stop("interrupted"))
    net.run()
    assert net.clock.t == at  # no time passed
    got = _summaries(net)
    assert sorted(got) == list(range(1, 7)) and {s.step for s in got.values()} == {100}


def test_hostile_control_is_counted_and_a_stop_still_works(paper):
    net = _net(paper, agents=[1])
    bad = [envelope(RUN, b.KIND, d) for b in valid_bodies(net.clock.time()) if b.KIND in
           ("handshake", "start", "stop") for d in bad_data(b)]
    for payload in bad:
        net.inbound[1].put("control", None, payload)
    net.inbound[1].put("control", None, _control(Stop("end")))
    began = time.monotonic()
    net.run()
    rt = net.runtimes[1]
    assert time.monotonic() - began < 1.0 and net.clock.t == 0.0  # no time passed, none waited
    assert sum(rt.inbox.rejected.values()) == len(bad) > 50
    (summary,) = _statuses(net)
    assert isinstance(summary, Summary) and summary.step == 0 and summary.rejected == rt.inbox.rejected


def test_hostile_control_mid_run_changes_nothing(paper):
    sc = paper.replace(run={"T": 2.0})
    net = _net(sc)
    _start(net)
    net.run(net.when(lambda rt: rt.core.s >= 50))
    bad = [envelope(RUN, b.KIND, d) for b in valid_bodies(net.clock.time()) for d in bad_data(b)]
    for payload in bad:
        net.put_all("control", None, payload)
    net.control(Handshake(fingerprint(sc)))      # well formed, not what a running agent waits for
    net.control(Start(net.clock.time(), 100.0))
    net.run()
    _assert_reference(net)
    for rt in net.runtimes.values():
        assert sum(rt.inbox.rejected.values()) > 50 and rt.ignored_controls == 2


def test_a_start_before_the_handshake_is_not_kept(paper):
    net = _net(paper, agents=[1])
    q = net.inbound[1]
    q.put("control", None, _control(Start(net.clock.time() + 1.0, 4.0)))
    q.put("control", None, _control(Handshake(fingerprint(paper))))
    with pytest.raises(Idle):  # handshake begun: now it waits for its neighbours' relays
        net.run()
    rt = net.runtimes[1]
    assert rt.phase is Phase.RELAYING and rt.ignored_controls == 1
    assert len(net.links[1].published["handshake"]) == 1  # its first relay round went out


def test_a_start_before_the_handshake_of_a_whole_network_is_not_kept(paper):
    net = _net(paper)
    net.control(Start(net.clock.time() + 1.0, 4.0))
    net.control(Handshake(fingerprint(paper)))
    net.run(net.when(lambda rt: rt.phase is Phase.READY))
    assert all(rt.ignored_controls == 1 and rt.clock is None for rt in net.runtimes.values())


def test_relays_lost_in_the_handshake_are_sent_again_when_it_is_asked_again(paper):
    # a session the router closed during the handshake lost relays both ways (docs/design.md
    # section 7: a 200-agent start); the supervisor sends the handshake again, and every
    # agent sends what its handshake sent: relays and its t = 0 record
    net = _net(paper)
    net.cut = {1}  # agent 1's relay of round 0 and its t = 0 record are lost
    net.control(Handshake(fingerprint(paper)))
    with pytest.raises(Idle):
        net.run(net.when(lambda rt: rt.phase is Phase.READY))
    stuck = sorted(i for i, rt in net.runtimes.items() if rt.phase is not Phase.READY)
    assert stuck  # agent 1's out-neighbours wait for its relay, and those after them
    net.cut = set()
    net.control(Handshake(fingerprint(paper)))
    net.run(net.when(lambda rt: rt.phase is Phase.READY))
    assert all(rt.ignored_controls == 0 for rt in net.runtimes.values())
    t0 = net.clock.time() + 0.5
    net.control(Start(t0, SCALE))
    net.run()
    _assert_reference(net)


def test_supervisor_gone_for_the_grace_stops_the_agent(paper):
    net = _net(paper, agents=[1], supervisor_grace=5.0)
    key = keys.supervisor_alive(RUN)
    net.inbound[1].put("supervisor", None, (key, True))
    net.inbound[1].put("supervisor", None, (key, False))
    net.run()
    assert net.clock.t == pytest.approx(5.0)  # it waited exactly the grace, on the fake clock
    (summary,) = _statuses(net)
    assert summary.supervisor_lost and summary.supervisor_outages == 1


def test_supervisor_gone_mid_run_stops_every_agent_after_the_grace(paper):
    net = _net(paper, supervisor_grace=0.5)
    key = keys.supervisor_alive(RUN)
    net.put_all("supervisor", None, (key, True))
    _start(net)
    net.run(net.when(lambda rt: rt.core.s >= 40))
    gone = net.clock.t
    net.put_all("supervisor", None, (key, False))
    net.run()
    assert net.clock.t - gone == pytest.approx(0.5)
    got = _summaries(net)
    steps = 40 + round(0.5 * SCALE / paper.run.h)
    assert all(s.supervisor_lost and abs(s.step - steps) <= 1 for s in got.values())


def test_supervisor_back_within_the_grace_changes_nothing(paper):
    sc = paper.replace(run={"T": 2.0})
    net = _net(sc, supervisor_grace=0.5)
    key = keys.supervisor_alive(RUN)
    net.put_all("supervisor", None, (key, True))
    _start(net)
    net.run(net.when(lambda rt: rt.core.s >= 40))
    net.put_all("supervisor", None, (key, False))
    net.run(net.when(lambda rt: rt.core.s >= 60))  # 0.05 s of wall time at scale 4: within 0.5
    net.put_all("supervisor", None, (key, True))
    net.run()
    _assert_reference(net)
    assert all(s.supervisor_outages == 1 and not s.supervisor_lost for s in _summaries(net).values())


def test_a_neighbour_back_after_an_outage_is_asked_for_what_it_sent(paper):
    net = _net(paper, agents=[1])
    j = net.runtimes[1].neighbours[0]
    net.liveliness(j, True)   # seen once
    net.liveliness(j, False)  # gone with the router
    net.liveliness(j, True)   # back: what it sent meanwhile may be lost
    net.inbound[1].put("control", None, _control(Stop("end")))
    net.run()
    assert net.links[1].fetches == [(j, 0)]


def test_records_lost_in_an_outage_are_refetched_when_the_neighbour_is_back(paper):
    sc = paper.replace(run={"T": 4.0}).with_rule("zero-input")  # events from step 200 on
    net = _net(sc)
    for i in range(1, 7):
        net.liveliness(i, True)
    _start(net)
    net.run(net.when(lambda rt: rt.core.s >= 200))
    net.cut.add(4)          # agent 4's records are lost
    net.liveliness(4, False)
    sent = len(net.links[4].published["event"])
    net.run(net.when(lambda rt: rt.core.s >= 350))
    lost = len(net.links[4].published["event"]) - sent
    assert lost > 0
    net.cut.discard(4)
    net.liveliness(4, True)  # back: its out-neighbours ask for what it sent meanwhile
    net.run()
    got = _summaries(net)
    receivers = [k + 1 for k in sc.graph.out_neighbours(3)]
    for i in receivers:
        assert got[i].refetched >= lost and got[i].unrecovered == 0
        rt = net.runtimes[i]
        assert rt.core.recv_seq[3] == net.runtimes[4].core.seq  # it holds 4's newest record
    assert all(s.step == sc.run.steps for s in got.values())


def test_restore_from_a_checkpoint_resumes_where_it_was(paper, tmp_path):
    sc = paper.replace(run={"T": 4.0}).with_rule("zero-input")  # events from step 200 on
    net = _net(sc, checkpoint_dir=str(tmp_path))
    _start(net)
    at = 300 + checkpoint_phase(3, sc.N)  # agent 3's periodic checkpoints: its own phase
    assert at % 20 != 0  # not all agents at the same boundary
    net.run(net.when(lambda rt: rt.core.s >= at))
    old = net.remove(3)  # agent 3 crashes
    old.ckpt.flush()     # its writer thread's last checkpoint is on disk
    before = old.core.state()
    new = net.add(3, restore=True)  # started again at once from the file
    assert new.phase is Phase.RUNNING and new.core.s == at
    # the plant and what it holds of its neighbours as they were; one fresh record since
    for key in ("x", "recv_seq", "s", "hist_x"):
        assert np.array_equal(new.core.state()[key], before[key]), key
    assert new.core.seq == before["seq"] + 1 and new.core.counters.event_steps[-1] == at
    assert np.array_equal(new.book.x_log, old.book.x_log)
    # it asked each in-neighbour for what came after the last record it had
    assert sorted(net.links[3].fetches) == sorted(
        (j, old.inbox.last_seq.get(j, -1) + 1) for j in new.neighbours)
    net.run()
    got = _summaries(net)
    assert got[3].restarts[0]["checkpoint_step"] == at and got[3].restarts[0]["resumed_step"] == at
    assert all(s.step == sc.run.steps for s in got.values())
    with one_blas_thread():
        _, trace = Reference(sc).run()
    # up to the crash, the reference's events
    before_crash = [s for s in trace.event_steps[2] if s < at]
    assert before_crash and [s for s in got[3].event_steps if s < at] == before_crash


def test_restored_after_dying_between_a_send_and_its_checkpoint_it_never_reuses_the_number(
        paper, tmp_path):
    sc = paper.replace(run={"T": 4.0}).with_rule("zero-input")
    net = _net(sc, checkpoint_dir=str(tmp_path))
    _start(net)
    net.run(net.when(lambda rt: rt.core.s >= 300))
    old = net.remove(3)
    old.ckpt.flush()
    seq = old.core.seq
    # the next record noted and sent, the agent killed before the checkpoint after it
    old.ckpt.sending(old.run, seq + 1, b"the record sent")
    new = net.add(3, restore=True)
    assert new.core.seq == seq + 2  # its fresh record comes after the one sent
    assert new.out.sent_log.since(seq + 1)[0] == b"the record sent"  # a refetch gets it
    net.run()
    assert all(s.step == sc.run.steps for s in _summaries(net).values())


def test_a_scenario_mismatch_answers_ready_with_its_hash_and_goes_no_further(paper):
    net = _net(paper, agents=[1])
    net.inbound[1].put("control", None, _control(Handshake("0" * 16)))
    net.inbound[1].put("control", None, _control(Stop("refused")))
    net.run()
    ready, summary = _statuses(net)
    assert ready.hash == fingerprint(paper) and net.links[1].published["handshake"] == []
    assert net.runtimes[1].phase is Phase.STOPPED


def test_a_start_at_the_largest_finite_scale_runs_to_the_end(paper):
    # a valid start: finite and > 0; a step of 1e-310 s of wall time must not break the
    # telemetry interval (a step count) nor raise past the runtime
    sc = paper.replace(run={"T": 0.5})
    net = _net(sc)
    _start(net, scale=1e308)
    net.run()
    got = _summaries(net)
    assert sorted(got) == list(range(1, sc.N + 1))
    assert all(s.step == sc.run.steps for s in got.values())


def test_the_first_boundaries_are_rehearsed_on_a_twin_before_t0(paper):
    # PREROLL_STEPS boundaries before t0 step a throwaway twin: nothing sent, nothing counted,
    # the real core still at step 0 when t0 comes
    net = _net(paper)
    t0 = _start(net)
    step = paper.run.h / SCALE
    net.run(net.when(lambda rt: rt.preroll == 0))
    # the last rehearsal is at t0 (plus the agent's phase), the first real boundary a step later
    assert t0 - step / 2 < net.clock.time() < t0 + step / 4
    for rt in net.runtimes.values():
        assert rt.twin is None and rt.core.s == 0 and rt.core.counters.events == 0
        assert rt.clock.overruns == 0 and rt.clock.max_lag == 0.0
        assert len(net.links[rt.id].published["event"]) == 1  # the initial record only
    net.run(net.when(lambda rt: rt.core.s >= 1))
    assert net.clock.time() >= t0 + step


def test_telemetry_samples_common_steps_each_agent_sending_at_its_own_lag(paper):
    # the dashboard's consensus error needs every agent's state at the same steps; agent i
    # sends its sample of step s at s + telemetry_lag(i): no boundary carries N samples
    from agent.runtime import telemetry_lag
    from protocol.wire.bodies import Telemetry

    net = _net(paper)
    sent: dict[int, list[tuple[int, int]]] = {i: [] for i in net.runtimes}
    for i, rt in net.runtimes.items():
        def status(body, rt=rt, i=i, real=rt.out.status):
            if isinstance(body, Telemetry):
                sent[i].append((rt.core.s, body.step))
            real(body)
        rt.out.status = status
    _start(net)
    net.run()
    _assert_reference(net)
    every = net.runtimes[1].telemetry_every
    S = paper.run.steps
    common = list(range(every, S + 1, every))
    lags = set()
    for i, rows in sent.items():
        assert [step for _, step in rows] == common  # the same steps for every agent
        lag = telemetry_lag(i, paper.N, every)
        lags.add(lag)
        for at, step in rows:
            # sent at its own lag after the step; what the end still owed, at the boundary
            # after the last (with the summary)
            assert at == step + lag or (at == S and step + lag > S)
    assert len(lags) == paper.N and max(lags) < every  # six lags, all within one period
