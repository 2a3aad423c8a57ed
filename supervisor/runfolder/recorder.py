"""The run folder: JSON lines flushed as they come, so an interrupted run keeps what it saw."""

from __future__ import annotations

import time
from pathlib import Path
from typing import IO, Any, Callable

import orjson

Tap = Callable[[str, dict], None]
# a record's theta is (N - 1) n numbers: the standard library's json.dumps took 475 us for one
# at N = 100 on the main thread that also takes every message; orjson 10 us, the same numbers
# (shortest round-trip form). NaN and infinities cannot come here: the wire refuses them.
_DUMPS_OPTIONS = orjson.OPT_APPEND_NEWLINE | orjson.OPT_SERIALIZE_NUMPY


def _plain(value: Any) -> Any:
    """What orjson does not know natively (a numpy scalar, a tuple subclass): a plain value."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


class Recorder:
    """``events.jsonl``, ``telemetry.jsonl``, ``log.txt`` and ``dashboard.log`` under ``out``."""

    def __init__(self, out: Path, log_name: str = "log.txt") -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.out = out
        self.log_name = log_name
        self._files: dict[str, IO[bytes]] = {}
        # called with (file name, record) for every record written: the live Foxglove view
        self.taps: list[Tap] = []
        self.t_start = time.monotonic()
        self.wall_start = time.time()  # log.txt stamps are seconds after this wall instant

    def _file(self, name: str) -> IO[bytes]:
        if name not in self._files:
            # unbuffered: each line is on disk (in the page cache) once written
            self._files[name] = (self.out / name).open("ab", buffering=0)
        return self._files[name]

    def jsonl(self, name: str, obj: dict) -> None:
        self._file(name).write(orjson.dumps(obj, default=_plain, option=_DUMPS_OPTIONS))
        for tap in self.taps:
            tap(name, obj)

    def log(self, line: str, echo: bool = True) -> None:
        stamped = f"[{time.monotonic() - self.t_start:8.3f}s] {line}"
        self._file(self.log_name).write((stamped + "\n").encode())
        for tap in self.taps:
            tap(self.log_name, {"line": line, "wall": time.time()})
        if echo:
            print(stamped, flush=True)

    def dashboard(self, line: str) -> None:
        self._file("dashboard.log").write((line + "\n").encode())

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
