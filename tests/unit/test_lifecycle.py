"""The supervisor's per-agent lifecycle on a fake clock: no Zenoh, no process, no sleep."""

from __future__ import annotations

import pytest

from supervisor.run.lifecycle import COME_BACK_S, REJOIN_S, SETTLE_S, Change, Fleet, State


class FakeClock:
    """Seconds that move only when the test says so."""

    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def _fleet(N: int = 3, **kw) -> tuple[Fleet, FakeClock, list[Change]]:
    clock, changes = FakeClock(), []
    return Fleet(N, clock, changes.append, **kw), clock, changes


def _running(N: int = 3, **kw) -> tuple[Fleet, FakeClock, list[Change]]:
    """Every agent launched, joined, ready and started."""
    f, clock, changes = _fleet(N, **kw)
    for a in range(1, N + 1):
        f.launched(a)
        f.live(a, True)
        f.ready(a, {"hash": "h"})
    f.start()
    return f, clock, changes


def _settle(f: Fleet, clock: FakeClock) -> None:
    """Move the clock to the next deadline and judge."""
    due = f.next_deadline()
    assert due is not None, "nothing to judge"
    clock.t = max(clock.t, due)
    f.tick()


def test_every_step_of_a_clean_run():
    f, clock, changes = _fleet(2)
    assert f.states() == {1: State.EXPECTED, 2: State.EXPECTED}
    f.launched(1)
    assert f.lives[1].state is State.LAUNCHED
    f.live(1, True)
    f.live(2, True)  # an external agent joins without a launch
    assert f.joined() == {1, 2} and f.of(State.JOINED) == {1, 2}
    f.ready(1, {"hash": "a"})
    assert f.of(State.READY) == {1} and f.readies() == {1: {"hash": "a"}}
    f.ready(2, {"hash": "b"})
    f.start()
    assert f.of(State.RUNNING) == {1, 2} and not f.done()
    f.summarized(1, {"step": 2000})
    assert f.lives[1].state is State.SUMMARY and not f.done()
    f.summarized(2, {"step": 2000})
    assert f.done() and f.summaries() == {1: {"step": 2000}, 2: {"step": 2000}}
    f.live(1, False)
    f.exited(2, 0)
    assert f.states() == {1: State.STOPPED, 2: State.STOPPED}
    assert f.lost() == {} and f.next_deadline() is None
    assert [(c.agent, c.new) for c in changes][:3] == [(1, State.LAUNCHED), (1, State.JOINED),
                                                       (2, State.JOINED)]


def test_kill_9_delete_without_summary_router_up_is_lost_after_the_settle():
    f, clock, changes = _running()
    clock.advance(7.0)
    f.live(2, False)
    assert f.lives[2].state is State.GONE and f.lost() == {}
    assert f.next_deadline() == pytest.approx(clock.t + SETTLE_S)
    clock.advance(SETTLE_S / 2)
    f.tick()
    assert f.lives[2].state is State.GONE  # not judged before it settled
    _settle(f, clock)
    assert f.lost() == {2: clock.t} and changes[-1].new is State.LOST
    f.summarized(1, {"step": 2000})
    f.summarized(3, {"step": 2000})
    assert f.done()  # a launched agent lost is not awaited


def test_process_exit_without_summary_is_lost_even_during_an_outage():
    f, clock, _ = _running()
    f.router(False)
    f.exited(1, -9)
    _settle(f, clock)
    assert f.lives[1].state is State.LOST  # a dead process is not cut off: it is lost


@pytest.mark.parametrize("order", ["delete first", "router first"])
def test_delete_and_router_outage_give_one_verdict_whatever_their_order(order):
    f, clock, _ = _running()
    events = [lambda: f.live(1, False), lambda: f.router(False)]
    for event in events if order == "delete first" else reversed(events):
        event()
        clock.advance(0.01)
    _settle(f, clock)
    assert f.lives[1].state is State.AWAY and f.lost() == {}


def test_delete_noticed_after_the_router_is_back_still_belongs_to_the_outage():
    f, clock, _ = _running()
    f.router(False)
    clock.advance(0.5)
    f.router(True)
    clock.advance(0.1)
    f.live(1, False)  # drained after the router came back
    _settle(f, clock)
    assert f.lives[1].state is State.AWAY


def test_away_agent_back_runs_again_and_one_not_back_is_lost():
    f, clock, changes = _running()
    f.router(False)
    f.live(1, False)
    f.live(2, False)
    _settle(f, clock)
    assert f.of(State.AWAY) == {1, 2}
    assert f.next_deadline() is None  # away while the router is out: nothing to decide yet
    clock.advance(1.0)
    assert f.router(True) and not f.router(True)
    assert f.outages == [[clock.t - 1.0 - SETTLE_S, clock.t]]
    f.live(1, True)
    assert f.lives[1].state is State.RUNNING
    assert f.next_deadline() == pytest.approx(clock.t + COME_BACK_S)
    _settle(f, clock)
    assert f.lives[2].state is State.LOST and changes[-1].why == "not back after the router outage"


def test_summary_then_delete_is_stopped_and_a_late_summary_too():
    f, clock, _ = _running()
    f.stop()
    f.summarized(1, {"step": 400})
    f.live(1, False)
    f.live(2, False)  # its summary is still on its way
    clock.advance(SETTLE_S * 10)
    f.tick()
    assert f.lives[2].state is State.GONE  # during the stop, judged only at the finish
    f.summarized(2, {"step": 400})
    f.live(3, False)
    f.finish()
    assert f.states() == {1: State.STOPPED, 2: State.STOPPED, 3: State.LOST}
    assert sorted(f.lost()) == [3]


def test_restart_goes_through_restarting_to_running_and_is_recorded():
    f, clock, _ = _running()
    f.exited(2, -9)
    died = clock.t
    clock.advance(0.1)
    r = f.restarting(2)
    assert f.lives[2].state is State.RESTARTING and not f.done()
    f.live(2, False)  # the old token's DELETE, late: nothing to judge
    assert f.lives[2].state is State.RESTARTING and f.next_deadline() is None
    clock.advance(0.4)
    f.live(2, True)
    assert f.lives[2].state is State.RUNNING
    clock.advance(0.2)
    f.record(2)
    assert (r.died, r.respawned, r.back, r.first_record) == pytest.approx(
        (died, died + 0.1, died + 0.5, died + 0.7))


def test_an_agent_still_restarting_when_the_stop_is_over_is_lost():
    f, clock, _ = _running()
    f.exited(2, -9)
    f.restarting(2)
    f.stop()
    f.finish()
    assert f.lives[2].state is State.LOST


def test_a_restarted_agent_that_dies_again_is_gone_then_lost():
    f, clock, _ = _running()
    f.exited(2, -9)
    f.restarting(2)
    f.exited(2, 1)
    _settle(f, clock)
    assert f.lives[2].state is State.LOST


def test_a_summary_of_an_agent_never_seen_to_join_moves_nothing():
    f, clock, _ = _fleet(2)
    f.summarized(2, {"step": 0})
    assert f.lives[2].state is State.EXPECTED and f.joined() == set() and not f.done()


def test_process_dead_before_joining_died_not_lost():
    f, clock, changes = _fleet(2)
    f.launched(1)
    f.launched(2)
    f.exited(1, 1)
    assert f.lives[1].state is State.DIED and "before it joined" in changes[-1].why
    assert f.lost() == {} and f.joined() == set()


def test_external_agent_lost_is_awaited_then_back_as_a_restart():
    f, clock, _ = _running(2, external=True)
    f.live(1, False)
    _settle(f, clock)
    f.summarized(2, {"step": 2000})
    assert f.lives[1].state is State.LOST and not f.done()  # its host may start it again
    lost_at = clock.t
    assert f.next_deadline() == pytest.approx(lost_at + REJOIN_S)
    clock.advance(3.0)
    f.live(1, True)
    assert f.lives[1].state is State.RUNNING
    assert [(r.agent, r.died, r.respawned, r.back) for r in f.restarts] == [(1, lost_at, None, clock.t)]


def test_external_agent_never_back_is_given_up_after_rejoin():
    f, clock, _ = _running(2, external=True)
    f.live(1, False)
    _settle(f, clock)
    f.summarized(2, {"step": 2000})
    _settle(f, clock)
    assert f.done() and f.lost() == {1: clock.t - REJOIN_S}
    assert f.next_deadline() is None  # a wait that is over is no deadline (no busy loop)


def test_stop_waits_for_every_launched_process():
    f, clock, _ = _running(2)
    f.stop()
    f.summarized(1, {"step": 10})
    f.summarized(2, {"step": 10})
    assert not f.quiet(launched=True) and f.quiet(launched=False)
    f.exited(1, 0)
    f.exited(2, 0)
    assert f.quiet(launched=True) and f.of(State.STOPPED) == {1, 2}


def test_a_flap_within_the_settle_is_not_a_loss():
    f, clock, _ = _running()
    f.live(3, False)
    clock.advance(SETTLE_S / 2)
    f.live(3, True)
    clock.advance(SETTLE_S)
    f.tick()
    assert f.lives[3].state is State.RUNNING and f.lost() == {}
