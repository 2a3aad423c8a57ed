"""A ``zenoh.Config`` from the standard flags, with Zenoh's errors turned into one line."""

from __future__ import annotations

import re
import socket
from typing import Sequence

import zenoh

from transport.settings import runtime_env, settings

# Zenoh's messages end with the Rust source location, of no use to a user
_LOCATION = re.compile(r"\s+at /\S+\.rs:\d+\.?")
_JSON5 = re.compile(r'Json5Err\(Message \{ msg: "(.*?)", location')
# a JSON5 syntax error is a drawing over several lines: "--> 1:4", the value, a caret, "= expected"
_DRAWN = re.compile(r"-->\s*(\d+):(\d+).*\n\s*= ([^\n]*)", re.S)


def reason(exc: BaseException) -> str:
    """Zenoh's error text in one line, without source locations and wrappers."""
    text = str(exc)
    m = _JSON5.search(text)
    text = m.group(1).replace("\\n", "\n") if m else text  # the message's newlines, escaped
    drawn = _DRAWN.search(text)
    if drawn:
        line, column, said = drawn.groups()
        text = f"{said} (at line {line}, column {column} of the value)"
    return " ".join(_LOCATION.sub("", text).split())


def make_config(mode: str, connect: Sequence[str], listen: Sequence[str], config_file: str | None,
                cfg: Sequence[str], extra: Sequence[tuple[str, str]] = ()) -> zenoh.Config:
    """``-c`` file first, then the defaults and the flags; ValueError names the flag at fault.

    Also sets Zenoh's runtime threads for the session to come (:func:`runtime_env`): a
    process makes its configuration before it opens its first session.
    """
    runtime_env()
    try:
        conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    except zenoh.ZError as exc:
        raise ValueError(f"-c {config_file}: {reason(exc)}") from None
    for key, value in settings(mode, connect, listen, cfg, extra):
        try:
            conf.insert_json5(key, value)
        except zenoh.ZError as exc:
            raise ValueError(f"{_flag_of(key)}: {reason(exc)}") from None
    return conf


def _flag_of(key: str) -> str:
    if key.startswith("connect/"):
        return "-e"
    if key.startswith("listen/"):
        return "-l"
    if key == "mode":
        return "-m"
    return f"--cfg {key}"


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on now, so two runs (two embedded routers) can go side by side."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]
