"""Every record delivery of a real run against its deadline, from the run folder alone.

A record of agent j stamped at step s is due at its receiver i's boundary ``s + delay``, whose
wall deadline is ``t0 + (s + delay) h / scale + phase_offset(i)`` (agent/runtime.py). The
agents' summaries carry each record's publish instant (``pub_wall``, by sequence number) and
each delivery's arrival stamp (``recv_wall``: the instant the transport's handler saw it), so
every delivery has an arrival minus deadline (negative: on time, late or not), an arrival
minus publish, and every record a publish minus its own nominal instant (the sender's lag).
``bench/scale.py`` prints these beside the floor's (``bench/floor.py``, same deadlines).

``by_burst``: the deliveries and those after their deadline by how many records were stamped
at the same step as theirs (1, 2, ... :data:`BURST_TOP` or more): late records come in the
steps where many agents fire at once (docs/performance.md, "Late records come with bursts").
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from agent.runtime import phase_offset
from protocol.scenario import load

# the last bucket of by_burst: this many records stamped at one step, or more
BURST_TOP = 5


def percentiles_ms(v: np.ndarray) -> dict:
    """p50, p99 and max of ``v`` (seconds) in milliseconds; None for no value."""
    if v.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": 1e3 * float(np.median(v)), "p99": 1e3 * float(np.percentile(v, 99)),
            "max": 1e3 * float(v.max())}


def by_burst(stamps: list[int], lateness: list[float], per_step: Counter) -> dict[int, list[int]]:
    """Deliveries and those after the deadline, ``{k: [deliveries, after]}``, by the number
    ``k`` of records stamped at a delivery's own step (``per_step``; the last k counts
    :data:`BURST_TOP` or more)."""
    found: dict[int, list[int]] = {}
    for step, late in zip(stamps, lateness):
        cell = found.setdefault(min(per_step[step], BURST_TOP), [0, 0])
        cell[0] += 1
        cell[1] += late > 0
    return dict(sorted(found.items()))


def summaries(out: Path) -> dict[int, dict]:
    """The agents' summaries by id (the last of an agent that sent more than one)."""
    found = {}
    for line in (out / "agent_summaries.jsonl").read_text().splitlines():
        obj = json.loads(line)
        found[obj["agent"]] = obj
    return found


def deliveries(out: Path) -> dict:
    """The delivery figures of run folder ``out`` (its scenario copy, summary.json and the
    agents' summaries): counts, lateness, transit and the senders' lag, in ms."""
    sc = load(out / "scenario.toml")
    net = json.loads((out / "summary.json").read_text())
    t0, scale, N, delay = net["t0"], net["scale"], sc.N, sc.run.delay
    step_wall = sc.run.h / scale
    s = summaries(out)
    lateness, transit, sender_lag, stamps = [], [], [], []
    for i, si in s.items():
        offset = phase_offset(i, N) * step_wall
        for j, seq, arrived, _taken in si["recv_wall"]:
            steps = s.get(j, {}).get("event_steps", [])
            if not 1 <= seq <= len(steps):
                continue  # not a record of the run's steps (or its sender sent no summary)
            stamps.append(steps[seq - 1])
            lateness.append(arrived - (t0 + (steps[seq - 1] + delay) * step_wall + offset))
            pub = s[j]["pub_wall"]
            if seq < len(pub):
                transit.append(arrived - pub[seq])
    for j, sj in s.items():
        offset = phase_offset(j, N) * step_wall
        for seq, step in enumerate(sj["event_steps"], start=1):
            if seq < len(sj["pub_wall"]):
                sender_lag.append(sj["pub_wall"][seq] - (t0 + step * step_wall + offset))
    late = np.array(lateness)
    return {"events": sum(len(v["event_steps"]) for v in s.values()),
            "events_per_s": sum(len(v["event_steps"]) for v in s.values()) / (sc.run.T / scale),
            "deliveries": late.size, "after_deadline": int((late > 0).sum()),
            "late": sum(v["late"] for v in s.values()),
            "lateness": percentiles_ms(late), "transit": percentiles_ms(np.array(transit)),
            "sender_lag": percentiles_ms(np.array(sender_lag)),
            "by_burst": by_burst(stamps, lateness,
                                 Counter(t for v in s.values() for t in v["event_steps"]))}


def floor_deliveries(results: list[dict], t0: float, step_wall: float, delay: int,
                     offsets: dict[int, float]) -> dict:
    """The same figures for the floor that sends (bench/floor.py ``--plan``): its puts and
    arrivals held against the deadlines of the run's records (``offsets``: each process's
    phase in wall seconds); a floor's delivery is late when it arrives after its deadline."""
    sent = {r["agent"]: {int(s): w for s, w in r["sent"].items()} for r in results}
    lateness, transit, stamps = [], [], []
    for r in results:
        for j, step, arrived in r["arrivals"]:
            stamps.append(step)
            lateness.append(arrived - (t0 + (step + delay) * step_wall + offsets[r["agent"]]))
            if step in sent.get(j, {}):
                transit.append(arrived - sent[j][step])
    lag = [w - (t0 + s * step_wall + offsets[j]) for j, puts in sent.items() for s, w in puts.items()]
    late = np.array(lateness)
    return {"events": sum(len(p) for p in sent.values()), "deliveries": late.size,
            "late": int((late > 0).sum()), "after_deadline": int((late > 0).sum()),
            "lateness": percentiles_ms(late), "transit": percentiles_ms(np.array(transit)),
            "sender_lag": percentiles_ms(np.array(lag)),
            "by_burst": by_burst(stamps, lateness, Counter(s for p in sent.values() for s in p))}


def router_split(out: Path, probe: Path) -> dict:
    """Arrival minus publish of run folder ``out`` split at the router (bench/probe.py's file
    ``probe``): publish to the router's ingress stamp, the ingress to the probe's callback,
    and the ingress to each receiver's arrival stamp, in ms."""
    s = summaries(out)
    seen = {(a, q): (wall, ingress) for a, q, wall, ingress in json.loads(probe.read_text())}
    to_router, to_probe, to_receiver = [], [], []
    for j, sj in s.items():
        for seq, pub in enumerate(sj["pub_wall"]):
            if seq and (j, seq) in seen and seen[(j, seq)][1]:
                to_router.append(seen[(j, seq)][1] - pub)
                to_probe.append(seen[(j, seq)][0] - seen[(j, seq)][1])
    for si in s.values():
        for j, seq, arrived, _taken in si["recv_wall"]:
            if seq and (j, seq) in seen and seen[(j, seq)][1]:
                to_receiver.append(arrived - seen[(j, seq)][1])
    return {"to_router": percentiles_ms(np.array(to_router)),
            "router_to_probe": percentiles_ms(np.array(to_probe)),
            "router_to_receiver": percentiles_ms(np.array(to_receiver))}
