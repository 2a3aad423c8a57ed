"""Key expressions, defined once: ``etcnet/<run>/...``; agent ids are 1-based."""

from __future__ import annotations

import re

PREFIX = "etcnet"
_AGENT_KEY = re.compile(rf"^{PREFIX}/([^/]+)/agent/(\d+)/([a-z]+)$")


def agent_key(run: str, agent: int, topic: str) -> str:
    """``etcnet/<run>/agent/<i>/<topic>``; topics: event, handshake, status, alive, latest."""
    return f"{PREFIX}/{run}/agent/{agent}/{topic}"


def all_agents(run: str, topic: str) -> str:
    """Wildcard over every agent of a run."""
    return f"{PREFIX}/{run}/agent/*/{topic}"


def control_key(run: str) -> str:
    """Supervisor to agents: handshake, start, stop."""
    return f"{PREFIX}/{run}/control"


def supervisor_alive(run: str) -> str:
    return f"{PREFIX}/{run}/supervisor/alive"


def supervisor_scenario(run: str) -> str:
    """The supervisor's queryable: the run's scenario, rule, init, hash, start (``etcnet watch``)."""
    return f"{PREFIX}/{run}/supervisor/scenario"


def router_alive() -> str:
    """The token of an ``etcnet router`` (for anyone who watches routers come and go)."""
    return f"{PREFIX}/router/alive"


def parse_agent_key(key: str) -> tuple[str, int, str] | None:
    """``(run, agent, topic)`` of an agent key, or None if it is not one."""
    m = _AGENT_KEY.match(str(key))
    return (m.group(1), int(m.group(2)), m.group(3)) if m else None


def checkpoint_file(agent: int) -> str:
    """File name of an agent's checkpoint in the run's checkpoint folder."""
    return f"agent{agent}.ckpt"


def claim_key(run: str) -> str:
    """The supervisor's queryable that answers agents' id claims."""
    return f"{PREFIX}/{run}/supervisor/claim"


def claimant_key(run: str, nonce: str) -> str:
    """The liveliness token an agent holds from before its claim to its exit."""
    return f"{PREFIX}/{run}/claimant/{nonce}"


def all_claimants(run: str) -> str:
    return f"{PREFIX}/{run}/claimant/*"


def claimant_nonce(key: str) -> str:
    """The nonce of a claimant token's key (its last chunk)."""
    return str(key).rpartition("/")[2]
