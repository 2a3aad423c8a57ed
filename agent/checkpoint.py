"""Atomic checkpoints of one agent in the run folder.

A checkpoint is written to a temporary file in the same folder and renamed over the old
one, so a reader (the restarted agent) finds the previous or the new one, never a torn
file. It is a pickle: it is read back only by the agent that wrote it, from its own run
folder, never from the network.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

from protocol import keys

FORMAT = 1


def path_for(folder: Path, agent: int) -> Path:
    return folder / keys.checkpoint_file(agent)


def save(path: Path, data: dict) -> None:
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        pickle.dump({"format": FORMAT, **data}, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def load(path: Path, agent: int, run: str) -> dict:
    """The checkpoint of ``agent`` in ``run``; ValueError names what does not match."""
    with open(path, "rb") as f:
        data = pickle.load(f)
    for key, want in (("format", FORMAT), ("agent", agent), ("run", run)):
        if data.get(key) != want:
            raise ValueError(f"checkpoint {path}: {key}: expected {want!r}, found {data.get(key)!r}")
    return data
