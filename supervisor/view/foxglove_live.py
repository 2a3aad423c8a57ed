"""A live view in Foxglove: the SDK's WebSocket server, fed while the run goes on.

The server listens on loopback only (connect Foxglove to ``ws://127.0.0.1:PORT``; from another
host, tunnel it: ``ssh -L PORT:127.0.0.1:PORT``). The topics and schemas are those of
``run.mcap`` (``supervisor.runfolder.topics``); it is fed from the records the supervisor writes to its run
folder (a ``Recorder`` tap), so the run's own code path is unchanged.
"""

from __future__ import annotations


import foxglove

from protocol.errors import EtcnetError
from supervisor.runfolder import topics
from supervisor.view.dashboard import View
from supervisor.runfolder.recorder import Recorder
from supervisor.runfolder.topics import Message, Topics

HOST = "127.0.0.1"


class LiveServer:
    """The Foxglove WebSocket server of one run (or replay).

    Parameters
    ----------
    view : View
        The dashboard's view, already updated with each telemetry record when ``on_record`` sees
        it: its consensus error is the one of a common step.
    port : int
        TCP port on 127.0.0.1; 0 picks a free one (see ``port``).
    """

    def __init__(self, view: View, port: int) -> None:
        self.view = view
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name="etcnet", host=HOST, port=port,
                                                context=self.context)
        except RuntimeError as exc:  # the SDK's FoxgloveError, e.g. the port is taken
            raise EtcnetError(f"--foxglove {port}: cannot serve on {HOST}:{port} ({exc}); "
                              "pass another port, or 0 for a free one") from None
        self.sink = Topics(self.context)
        self.sink.declare_all(view.N)
        self.events = 0
        self.t = 0.0  # newest sim time seen: log lines are stamped with it
        self._common: tuple[int, float] | None = None

    @property
    def port(self) -> int:
        return self.server.port

    def send(self, msg: Message) -> None:
        self.t = max(self.t, msg.log_time / 1e9)
        self.sink.send(msg)

    def on_record(self, name: str, rec: dict) -> None:
        """A ``Recorder`` tap: one record written to the run folder, as Foxglove messages."""
        h = self.view.h
        if name == "telemetry.jsonl":
            i, wall = rec["agent"], rec.get("wall", 0.0)
            self.send(topics.state(i, rec["step"], h, rec["x"], rec["e"], rec["threshold"], wall))
            self.send(topics.counters(i, rec, h, wall))
            if self.view.common is not None and self.view.common != self._common:
                self._common = self.view.common
                step, err = self._common
                self.send(topics.consensus(step, h, err, len(self.view.alive) or self.view.N, wall))
        elif name == "events.jsonl" and rec["step"] > 0:
            self.events += 1
            self.send(topics.event(rec["agent"], rec["step"], h, rec["x"], rec.get("theta"),
                                   rec.get("seq"), rec["wall"]))
            self.send(topics.network_event(rec["agent"], rec["step"], h, self.events, rec["wall"]))
        elif name.endswith(".txt") or name.endswith(".log"):
            self.send(topics.log(self.t, rec["line"], rec["wall"]))

    def close(self) -> None:
        self.sink.close()
        self.server.stop()


def start_live(port: int | None, view: View, rec: Recorder) -> LiveServer | None:
    """Start the server when ``--foxglove`` was given and feed it from ``rec``'s records."""
    if port is None:
        return None
    live = LiveServer(view, port)
    rec.taps.append(live.on_record)
    rec.log(f"foxglove: serving ws://{HOST}:{live.port} (open it in Foxglove: "
            "Open connection, Foxglove WebSocket)")
    return live
