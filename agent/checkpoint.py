"""Checkpoints of one agent in the run folder, written in place and torn by nothing.

A checkpoint goes to one of two slot files (``agent<i>.ckpt`` and ``agent<i>.ckpt.b``), the
one not holding the newest, overwritten in place by one ``pwritev``: a header (magic, version,
length, CRC-32) and the pickle. A reader (the restarted agent) takes the slot with the highest
version whose CRC holds, so a write cut off by the agent's death leaves the previous checkpoint
to read. It is a pickle: it is read back only by the agent that wrote it, from its own folder,
never from the network. Nothing is synced to disk: a checkpoint is for a process that dies,
and the page cache outlives the process.

Why not a temporary file renamed over the old one: on ext4 a rename over a file makes
the kernel write the new file back first, and with other writes queued on the disk (an image
build, containers being made) that took up to 440 ms in one checkpoint, 0.7 ms on a quiet
disk; an overwrite in place took at most 0.09 ms in the same test (docs/performance.md).

The checkpoints are written by a thread, every 20 steps and at the boundary after each record
sent; before a record is sent, its sequence number and payload are noted in the same way in two
small slot files (``agent<i>.ckpt.sent``, ``.sent.b``), at once: a restarted agent must never
reuse a sequence number. The pickle of a checkpoint costs about a millisecond of the agent's
CPU, and a record no longer waits for it.
"""

from __future__ import annotations

import os
import pickle
import struct
import threading
import time
import zlib
from pathlib import Path

from protocol.wire import keys
FORMAT = 2
# a slot's header: magic, version (one more each checkpoint), length and CRC-32 of the pickle
HEADER = struct.Struct("<4sQII")
MAGIC = b"ETCK"


def path_for(folder: Path, agent: int) -> Path:
    return folder / keys.checkpoint_file(agent)


def slots(path: Path) -> tuple[Path, Path]:
    """The two slot files of the checkpoint ``path``."""
    return path, path.with_name(path.name + ".b")


def _read_slot(slot: Path) -> tuple[int, bytes] | None:
    """(version, pickle) of a slot file, or None: absent, empty, torn or not a checkpoint."""
    try:
        raw = slot.read_bytes()
    except FileNotFoundError:
        return None
    if len(raw) < HEADER.size:
        return None
    magic, version, length, crc = HEADER.unpack_from(raw)
    blob = raw[HEADER.size:HEADER.size + length]
    if magic != MAGIC or len(blob) != length or zlib.crc32(blob) != crc:
        return None
    return version, blob


def _newest(path: Path) -> tuple[int, bytes] | None:
    found = [got for got in map(_read_slot, slots(path)) if got is not None]
    return max(found, key=lambda got: got[0]) if found else None


def load(path: Path, agent: int, run: str) -> dict:
    """The newest whole checkpoint of ``agent`` in ``run``; FileNotFoundError when there is
    none, ValueError naming what does not match."""
    got = _newest(path)
    if got is None:
        raise FileNotFoundError(f"checkpoint {path}: no whole checkpoint in "
                                f"{' or '.join(p.name for p in slots(path))}")
    data = pickle.loads(got[1])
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


class Slots:
    """The two slot files of ``path``: each write overwrites the older one in place, so the
    newest and the one before it are never both being written."""

    def __init__(self, path: Path) -> None:
        self.path = path
        # versions go on from what the folder holds (a restarted agent's slots), so that the
        # newest is always the highest; each slot's version, to overwrite the older one
        self.version_of = [got[0] if got else 0 for got in map(_read_slot, slots(path))]
        # opened now, before the real-time phase: a file's creation is the journal's business
        self.fds = [os.open(p, os.O_RDWR | os.O_CREAT, 0o644) for p in slots(path)]

    @property
    def newest(self) -> int:
        return max(self.version_of)

    def write(self, version: int, blob: bytes) -> None:
        k = self.version_of.index(min(self.version_of))
        # one write of header and blob (not copied into one buffer); a longer earlier one's
        # tail is past the length
        head = HEADER.pack(MAGIC, version, len(blob), zlib.crc32(blob))
        if os.pwritev(self.fds[k], [head, blob], 0) != len(head) + len(blob):
            raise OSError(f"checkpoint {self.path}: short write to slot {k}")
        self.version_of[k] = version


def sent_path(path: Path) -> Path:
    """Where the checkpoint ``path``'s agent notes each record before it sends it."""
    return path.with_name(path.name + ".sent")


def last_sent(path: Path, run: str) -> tuple[int, bytes] | None:
    """(sequence number, payload) of the last record the agent of checkpoint ``path`` began to
    send in ``run``, or None (none noted, or another run's)."""
    got = _newest(sent_path(path))
    if got is None:
        return None
    noted_run, seq, payload = pickle.loads(got[1])
    return (seq, payload) if noted_run == run else None


class Writer:
    """Writes checkpoints of one agent to ``path``, newest wins, never an older over a newer;
    and notes each record before it is sent (:meth:`sending`)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.slots, self.sent = Slots(path), Slots(sent_path(path))
        self.version = self.written = self.slots.newest
        self.lock = threading.Lock()
        self.cv = threading.Condition()
        self.pending: tuple[int, bytes] | None = None
        self.busy = False  # the thread has taken a job and not finished writing it
        self.thread = threading.Thread(target=self._run, name="checkpoint", daemon=True)
        self.thread.start()

    def sending(self, run: str, seq: int, payload: bytes) -> None:
        """Note the record ``seq`` before it is sent (one ``pwritev``, tens of microseconds): a
        restarted agent whose checkpoint is older goes on after it, never reusing ``seq``, and
        can still answer a refetch of it (agent/restore.py)."""
        self.sent.write(self.sent.newest + 1, pickle.dumps((run, seq, payload)))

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
            self.slots.write(version, blob)
            self.written = version
