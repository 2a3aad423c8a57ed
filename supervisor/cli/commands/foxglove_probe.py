"""``etcnet foxglove-probe [URL]``: a ``--foxglove`` server's channels and a few messages, no app
needed (supervisor/tools/foxglove_client.py)."""

from __future__ import annotations

import argparse

from transport.flags import integer, number


def ws_url(text: str) -> str:
    """An argparse type: ``ws://HOST:PORT`` or ``wss://HOST:PORT`` (a path may follow)."""
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(text)
        good = parts.scheme in ("ws", "wss") and bool(parts.hostname) and parts.port is not None
    except ValueError:  # a port out of 0..65535 or not a number
        good = False
    if not good:
        raise argparse.ArgumentTypeError(f"expected ws://HOST:PORT or wss://HOST:PORT, found {text!r}")
    return text


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("url", nargs="?", type=ws_url, default="ws://127.0.0.1:8765",
                   help="the server, as --foxglove printed it (default ws://127.0.0.1:8765)")
    p.add_argument("--topic", action="append", metavar="TOPIC",
                   help="wait for one message of this topic (repeatable; default: any topic)")
    p.add_argument("--messages", type=integer(1), default=5, metavar="N",
                   help="without --topic: stop after N messages (default 5)")
    p.add_argument("--timeout", type=number(above=0), default=10.0, metavar="SECONDS",
                   help="give up after this long (default 10)")


def run(args: argparse.Namespace) -> int:
    import sys

    from supervisor.tools.foxglove_client import probe

    try:
        seen = probe(args.url, set(args.topic) if args.topic else None, args.messages,
                     args.timeout, print)
    except (OSError, ValueError) as exc:  # refused, no such host, not a WebSocket server
        raise ValueError(f"URL {args.url}: no Foxglove server answered ({exc})") from None
    said = f"{len(seen.channels)} channels, {seen.messages} messages"
    if seen.timed_out:
        print(f"etcnet foxglove-probe: {args.timeout:g} s passed with {said}, fewer than asked for",
              file=sys.stderr)
        return 1
    print(f"foxglove-probe: {said}")
    return 0
