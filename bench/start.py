"""The start of a run: CPU per agent start and seconds from launch to start, per launcher.

Usage: python bench/start.py [--sizes 6,20,50,100] [--launchers subprocess,fork] [--repeat 1]

For each N (the paper's example for 6, random digraphs with a spanning tree otherwise) and each
``etcnet run --launcher``, one run: the CPU of each agent process (from /proc) when its log says
``ready`` (handshake done, initial records held: it then only waits for the start), the fork
server's CPU shared out per agent, the supervisor's CPU up to the start, and the seconds from
launching ``etcnet run`` to t0, split by the supervisor's log into its phases: boot (imports,
session), spawn (the last agent launched), joined (every liveliness token), ready (every
handshake and initial record), clocks (the clock check) and the start lead. Once t0 is known
the run is interrupted (SIGINT: every agent stops), and the bench waits until no process of it
is left before the next.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from bench.realtime import paper, random_scenario  # noqa: E402
from bench.scale import cpu_of  # noqa: E402

# supervisor.run.network_run.RunOptions.start_lead: t0 is this long after the start line is logged
START_LEAD_S = 0.5
POLL_S = 0.1
STAMP = re.compile(r"^\[\s*([0-9.]+)s\] (.*)$", re.M)


@dataclass
class Watch:
    """What the bench reads of one run as it goes: pids, stamps, each agent's CPU at ready."""

    out: Path
    N: int
    pids: dict[int, int] = field(default_factory=dict)
    ready_cpu: dict[int, float] = field(default_factory=dict)
    ready_wall: dict[int, float] = field(default_factory=dict)
    offsets: dict[int, int] = field(default_factory=dict)
    stamps: dict[str, float] = field(default_factory=dict)
    t0: float | None = None

    def poll(self) -> None:
        log = self.out / "log.txt"
        text = log.read_text() if log.exists() else ""
        self.pids = {int(a): int(p) for a, p in re.findall(r"agent (\d+): pid (\d+)", text)}
        marks = {"spawn": lambda ln: ln.startswith(f"agent {self.N}: pid"),
                 "joined": lambda ln: "agents joined" in ln,
                 "ready": lambda ln: "clock offset" in ln,  # the clock check follows every ready
                 "clocks": lambda ln: ln.startswith("start: t0")}
        for stamp, line in STAMP.findall(text):
            for phase, seen in marks.items():
                if seen(line):
                    self.stamps.setdefault(phase, float(stamp))
        m = re.search(r"start: t0 = ([0-9.]+)", text)
        self.t0 = float(m.group(1)) if m else None
        for agent, pid in self.pids.items():
            if agent not in self.ready_cpu:
                self._look_ready(agent, pid)

    def _look_ready(self, agent: int, pid: int) -> None:
        path = self.out / "agents" / f"agent-{agent}.log"
        try:
            with path.open("rb") as f:
                f.seek(self.offsets.get(agent, 0))
                tail = f.read()
        except FileNotFoundError:
            return
        if b": ready" in tail:
            # at once: during the launch both cores are busy, and an idle-priority read could
            # wait there for seconds
            self.ready_cpu[agent] = cpu_of([pid], idle=False)
            self.ready_wall[agent] = time.time()
        else:
            # keep a partial line for the next look
            self.offsets[agent] = self.offsets.get(agent, 0) + max(0, tail.rfind(b"\n") + 1)


def fork_servers(pid: int) -> set[int]:
    """The children of ``pid`` that are fork servers (agent/forkserver.py)."""
    try:
        kids = [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except (FileNotFoundError, ProcessLookupError):
        return set()
    found = set()
    for kid in kids:
        try:
            cmd = Path(f"/proc/{kid}/cmdline").read_bytes()
            if b"agent.forkserver" in cmd or cmd.startswith(b"etcnet fork server"):
                found.add(kid)
        except (FileNotFoundError, ProcessLookupError):
            continue
    return found


def alive(pids: list[int]) -> list[int]:
    left = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            continue
        if state != "Z":
            left.append(pid)
    return left


def one_run(text: str, N: int, launcher: str, tmp: Path) -> dict:
    sc, out = tmp / f"s{N}.toml", tmp / f"run{N}-{launcher}-{time.monotonic_ns()}"
    sc.write_text(text)
    launch = time.time()
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(sc), "--launcher", launcher,
                            "--out", str(out), "--join-timeout", "300"], stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True, cwd=REPO)
    w = Watch(out, N)
    servers: set[int] = set()
    while w.t0 is None and sup.poll() is None:
        w.poll()
        servers |= fork_servers(sup.pid)
        time.sleep(POLL_S)
    sup_cpu = cpu_of([sup.pid])
    w.poll()
    while len(w.ready_cpu) < N and sup.poll() is None:
        time.sleep(POLL_S)
        w.poll()
    server_cpu = cpu_of(sorted(servers))
    if w.t0 is None or len(w.ready_cpu) < N:
        return {"error": (sup.stderr.read() or "no start").strip().splitlines()[-1:]}
    sup.send_signal(signal.SIGINT)
    watched = list(w.pids.values()) + sorted(servers)
    while alive(watched):
        time.sleep(POLL_S)
    # the agents are gone; the rest is the supervisor's report (the reference), not the start
    sup.kill()
    sup.wait()
    wall0 = w.t0 - START_LEAD_S - w.stamps["clocks"]
    phases = {"boot": wall0 - launch}
    last = wall0
    for phase in ("spawn", "joined", "ready", "clocks"):
        at = wall0 + w.stamps.get(phase, w.stamps["clocks"])
        phases[phase], last = at - last, at
    phases["lead"] = w.t0 - last
    cpus = sorted(w.ready_cpu.values())
    return {"launch_to_start": w.t0 - launch, "phases": phases, "agent_ms": [1e3 * c for c in cpus],
            "server_ms_per_agent": 1e3 * server_cpu / N, "sup_s": sup_cpu,
            "per_start_ms": 1e3 * (sum(cpus) + server_cpu) / N}


def row(launcher: str, N: int, runs: list[dict]) -> str:
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return f"{launcher:>10} {N:>4} failed: {runs[0]['error']}"
    med = lambda key: statistics.median(r[key] for r in ok)  # noqa: E731
    starts = sorted(r["launch_to_start"] for r in ok)
    per = sorted(r["per_start_ms"] for r in ok)
    agent_med = statistics.median(statistics.median(r["agent_ms"]) for r in ok)
    agent_max = max(max(r["agent_ms"]) for r in ok)
    ph = {k: statistics.median(r["phases"][k] for r in ok) for k in ok[0]["phases"]}
    return (f"{launcher:>10} {N:>4} {starts[0]:>6.1f} {statistics.median(starts):>6.1f} "
            f"{per[0]:>6.0f} {statistics.median(per):>6.0f} {agent_med:>6.0f} {agent_max:>6.0f} "
            f"{med('server_ms_per_agent'):>6.1f} {med('sup_s'):>6.2f}  "
            + " ".join(f"{ph[k]:>5.1f}" for k in ("boot", "spawn", "joined", "ready", "clocks", "lead")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="6,20,50,100")
    ap.add_argument("--launchers", default="subprocess,fork")
    ap.add_argument("--repeat", type=int, default=1, help="runs per N and launcher (min and median shown)")
    a = ap.parse_args()
    head = (f"{'launcher':>10} {'N':>4} {'start s':>13} {'CPU/start ms':>13} {'agent ms':>13} "
            f"{'srv ms':>6} {'sup s':>6}  {'boot':>5} {'spawn':>5} {'join':>5} {'ready':>5} "
            f"{'clock':>5} {'lead':>5}")
    sub = (f"{'':>10} {'':>4} {'min':>6} {'med':>6} {'min':>6} {'med':>6} {'med':>6} {'max':>6} "
           f"{'/agent':>6} {'':>6}  (seconds of launch to start, medians)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for N in (int(n) for n in a.sizes.split(",")):
            text = paper(4.0) if N == 6 else random_scenario(N, 4.0)
            for launcher in a.launchers.split(","):
                runs = [one_run(text, N, launcher, Path(tmp)) for _ in range(a.repeat)]
                rows.append(row(launcher, N, runs))
                print(rows[-1], file=sys.stderr, flush=True)
    print(f"CPU per agent start: the agent processes at 'ready' plus the fork server shared out, "
          f"from /proc; {os.cpu_count()} cores; {a.repeat} run(s) each")
    print(head)
    print(sub)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
