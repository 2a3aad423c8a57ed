"""``etcnet delay-proxy``: a TCP proxy that holds every byte D ms each way (tc netem stand-in)."""

from __future__ import annotations

import argparse

from transport.flags import number


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", required=True, metavar="HOST:PORT")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help="where to forward")
    p.add_argument("--delay-ms", type=number(minimum=0), required=True, metavar="D",
                   help="held this long each way")


def run(args: argparse.Namespace) -> int:
    from supervisor.tools.delayproxy import ProxySpec, parse_hostport, serve
    from transport.title import set_title

    set_title(f"delay-proxy {args.listen} -> {args.to} ({args.delay_ms:g} ms)")
    spec = ProxySpec(parse_hostport(args.listen, "--listen"), parse_hostport(args.to, "--to"),
                     args.delay_ms / 1e3)
    try:
        serve(spec)
    except OSError as exc:  # the bind: the only OS error that leaves serve (a peer's is handled)
        raise ValueError(f"--listen {args.listen}: {exc.strerror or exc}") from None
    return 0
