"""A finished run again (``etcnet replay RUN``), from its folder or its ``run.mcap``.

The dashboard is played from ``telemetry.jsonl`` at a chosen speed (sim seconds per wall second;
0: as fast as it can), optionally into Foxglove live, then the report, figures, ``summary.json``
and ``run.mcap`` are made again from the agents' summaries by the same code as ``etcnet run``
(``write_outputs``), into a new folder (default ``RUN/replay``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path

from protocol.errors import EtcnetError
from supervisor.view.dashboard import Dashboard, View
from supervisor.view.foxglove_live import LiveServer
from supervisor.runfolder.files import fresh_folder
from supervisor.runfolder.recorder import Recorder
from supervisor.runfolder.report import write_outputs
from supervisor.runfolder.mcap_file import attachments, messages
from supervisor.runfolder.reader import FILES, RunFolder, load_run
from supervisor.runfolder.topics import Message

REPLAY_LOG = "replay.log"


def replay(src: Path, out: Path | None = None, overwrite: bool = False, speed: float = 0.0,
           foxglove: int | None = None) -> tuple[Path, dict]:
    """Play the run folder (or ``run.mcap``) ``src`` at ``speed`` and write it again into
    ``out`` (default ``RUN/replay``); the folder and its summary."""
    # read what to replay before anything is written
    run = None
    if src.is_dir():
        run = load_run(src)
        files = {name: (src / name).read_bytes() for name in FILES if (src / name).exists()}
    elif src.is_file():
        files = attachments(src)
    else:
        raise EtcnetError(f"RUN {src}: expected a run folder or its run.mcap, found nothing there")
    base = src if src.is_dir() else src.parent
    # the default folder is named as what it is: a user who gave no --out did not choose it
    out = fresh_folder(out if out is not None else base / "replay", overwrite,
                       "--out" if out is not None else "replay's default folder")
    for name, data in files.items():
        (out / name).write_bytes(data)
    # a folder was read above; an MCAP's attachments are read where they were written
    run = replace(run, path=out) if run is not None else load_run(out)
    rec = Recorder(out, log_name=REPLAY_LOG)
    live = None
    try:
        if foxglove is not None:
            live = LiveServer(View(run.scenario.N, run.h, run.scenario.run.T), foxglove)
            print(f"foxglove: serving ws://127.0.0.1:{live.port}", flush=True)
        # the figures take seconds (matplotlib): drawn while the dashboard plays, so that a
        # replay at --speed S takes T / S, not T / S and then the figures
        rendering = Rendering(run, rec)
        try:
            play(run, speed, rec, live)
        finally:
            net = rendering.result()
    finally:
        if live is not None:
            live.close()
        rec.close()
    return out, net


def play(run: RunFolder, speed: float, rec: Recorder, live: LiveServer | None) -> None:
    """The dashboard (and the Foxglove messages) of ``run`` in sim-time order, paced by ``speed``."""
    sc = run.scenario
    wall = [run.wall_at(0)]
    view = live.view if live is not None else View(sc.N, run.h, sc.run.T)
    view.clock = lambda: wall[0]  # the run's own wall time, not the replay's
    view.alive.update(range(1, sc.N + 1))
    timeline: list[tuple[int, int, Message | dict]] = [
        (round(r["step"] * run.h * 1e9), 0, r) for r in run.telemetry]
    if live is not None:
        timeline += [(m.log_time, 1, m) for m in messages(run)]
    timeline.sort(key=lambda item: item[:2])
    began, next_line = time.monotonic(), 0.0
    every = max(speed, 1.0)  # a line per second of sim time, or per wall second when paced
    with Dashboard(view) as dash:
        for ns, kind, item in timeline:
            t = ns / 1e9
            if speed > 0:
                time.sleep(max(0.0, began + t / speed - time.monotonic()))
            if kind == 0:
                wall[0] = item.get("wall", run.wall_at(item["step"]))
                view.update(item["agent"], item)
            else:
                live.send(item)
            if t >= next_line:
                rec.dashboard(dash.refresh())
                next_line = t + every
        view.alive -= set(run.summary.get("agents_lost", []))
        rec.dashboard(dash.refresh())


class Rendering:
    """:func:`rerender` on a thread of its own (the only one that draws: pyplot is not shared)."""

    def __init__(self, run: RunFolder, rec: Recorder) -> None:
        self.out: dict | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(run, rec), name="rerender")
        self.thread.start()

    def _run(self, run: RunFolder, rec: Recorder) -> None:
        try:
            self.out = rerender(run, rec)
        except BaseException as exc:  # noqa: BLE001  (raised again by result())
            self.error = exc

    def result(self) -> dict:
        """The summary, once the thread is done; its exception raised here."""
        self.thread.join()
        if self.error is not None:
            raise self.error
        assert self.out is not None
        return self.out


def rerender(run: RunFolder, rec: Recorder) -> dict:
    """Summary, figures, report and ``run.mcap`` again, with the code of ``etcnet run``."""
    return write_outputs(run.result(), rec)
