"""Progress bars for long work (rich) on a terminal; nothing at all on a pipe or in a file."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Callable, Iterator

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
    TimeRemainingColumn

Advance = Callable[[int], None]


def _nothing(n: int = 1) -> None:
    return None


@contextmanager
def progress_bar(total: int, what: str, show: bool = True) -> Iterator[Advance]:
    """Yield ``advance(n)``; draw a bar of ``total`` units only when stdout is a terminal."""
    if not (show and sys.stdout.isatty()):
        yield _nothing
        return
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(),
                  transient=True) as bar:
        task = bar.add_task(what, total=total)
        yield lambda n=1: bar.advance(task, n)
