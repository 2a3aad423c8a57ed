"""How a run's phases end before their time: a signal, a start that cannot happen, an error.

Each becomes one ending of ``supervisor/runfolder/result.py`` (``ENDINGS``): every ending still
stops every agent and writes the run folder.
"""

from __future__ import annotations

import signal
from typing import Any, Callable


class Interrupted(BaseException):
    """SIGINT or SIGTERM during a run (a BaseException, like KeyboardInterrupt)."""

    def __init__(self, signum: int) -> None:
        self.name = signal.Signals(signum).name
        super().__init__(self.name)


class NotStarted(Exception):
    """The run could not start; ``ending`` is join_timeout or agent_died."""

    def __init__(self, ending: str, detail: str) -> None:
        self.ending = ending
        super().__init__(detail)


class StartRefused(NotStarted):
    """A check before the start failed; the message says which agent and why."""

    def __init__(self, detail: str) -> None:
        super().__init__("refused", detail)


class Signals:
    """SIGINT and SIGTERM raise :class:`Interrupted` once while armed; later ones are
    ignored, so the stop ladder and the report are never cut short."""

    def __init__(self) -> None:
        self.armed = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "Signals":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        self.armed = True
        return self

    def _handle(self, signum: int, _frame: Any) -> None:
        if self.armed:
            self.armed = False
            raise Interrupted(signum)

    def disarm(self) -> None:
        self.armed = False

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def guarded(body: Callable[[], None], on_error: Callable[[str, str, BaseException], None]) -> None:
    """Run ``body``; turn every way it can end into ``on_error(ending, detail, exc)``."""
    try:
        body()
    except Interrupted as exc:
        on_error("interrupted", "", exc)
    except NotStarted as exc:
        on_error(exc.ending, str(exc), exc)
    except Exception as exc:  # noqa: BLE001 - every ending writes the run folder
        on_error("error", f"{type(exc).__name__}: {exc}", exc)
