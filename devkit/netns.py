"""Hosts as network namespaces on a bridge, with delay (a TCP proxy) and loss (nftables).

Used by the multi-host tests and ``bench/netem.py``. Every namespace and process made
here is removed by :meth:`Namespaces.close`, also after a failure.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import IO, Sequence

from devkit.processes import stop
from transport.settings import agent_user
from supervisor.credentials import make_secrets

REPO = Path(__file__).resolve().parents[1]
SUBNET = "10.231.7"
HOSTS = ("router", "agentsA", "agentsB", "super")
ROUTER_PORT, PROXY_PORT = 7447, 7448


def _ip(*args: str, ns: str | None = None) -> None:
    cmd = ["ip", "netns", "exec", ns, "ip", *args] if ns else ["ip", *args]
    subprocess.run(cmd, check=True, capture_output=True, timeout=20)


class Namespaces:
    """Namespaces ``etc<pid><host>`` on a bridge in a switch namespace; removed on close."""

    def __init__(self, hosts: Sequence[str] = HOSTS) -> None:
        tag = f"etc{os.getpid() % 100000}"
        self.hosts = tuple(hosts)
        self.switch = f"{tag}sw"
        self.ns = {h: f"{tag}{h[:5]}{k}" for k, h in enumerate(self.hosts)}
        self.addr = {h: f"{SUBNET}.{k + 1}" for k, h in enumerate(self.hosts)}
        self.made: list[str] = []
        self.procs: list[subprocess.Popen] = []

    def up(self) -> None:
        _ip("netns", "add", self.switch)
        self.made.append(self.switch)
        _ip("link", "add", "br0", "type", "bridge", ns=self.switch)
        _ip("link", "set", "br0", "up", ns=self.switch)
        for k, host in enumerate(self.hosts):
            ns = self.ns[host]
            _ip("netns", "add", ns)
            self.made.append(ns)
            inner, outer = f"eth{k}x{os.getpid() % 1000}", f"sw{k}x{os.getpid() % 1000}"
            _ip("link", "add", inner, "type", "veth", "peer", "name", outer)
            _ip("link", "set", inner, "netns", ns)
            _ip("link", "set", outer, "netns", self.switch)
            _ip("link", "set", outer, "master", "br0", "up", ns=self.switch)
            _ip("addr", "add", f"{self.addr[host]}/24", "dev", inner, ns=ns)
            _ip("link", "set", inner, "up", ns=ns)
            _ip("link", "set", "lo", "up", ns=ns)

    def spawn(self, host: str, argv: list[str], log: IO | int) -> subprocess.Popen:
        """``python ARGV`` inside ``host``'s namespace."""
        proc = subprocess.Popen(["ip", "netns", "exec", self.ns[host], sys.executable, *argv],
                                cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.procs.append(proc)
        return proc

    def router_endpoint(self, delay_ms: float, log: IO | int, secure: Path | None = None) -> str:
        """Start the router (and a delay proxy in front of it if ``delay_ms``); its endpoint.

        With ``secure``, the router requires the credentials in that folder.
        """
        addr = self.addr["router"]
        extra = [] if secure is None else ["--secure", str(secure)]
        self.spawn("router", ["-m", "supervisor", "router", "-l", f"tcp/{addr}:{ROUTER_PORT}", *extra],
                   log)
        if not delay_ms:
            return f"tcp/{addr}:{ROUTER_PORT}"
        self.spawn("router", ["-m", "supervisor", "delay-proxy", "--listen", f"{addr}:{PROXY_PORT}",
                              "--to", f"{addr}:{ROUTER_PORT}", "--delay-ms", str(delay_ms)], log)
        return f"tcp/{addr}:{PROXY_PORT}"

    def second_router(self, first: str, log: IO | int, secure: Path | None = None) -> str:
        """A router in ``router2`` connected to the ``first`` router's endpoint; its endpoint."""
        addr = self.addr["router2"]
        extra = [] if secure is None else ["--secure", str(secure)]
        self.spawn("router2", ["-m", "supervisor", "router", "-l", f"tcp/{addr}:{ROUTER_PORT}",
                               "-e", first, *extra], log)
        return f"tcp/{addr}:{ROUTER_PORT}"

    def drop(self, host: str, fraction: float) -> None:
        """Drop ``fraction`` of the TCP packets entering and leaving ``host`` (nftables)."""
        rules = ("table inet etcloss {\n"
                 + "".join(f"  chain {hook} {{ type filter hook {hook} priority 0; policy accept;\n"
                           f"    meta l4proto tcp numgen random mod 10000 < {round(fraction * 1e4)} "
                           "drop\n  }\n" for hook in ("input", "output"))
                 + "}\n")
        subprocess.run(["ip", "netns", "exec", self.ns[host], "nft", "-f", "-"], input=rules,
                       text=True, check=True, capture_output=True, timeout=20)

    def close(self) -> None:
        stop(self.procs, 5.0)
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "delete", ns], capture_output=True, timeout=20)


def run_across(bed: Namespaces, out: Path, run: str, scale: float, delay_ms: float = 0.0,
               loss: float = 0.0, scenario: Path = REPO / "scenarios" / "paper.toml",
               timeout: float = 240, secure: Path | None = None) -> tuple[int, list[int]]:
    """Router (behind a delay proxy if asked), agents 1-3, agents 4-6, supervisor, one host each.

    ``delay_ms`` is agent to agent, one way: the proxy holds half of it on each link.
    Loss, if any, is applied in the router's namespace. With a ``router2`` host, a second
    router connected to the first serves agents 4-6 (the supervisor stays on the first). With ``secure`` (a folder) every
    process authenticates with its own credentials from there. Returns the supervisor's exit code
    and the agents'. Process output goes to ``out``/../``run``.log.
    """
    n_agents = 6
    creds = None if secure is None else make_secrets(secure, n_agents)
    log = (out.parent / f"{run}.log").open("w")
    endpoint = bed.router_endpoint(delay_ms / 2, log, secure)
    if loss:
        bed.drop("router", loss)
    endpoint_b = bed.second_router(endpoint, log, secure) if "router2" in bed.hosts else endpoint

    def flags(i: int) -> list[str]:
        return [] if creds is None else ["--credentials", str(creds.cred(agent_user(i)))]

    agents = [bed.spawn("agentsA" if i <= n_agents // 2 else "agentsB",
                        ["-m", "agent", str(scenario), "--id", str(i), "--run", run,
                         "-e", endpoint if i <= n_agents // 2 else endpoint_b, *flags(i)], log)
              for i in range(1, n_agents + 1)]
    sec = [] if secure is None else ["--secure", str(secure)]
    sup = bed.spawn("super", ["-m", "supervisor", "run", str(scenario), "--external", "--run-id", run,
                              "-e", endpoint, "--scale", str(scale), "--out", str(out), *sec], log)
    code = sup.wait(timeout=timeout)
    return code, [a.wait(timeout=30) for a in agents]
