"""``run.mcap``: a run folder as an MCAP recording for Foxglove (written with the Foxglove SDK).

Built at the end of a run from the folder's files, so the real-time loop never pays for it: the
full-precision states and ``||e_i||`` come from ``agent_summaries.jsonl``, the events' thetahat
and arrival wall times from ``events.jsonl``, the counters from ``telemetry.jsonl``, the lines
from ``log.txt``. The folder's files ride along as MCAP attachments, so ``etcnet replay`` can
re-render a run from its ``run.mcap`` alone.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import foxglove
import numpy as np

from protocol.errors import EtcnetError
from supervisor.runfolder import topics
from supervisor.runfolder.reader import FILES, RunFolder, load_run
from supervisor.runfolder.topics import Message, Topics

MCAP_FILE = "run.mcap"


def messages(run: RunFolder) -> list[Message]:
    """Every message of the recording, in sim-time order."""
    out = _states(run) + _events(run) + _log(run)
    out += [topics.counters(r["agent"], r, run.h, r.get("wall", run.wall_at(r["step"])))
            for r in run.telemetry]
    out.sort(key=lambda m: m.log_time)
    return out


def _telemetry_steps(run: RunFolder) -> dict[int, float]:
    """Each telemetry instant (step) and the wall time its last record was seen."""
    seen: dict[int, float] = {}
    for r in run.telemetry:
        wall = r.get("wall", run.wall_at(r["step"]))
        seen[r["step"]] = max(seen.get(r["step"], wall), wall)
    return seen


def _states(run: RunFolder) -> list[Message]:
    sc, out = run.scenario, []
    tr = sc.trigger
    walls = _telemetry_steps(run)
    by_key = {(r["agent"], r["step"]): r for r in run.telemetry}
    xs = _state_arrays(run)
    curve = run.consensus()
    for s, wall in sorted(walls.items()):
        thr = tr.c0 + tr.c1 * np.exp(-tr.alpha * s * run.h)
        for i in range(1, sc.N + 1):
            sm, tel = run.summaries.get(i), by_key.get((i, s))
            if sm is not None and s <= sm["step"]:  # full precision from the agent's summary
                x, e = xs[i][s], sm["e"][s]
            elif tel is not None:
                x, e = tel["x"], tel["e"]
            else:
                continue
            w = tel["wall"] if tel is not None and "wall" in tel else run.wall_at(s)
            out.append(topics.state(i, s, run.h, list(x), e, thr, w))
        if curve is not None and s < len(curve[1]):
            out.append(topics.consensus(s, run.h, curve[1][s], sc.N, wall))
    return out


def _state_arrays(run: RunFolder) -> dict[int, list[list[float]]]:
    """Each summarised agent's states per step, as lists of floats (JSON-ready)."""
    n = run.scenario.n
    return {i: np.asarray(sm["x"]).reshape(-1, n).tolist() for i, sm in run.summaries.items()}


def _events(run: RunFolder) -> list[Message]:
    """Events after t = 0 from the agents' summaries (complete), details from events.jsonl."""
    sc, out = run.scenario, []
    seen = {(r["agent"], r["step"]): r for r in run.events}
    xs = _state_arrays(run)
    flat = []
    for i in range(1, sc.N + 1):
        sm = run.summaries.get(i)
        steps = sm["event_steps"] if sm else [r["step"] for r in run.events
                                               if r["agent"] == i and r["step"] > 0]
        for s in steps:
            rec = seen.get((i, s), {})
            x = rec.get("x")
            if x is None and sm is not None:
                x = xs[i][s]
            wall = rec.get("wall", run.wall_at(s))
            out.append(topics.event(i, s, run.h, x, rec.get("theta"), rec.get("seq"), wall))
            flat.append((s, i, wall))
    for total, (s, i, wall) in enumerate(sorted(flat), start=1):
        out.append(topics.network_event(i, s, run.h, total, wall))
    return out


def _log(run: RunFolder) -> list[Message]:
    wall0 = run.summary.get("log_wall0")
    if wall0 is None:
        return []
    return [topics.log(run.sim_at(wall0 + dt), line, wall0 + dt) for dt, line in run.log]


def write_mcap(folder: Path, path: Path | None = None) -> Path:
    """Write ``run.mcap`` (or ``path``) from the run folder ``folder``."""
    run = load_run(folder)
    path = path or folder / MCAP_FILE
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=ctx)
    try:
        sink = Topics(ctx)
        for msg in messages(run):
            sink.send(msg)
        now = time.time_ns()
        for name in FILES:
            f = folder / name
            if f.exists():
                media = "application/json" if name.endswith(".json") else "text/plain"
                writer.attach(log_time=0, create_time=now, name=name, media_type=media,
                              data=f.read_bytes())
        writer.write_metadata("etcnet", {k: json.dumps(run.summary.get(k)) for k in
                                         ("run_id", "scenario", "rule", "init", "scale", "t0")})
        sink.close()
    finally:
        writer.close()
    return path


def attachments(mcap: Path) -> dict[str, bytes]:
    """The run folder files a ``run.mcap`` carries, by name; the error says what is wrong."""
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        try:
            found = {a.name: a.data for a in make_reader(f).iter_attachments() if a.name in FILES}
        except Exception as exc:  # the reader's errors for a file that is not MCAP vary
            raise EtcnetError(f"{mcap}: not an MCAP file ({type(exc).__name__}: {exc})") from None
    if "summary.json" not in found:
        raise EtcnetError(f"{mcap}: no run folder attachments (not written by etcnet?)")
    return found
