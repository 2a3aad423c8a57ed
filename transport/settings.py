"""Zenoh session settings as plain data (no zenoh import): the defaults and the flags.

``agent`` and ``supervisor`` turn these pairs into a ``zenoh.Config`` with
``insert_json5``. Multicast scouting is always off: endpoints are explicit.
"""

from __future__ import annotations

import json
import os
from typing import Sequence

# Zenoh's default lease: a process that dies is seen at once by its TCP close, so a short
# lease buys nothing but keep-alives (CPU while waiting) and false losses on a busy host
LEASE_MS = 10000
# Zenoh's shared memory off: with it on (Zenoh's default), a session's first put above 3 KB
# (here the summaries; every record from about 170 agents on) makes a 16 MiB pool that the
# kernel zeroes page by page: 1.6 GB in 100 agents at the same instant, more than a second of
# both cores (docs/performance.md). Records are a few KB and go by TCP across hosts anyway.
SHARED_MEMORY = "false"
# Zenoh's rx runtime (2 worker threads by default) handed over to its app runtime, in Zenoh's
# own ZENOH_RUNTIME syntax: with two rx workers both woke for each message received, about
# 30 us of CPU each; with the handover a subscriber process spends 19-29 % less CPU a message,
# and the senders' lag p99 of a 100-agent run was lower in 16 of 17 interleaved pairs (one app
# worker). The app runtime gets two workers, as rx had (Zenoh's own example of a handover):
# with one, a single blocked task can stall every link of the process, and a floor process of
# bench/scale.py stalled for seconds in 2 of 15 runs so (docs/design.md 8.18; docs/performance.md,
# "Zenoh's rx runtime"; bench/zenoh_runtime.py)
RUNTIME = "(rx: (handover: app), app: (worker_threads: 2))"


def runtime_env() -> None:
    """Set ``ZENOH_RUNTIME`` to :data:`RUNTIME` unless it is set already (the user's wins).

    Zenoh reads it once, when its first runtime starts (the first session opened in the
    process): :func:`transport.config.make_config` calls this, and every session is opened
    with a configuration made there.
    """
    os.environ.setdefault("ZENOH_RUNTIME", RUNTIME)


def settings(mode: str, connect: Sequence[str] = (), listen: Sequence[str] = (),
             cfg: Sequence[str] = (), extra: Sequence[tuple[str, str]] = ()) -> list[tuple[str, str]]:
    """``(key, json5 value)`` pairs for ``zenoh.Config.insert_json5``.

    Parameters
    ----------
    mode : str
        ``router``, ``peer`` or ``client``.
    connect, listen : sequence of str
        Endpoints such as ``tcp/127.0.0.1:7447``.
    cfg : sequence of str
        Extra ``KEY:VALUE`` entries (the ``--cfg`` flag), applied last.
    extra : sequence of (str, str)
        Pairs from the security options, applied before ``cfg``.
    """
    pairs = [("mode", json.dumps(mode)),
             ("scouting/multicast/enabled", "false"),
             ("transport/link/tx/lease", str(LEASE_MS)),
             ("transport/shared_memory/enabled", SHARED_MEMORY)]
    if mode == "router":
        pairs.append(("scouting/delay", "0"))
    if connect:
        pairs.append(("connect/endpoints", json.dumps(list(connect))))
        # a client started before its router waits for it instead of failing at once
        pairs.append(("connect/timeout_ms", "-1"))
        # retry a lost router every second, not with Zenoh's back-off up to 4 s: every client
        # is back within about a second of the router, so the supervisor judges them together
        pairs.append(("connect/retry", "{period_init_ms: 1000, period_max_ms: 1000, "
                      "period_increase_factor: 1}"))
    if listen:
        pairs.append(("listen/endpoints", json.dumps(list(listen))))
    pairs += list(extra)
    for entry in cfg:
        key, sep, value = entry.partition(":")
        if not sep or not key:
            raise ValueError(f"--cfg: expected KEY:VALUE, found {entry!r}")
        pairs.append((key, value))
    return pairs


# what one session may do on another's keys: nothing that speaks for it
SPEAKING = ["put", "delete", "reply", "declare_queryable", "liveliness_token"]
SUPERVISOR_USER = "supervisor"


def agent_user(agent: int) -> str:
    return f"agent{agent}"


def access_control(N: int) -> dict:
    """The router's ACL: agent i speaks only on ``etcnet/*/agent/<i>/**``; only the supervisor
    puts on the control key; the supervisor speaks for no agent.

    Everything else is allowed (subscribing, querying): the credentials already keep
    strangers out, and receivers decode every message strictly.
    """
    rules = [{"id": f"speak-as-{j}", "permission": "deny", "flows": ["ingress"],
              "messages": SPEAKING, "key_exprs": [f"etcnet/*/agent/{j}/**"]} for j in range(1, N + 1)]
    rules.append({"id": "control", "permission": "deny", "flows": ["ingress"],
                  "messages": SPEAKING, "key_exprs": ["etcnet/*/control", "etcnet/*/supervisor/**"]})
    subjects = [{"id": agent_user(i), "usernames": [agent_user(i)]} for i in range(1, N + 1)]
    subjects.append({"id": SUPERVISOR_USER, "usernames": [SUPERVISOR_USER]})
    policies = [{"id": f"policy-{agent_user(i)}", "subjects": [agent_user(i)],
                 "rules": [f"speak-as-{j}" for j in range(1, N + 1) if j != i] + ["control"]}
                for i in range(1, N + 1)]
    policies.append({"id": "policy-supervisor", "subjects": [SUPERVISOR_USER],
                     "rules": [f"speak-as-{j}" for j in range(1, N + 1)]})
    return {"enabled": True, "default_permission": "allow", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_security(dictionary_file: str, N: int) -> list[tuple[str, str]]:
    """Settings of a router that authenticates every session and applies :func:`access_control`."""
    return [("transport/auth/usrpwd/dictionary_file", json.dumps(dictionary_file)),
            ("access_control", json.dumps(access_control(N)))]


def parse_credentials(text: str, field: str) -> tuple[str, str]:
    """``user:password`` on one line; ValueError names ``field`` otherwise."""
    user, sep, password = text.strip().partition(":")
    if not sep or not user or not password or "\n" in password:
        raise ValueError(f"{field}: expected one line 'user:password'")
    return user, password


def client_credentials(user: str, password: str) -> list[tuple[str, str]]:
    return [("transport/auth/usrpwd/user", json.dumps(user)),
            ("transport/auth/usrpwd/password", json.dumps(password))]


def tls(ca: str | None, cert: str | None, key: str | None) -> list[tuple[str, str]]:
    """TLS files by path: the CA that signed the peer, and this side's certificate and key."""
    pairs = []
    if ca:
        pairs.append(("transport/link/tls/root_ca_certificate", json.dumps(ca)))
    if cert and key:
        pairs += [("transport/link/tls/listen_certificate", json.dumps(cert)),
                  ("transport/link/tls/listen_private_key", json.dumps(key)),
                  ("transport/link/tls/connect_certificate", json.dumps(cert)),
                  ("transport/link/tls/connect_private_key", json.dumps(key))]
    elif cert or key:
        raise ValueError("--tls-cert and --tls-key: expected both or neither")
    return pairs
