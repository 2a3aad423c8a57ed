"""How a network run ended: one name, one exit code, one sentence for the report and stderr.

Every ending writes the run folder; ``summary.json`` carries ``ending``, ``signal`` (for an
interrupted run), ``ending_detail`` and ``exit_code``.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class Ending:
    """One way a run ends."""

    name: str
    code: int
    text: str


ENDINGS = {e.name: e for e in (
    Ending("complete", 0, "Complete: every agent reached T and sent its summary"),
    Ending("error", 1, "Ended by an unexpected error"),
    Ending("refused", 3, "Start refused"),
    Ending("lost", 4, "Reached T without every agent: agents lost or summaries missing"),
    Ending("join_timeout", 5, "Not started: the agents did not all join in time"),
    Ending("agent_died", 5, "Not started: an agent process exited before the start"),
    Ending("interrupted", 130, "Interrupted"),
)}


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


def exit_code(ending: str, signame: str | None) -> int:
    """The documented exit code (README): 128 + the signal number for an interrupted run."""
    if ending == "interrupted" and signame:
        return 128 + signal.Signals[signame].value
    return ENDINGS[ending].code


def sentence(net: dict, steps: int) -> str:
    """The report's line on how the run ended."""
    e = ENDINGS[net["ending"]]
    text = f"**{e.text}**"
    if net["ending"] == "interrupted":
        text += f" ({net.get('signal') or 'signal'}): partial run, up to step {net.get('final_step')} of {steps}"
    if net.get("ending_detail"):
        text += f": {net['ending_detail']}"
    return text + f". Exit code {net['exit_code']}."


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
