"""Ids claimed at the join: the supervisor's decisions (supervisor/run/claims.py) and the
agent's hints and checkpoints (agent/ids.py), in process on a fake clock."""

import re

import pytest

from agent.ids import hint, id_value
from protocol.wire.messages import Claim
from supervisor.run.claims import CLAIM_WAIT_S, RESUME_WAIT_S, Claims


class Run:
    """A Claims of N agents on a fake clock, with the agents' own tokens and the start."""

    def __init__(self, N=6):
        self.now, self.live, self.started, self.lines = 0.0, set(), False, []
        self.replies = {}
        self.c = Claims("r", N, lambda: self.now, lambda k: k in self.live, lambda: self.started,
                        lambda line, echo: self.lines.append(line))

    def claim(self, nonce, want=0, exact=False, resume=(), N=6, token=True):
        nonce = f"{nonce:016x}"
        if token:
            self.c.token(nonce, True)
        self.c.claim(Claim("r", nonce, "host", 100, N, want, exact, list(resume)),
                     lambda g: self.replies.__setitem__(nonce, g))
        return nonce

    def after(self, seconds):
        self.now += seconds
        self.c.decide()

    def got(self, nonce):
        g = self.replies.get(nonce)
        return None if g is None else (g.agent, g.refused, g.resume)


def test_claims_at_once_get_every_id_once_hints_first():
    r = Run()
    nonces = [r.claim(k, want=(3 if k < 3 else 0)) for k in range(6)]
    got = [r.got(n)[0] for n in nonces]
    assert got[0] == 3 and sorted(got) == [1, 2, 3, 4, 5, 6]  # one hint honoured, once
    seventh = r.claim(99)
    assert r.got(seventh) is None  # waits: an id may come free
    r.after(CLAIM_WAIT_S)
    assert r.got(seventh) == (0, "full", False)
    assert r.c.counts() == {"granted": 6, "refused": {"full": 1}}


def test_an_explicit_id_held_is_refused_and_a_dead_holders_id_is_given_again():
    r = Run()
    first = r.claim(1, want=4, exact=True)
    assert r.got(first) == (4, "", False)
    dup = r.claim(2, want=4, exact=True)
    r.after(CLAIM_WAIT_S / 2)
    assert r.got(dup) is None
    r.after(CLAIM_WAIT_S)
    assert r.got(dup) == (0, "held", False)
    r.c.token(first, False)  # the holder died: its claimant token is gone
    again = r.claim(3, want=4, exact=True)
    assert r.got(again) == (4, "", False)


def test_a_claim_waits_for_the_holder_to_go_and_for_its_own_token():
    r = Run()
    holder = r.claim(1, want=2, exact=True)
    late = r.claim(2, want=2, exact=True)
    r.c.token(holder, False)  # a moment later: the DELETE of the dead holder
    assert r.got(late) == (2, "", False)
    tokenless = r.claim(3, token=False)
    assert r.got(tokenless) is None
    r.c.token(tokenless, True)  # its token came after its query
    assert r.got(tokenless)[0] == 1
    never = r.claim(4, token=False)
    r.after(CLAIM_WAIT_S)
    assert r.got(never) == (0, "token", False)


def test_an_agents_own_token_holds_its_id_and_after_the_start_only_a_resume_joins():
    r = Run()
    r.live = {1, 2, 3}  # agents whose own tokens are here (no claim of theirs known)
    assert r.got(r.claim(1))[0] == 4
    r.started = True
    fresh = r.claim(2)
    r.after(CLAIM_WAIT_S)
    assert r.got(fresh) == (0, "started", False)
    back = r.claim(3, want=0, resume=[2, 5, 6])  # a shared checkpoint folder: 2 is live
    assert r.got(back) == (5, "", True)


def test_a_restarted_agent_gets_its_id_back_once_its_old_process_is_gone():
    r = Run()
    olds = {r.got(n)[0]: n for n in (r.claim(k) for k in range(6))}
    r.started = True
    back = r.claim(10, resume=[1, 2, 3, 4, 5, 6])  # every checkpoint of the shared folder
    r.after(RESUME_WAIT_S / 2)
    assert r.got(back) is None  # every id still held: the old process's DELETE may be coming
    r.c.token(olds[4], False)
    assert r.got(back) == (4, "", True)
    nobody = r.claim(11, resume=[1, 2])
    r.after(RESUME_WAIT_S)
    assert r.got(nobody) == (0, "full", False)


def test_a_claim_asked_again_gets_the_same_id_and_counts_once():
    r = Run()
    n = r.claim(1, want=5)
    r.c.claim(Claim("r", n, "host", 100, 6, 5, False, []), lambda g: r.replies.__setitem__("again", g))
    assert r.got(n)[0] == r.replies["again"].agent == 5
    assert r.c.counts() == {"granted": 1, "refused": {}}


def test_another_scenarios_N_is_refused_at_once_and_the_run_end_refuses_the_rest():
    r = Run()
    assert r.got(r.claim(1, N=10)) == (0, "agents", False)
    r.live = set(range(1, 7))
    waiting = r.claim(2)
    r.c.close()
    assert r.got(waiting) == (0, "ended", False)
    assert any("CLAIM REFUSED (agents)" in line for line in r.lines)


@pytest.mark.parametrize("env,host,want", [
    ({"JOB_COMPLETION_INDEX": "2"}, "job-2-x7k", 3),                # 0-based
    ({"SLOT": "4"}, "c0ffee", 4),                                   # 1-based
    ({"SLOT": "dh9txk1p8b9"}, "c0ffee", 0),                         # a node id: no index
    ({"SLOT": "9"}, "c0ffee", 0),                                   # beyond N
    ({"KUBERNETES_SERVICE_HOST": "10.0.0.1"}, "etcnet-agent-5", 6),  # a StatefulSet ordinal
    ({}, "etcnet-agent-5", 0),                                      # not under Kubernetes
    ({"JOB_COMPLETION_INDEX": "x", "SLOT": "2"}, "h", 2),
])
def test_an_orchestrators_index_is_a_hint(env, host, want):
    got, why = hint(env, host, 6)
    assert got == want
    assert (why == "") == (want == 0 and not any(k in env for k in ("SLOT", "JOB_COMPLETION_INDEX")))


@pytest.mark.parametrize("text,value", [("auto", "auto"), ("AUTO", "auto"), ("3", 3)])
def test_id_values(text, value):
    assert id_value(text) == value


@pytest.mark.parametrize("text", ["0", "-1", "x", "", "1.5"])
def test_bad_id_values(text):
    with pytest.raises(ValueError):
        id_value(text)


def test_credentials_of_agent_k_make_the_claim_k_and_refuse_another_id():
    from agent.ids import speaks_as
    from agent.options import Wish

    assert speaks_as(Wish(0, False, (2, 5)), "agent5") == Wish(
        5, True, (5,), "id 5 from the credentials (user agent5)")
    assert speaks_as(Wish(5, True, ()), "agent5") == Wish(5, True, ())
    assert speaks_as(Wish(0, False, ()), "robot") == Wish(0, False, ())
    with pytest.raises(ValueError, match="--id 3: the credentials are user agent5's"):
        speaks_as(Wish(3, True, ()), "agent5")


class FakeClaimant:
    """transport/claimant.py's Claimant with the replies given in advance."""

    def __init__(self, *replies):
        self.replies, self.asked, self.released = list(replies), [], False

    def wait_supervisor(self, every, say):
        pass

    def ask(self, payload, timeout):
        self.asked.append(payload)
        return self.replies.pop(0)

    def granted(self):
        self.released = True


def _join(claimant, wish):
    from agent.ids import join
    from agent.options import AgentOptions

    said = []
    opts = join(claimant, NONCE, 6, AgentOptions(0, "r", wish=wish), "scenario paper", said.append)
    return opts, said


NONCE = "00000000000000aa"


def test_join_asks_the_same_claim_again_after_no_answer_and_takes_the_grant():
    from agent.options import Wish
    from protocol.wire.messages import Grant, encode

    c = FakeClaimant(None, encode(Grant("r", NONCE, 4, 6, "", True)))
    opts, said = _join(c, Wish(4, False, (4,), "preferred id 4 (SLOT 4)"))
    assert (opts.agent_id, opts.restore, c.released) == (4, True, True)
    assert len(c.asked) == 2 and c.asked[0] == c.asked[1]  # one claim, one nonce
    assert said == ["preferred id 4 (SLOT 4)", "no answer to the claim in 30 s; asking again"]


@pytest.mark.parametrize("reply,line", [
    ("want: expected 0..6, found 9", "rejected the claim: want: expected 0..6"),
    (b"\xc1", "a message this agent rejects"),
    ("grant-of-another", "answered another claim"),
    ("refused-held", "--id 2: agent 2 of run r is held by a live agent"),
    ("refused-agents", "scenario paper: 6 agents, but the supervisor of run r runs 10"),
])
def test_join_says_in_one_line_why_it_has_no_id(reply, line):
    from agent.ids import ClaimRefused
    from agent.options import Wish
    from protocol.wire.messages import Grant, encode

    reply = {"grant-of-another": encode(Grant("r", "0" * 16, 2, 6, "", False)),
             "refused-held": encode(Grant("r", NONCE, 0, 6, "held", False)),
             "refused-agents": encode(Grant("r", NONCE, 0, 10, "agents", False))}.get(reply, reply)
    c = FakeClaimant(reply)
    with pytest.raises(ClaimRefused, match=re.escape(line)):
        _join(c, Wish(2, True, ()))
    assert not c.released
