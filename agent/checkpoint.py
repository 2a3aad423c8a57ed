"""Atomic checkpoints of one agent in the run folder.

A checkpoint is written to a temporary file in the same folder and renamed over the old
one, so a reader (the restarted agent) finds the previous or the new one, never a torn
file. It is a pickle: it is read back only by the agent that wrote it, from its own run
folder, never from the network.

The file write costs the real-time loop about a millisecond when six agents share two
cores, so the periodic checkpoints are written by a thread; the one taken before a record
is sent is written at once, since a restarted agent must never reuse a sequence number.
"""

from __future__ import annotations

import os
import pickle
import threading
import time
from pathlib import Path

from protocol.wire import keys
FORMAT = 1


def path_for(folder: Path, agent: int) -> Path:
    return folder / keys.checkpoint_file(agent)


def load(path: Path, agent: int, run: str) -> dict:
    """The checkpoint of ``agent`` in ``run``; ValueError names what does not match."""
    with open(path, "rb") as f:
        data = pickle.load(f)
    for key, want in (("format", FORMAT), ("agent", agent), ("run", run)):
        if data.get(key) != want:
            raise ValueError(f"checkpoint {path}: {key}: expected {want!r}, found {data.get(key)!r}")
    return data


def resumable(folder: Path, agent: int, run: str, T: float) -> bool:
    """Whether ``folder`` holds a checkpoint of ``agent`` in ``run`` while that run still goes.

    ``T`` is the run's horizon in sim seconds. A checkpoint of another run, or of this run id
    after its horizon (a volume kept from an earlier run of the same id), is no reason to
    restore: the agent starts afresh.
    """
    try:
        data = load(path_for(folder, agent), agent, run)
    except (FileNotFoundError, ValueError):  # none, or another run's, agent's or format's
        return False
    return time.time() < data["t0"] + T / data["scale"]


class Writer:
    """Writes checkpoints of one agent to ``path``, newest wins, never an older over a newer."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.version = 0
        self.written = 0
        self.lock = threading.Lock()
        self.cv = threading.Condition()
        self.pending: tuple[int, bytes] | None = None
        self.busy = False  # the thread has taken a job and not finished writing it
        self.thread = threading.Thread(target=self._run, name="checkpoint", daemon=True)
        self.thread.start()

    def submit(self, data: dict, now: bool) -> None:
        """Checkpoint ``data``: written before returning if ``now``, else by the thread."""
        self.version += 1
        blob = pickle.dumps({"format": FORMAT, **data}, protocol=pickle.HIGHEST_PROTOCOL)
        if now:
            self._write(self.version, blob)
            return
        with self.cv:
            self.pending = (self.version, blob)
            self.cv.notify_all()

    def flush(self) -> None:
        """Write what is still queued (at exit); return once every checkpoint is on disk."""
        with self.cv:
            job, self.pending = self.pending, None
        if job is not None:
            self._write(*job)
        with self.cv:
            # a write the thread had begun: without this wait a restore may read the one before
            while self.busy:
                self.cv.wait()

    def _run(self) -> None:
        while True:
            with self.cv:
                while self.pending is None:
                    self.cv.wait()
                job, self.pending = self.pending, None
                self.busy = True
            try:
                self._write(*job)
            finally:
                with self.cv:
                    self.busy = False
                    self.cv.notify_all()

    def _write(self, version: int, blob: bytes) -> None:
        with self.lock:
            if version <= self.written:
                return
            tmp = self.path.with_suffix(f".tmp{os.getpid()}")
            with open(tmp, "wb") as f:
                f.write(blob)
            os.replace(tmp, self.path)
            self.written = version
