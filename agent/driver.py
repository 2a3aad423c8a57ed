"""The real driver of an agent runtime: it waits, the runtime (agent/runtime.py) never does.

Waiting phases block on the inbound queue until an item arrives or the runtime's next
deadline passes (:meth:`agent.inbound.Inbound.get`): a waiting agent costs nothing and a
control message is acted on the moment it arrives. The real-time loop sleeps to its next
boundary and then takes everything that arrived meanwhile: a record is applied at its due
boundary anyway (its arrival is stamped by the transport's handler), and a timed wait on a
lock or a queue costs 15-20 us of CPU more per wake-up than ``time.sleep`` here
(docs/performance.md). A sleep lasts at most :data:`MAX_SLEEP_S`, so that a stop (message or signal)
is read within it whatever the step length. When the next boundaries have nothing to do (the
core knows them ahead and nothing is due: :meth:`AgentRuntime.next_wake`), it waits on the
queue instead, up to the first that has: a wake-up is most of a step's CPU here, and
everything that arrives still wakes it at once. The heap is collected and frozen once the agent
is ready (before its start), and the collector is off while the runtime runs its steps
(nothing in the loop makes reference cycles: a collector pause would only cost deadlines).
"""

from __future__ import annotations

import gc
import queue
import sys
import time

from agent.inbound import Inbound
from agent.phase import Phase
from agent.runtime import AgentRuntime
from transport import sched
MAX_SLEEP_S = 0.05
# a wait on the queue is woken by whatever arrives; the bound is only a guard
MAX_WAIT_S = 1.0
# the GIL's switch interval in the real-time phase (Python's default is 5 ms)
SWITCH_INTERVAL_S = 0.0005


def drive(rt: AgentRuntime, inbound: Inbound, rt_priority: int = 0) -> None:
    """Run ``rt`` until it is stopped; ``rt_priority``: the record's path in the real-time
    phase under ``SCHED_FIFO`` at this priority (:func:`_realtime`; 0: the default scheduler
    throughout)."""
    rt.begin()
    collected = False
    try:
        while rt.phase is not Phase.STOPPED:
            if not collected and rt.phase in (Phase.READY, Phase.RUNNING):
                _settle_heap()
                collected = True
            if rt.phase is Phase.RUNNING:
                gc.disable()
                _realtime(rt, inbound, rt_priority)
                continue
            item = inbound.get(rt.next_deadline())
            if item is not None:
                rt.take(item)
            else:
                rt.on_time(rt.clk.monotonic())
    finally:
        gc.enable()


def _settle_heap() -> None:
    """Collect once and freeze what is left, while the agent waits for its start.

    Done at the start itself, this was a full collection in N agents at the same instant
    (at N = 100 the first boundaries' overruns); frozen objects are never scanned again.
    """
    gc.collect()
    gc.freeze()


def _realtime(rt: AgentRuntime, inbound: Inbound, rt_priority: int) -> None:
    """The boundaries, from the rehearsal to the last step; with ``rt_priority``, the record's
    path under ``SCHED_FIFO`` (transport/sched.py): every thread but this one at that priority,
    this one just below it from the wake before an own event made ahead to its send. The
    summaries after it (65 KB each at N = 100) go out under the default scheduler, so that they
    cannot keep the supervisor from its core."""
    boost, after_send = None, rt.after_send
    if rt_priority:
        n = sched.others(rt_priority)
        boost = _Boost(sched.sender_priority(rt_priority))
        rt.after_send = boost.down
        rt.say(f"real-time phase: {n} transport threads under SCHED_FIFO at priority "
               f"{rt_priority}, the sender at {boost.priority} from the wake before an own event")
    # a record's callback needs the GIL to stamp and queue it: while the main thread plans or
    # catches up (up to a millisecond or two), it would wait up to the default 5 ms switch
    # interval, more than the window of a step at scale 4 (docs/performance.md)
    interval = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        _running(rt, inbound, boost)
    finally:
        sys.setswitchinterval(interval)
        if boost is not None:
            rt.after_send = after_send
            sched.ordinary()


class _Boost:
    """The main thread under ``SCHED_FIFO`` at ``priority`` while an own event's record, made
    ahead, waits for its deadline (``up``), and back once it is handed over (``down``, the
    runtime's ``after_send``): the send does not wait behind the other agents' boundaries, and
    the plan after it does not run ahead of them."""

    def __init__(self, priority: int) -> None:
        self.priority, self.on = priority, False

    def up(self) -> None:
        if not self.on:
            sched.this_thread(self.priority)
            self.on = True

    def down(self) -> None:
        if self.on:
            sched.this_thread(0)
            self.on = False


def _running(rt: AgentRuntime, inbound: Inbound, boost: _Boost | None = None) -> None:
    """Boundaries: sleep to the next deadline, take what arrived, act on the time.

    When the coming boundaries have nothing to do (:meth:`AgentRuntime.next_wake`), wait on
    the queue for the first that has instead: an arrival wakes it at once, and the boundaries
    let pass are taken first (``catch_up``), each exactly as at its deadline. A record that
    comes during such a wait is held until the first boundary after its arrival, the one it
    would have woken the agent for anyway (:meth:`AgentRuntime.deadline_after`), and taken
    there with everything else: one wake-up a record, not two. Before an own event whose
    record is made ahead, it waits on the queue too, and a record is taken as it comes: one due
    at the event is applied then and the record made again, not in the event's deadline
    (``AgentCore.apply_ahead``).
    """
    monotonic, q, take, catch_up = rt.clk.monotonic, inbound.q, rt.take, rt.catch_up
    held: list = []  # records that came during a wait, in arrival order
    held_until = 0.0

    def take_held() -> None:
        for item in held:
            catch_up(item.at)
            take(item)
        held.clear()

    while rt.phase is Phase.RUNNING:
        due, wake = rt.next_deadline(), rt.next_wake()  # next_wake makes an own event ahead
        made = rt.event_made()
        if boost is not None:
            if made:
                boost.up()
            else:
                boost.down()
        if held and held_until < wake:
            wake = held_until
        left = wake - monotonic()
        if left > 0 and (wake > due or made):
            try:  # a stop (message or signal: its handler puts on the queue) wakes it at once
                item = q.get(timeout=left if left < MAX_WAIT_S else MAX_WAIT_S)
            except queue.Empty:
                pass
            else:
                if item.tag == "event" and wake > due:
                    if not held:
                        held_until = rt.deadline_after(item.at)
                    held.append(item)
                    continue
                take_held()  # anything else is taken at once, after the records before it
                catch_up(item.at)
                take(item)
        elif left > 0:
            time.sleep(left if left < MAX_SLEEP_S else MAX_SLEEP_S)
        now = monotonic()  # read before the queue: what arrives after it comes after these
        take_held()
        while not q.empty():
            item = q.get_nowait()
            catch_up(item.at)
            take(item)
        # the boundaries let pass that are due, in one go (one per loop turn, each turn's
        # next_wake was a third of a quiet agent's CPU at 100 agents); the wake is then
        # judged again, as it was after each of them
        if not catch_up(mono=now):
            rt.on_time(now)
    take_held()
