"""The run folder: JSON lines flushed as they come, so an interrupted run keeps what it saw."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import IO, Callable

Tap = Callable[[str, dict], None]


class Recorder:
    """``events.jsonl``, ``telemetry.jsonl``, ``log.txt`` and ``dashboard.log`` under ``out``."""

    def __init__(self, out: Path, log_name: str = "log.txt") -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.out = out
        self.log_name = log_name
        self._files: dict[str, IO[str]] = {}
        # called with (file name, record) for every record written: the live Foxglove view
        self.taps: list[Tap] = []
        self.t_start = time.monotonic()
        self.wall_start = time.time()  # log.txt stamps are seconds after this wall instant

    def _file(self, name: str) -> IO[str]:
        if name not in self._files:
            self._files[name] = (self.out / name).open("a", buffering=1)
        return self._files[name]

    def jsonl(self, name: str, obj: dict) -> None:
        f = self._file(name)
        f.write(json.dumps(obj) + "\n")
        f.flush()
        for tap in self.taps:
            tap(name, obj)

    def log(self, line: str, echo: bool = True) -> None:
        stamped = f"[{time.monotonic() - self.t_start:8.3f}s] {line}"
        self._file(self.log_name).write(stamped + "\n")
        for tap in self.taps:
            tap(self.log_name, {"line": line, "wall": time.time()})
        if echo:
            print(stamped, flush=True)

    def dashboard(self, line: str) -> None:
        self._file("dashboard.log").write(line + "\n")

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
