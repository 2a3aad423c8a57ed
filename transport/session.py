"""Opening a session: a wait that says what it waits for, and Zenoh's refusals in one line."""

from __future__ import annotations

import threading
from typing import Callable, Sequence

import zenoh

from transport.config import reason

# a line while waiting for a router this often (seconds)
SAY_EVERY_S = 5.0


def quiet_logs() -> None:
    """Zenoh's own log: errors only, unless RUST_LOG says otherwise."""
    zenoh.init_log_from_env_or("error")


def open_session(conf: zenoh.Config, connect: Sequence[str], say: Callable[[str], None],
                 every: float = SAY_EVERY_S) -> zenoh.Session:
    """``zenoh.open`` in a helper thread while this one reports the wait every ``every`` s.

    The wait itself blocks (``Event.wait``); a configuration or a listen address Zenoh refuses
    raises ValueError naming the flag; so does a connect timeout set in ``conf``.
    """
    done = threading.Event()
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["session"] = zenoh.open(conf)
        except zenoh.ZError as exc:
            box["error"] = exc
        done.set()

    threading.Thread(target=target, name="zenoh-open", daemon=True).start()
    waited = 0.0
    while not done.wait(every):
        waited += every
        if connect:
            say(f"waiting for the router at {', '.join(connect)}: {waited:.0f} s")
    if "error" in box:
        text = reason(box["error"])  # type: ignore[arg-type]
        flag = "-e" if "connect" in text else "-l" if "listen" in text.lower() else "-e/-l"
        raise ValueError(f"{flag}: zenoh could not open the session: {text}")
    return box["session"]  # type: ignore[return-value]
