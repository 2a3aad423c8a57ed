"""The command-line flags every etcnet process shares (argparse only, no zenoh; no I/O but a
look that a named file opens).

``add_zenoh_flags`` gives the zenoh-python examples' ``-m/-e/-l/-c`` flags (plus ``--cfg`` and
the TLS files); :class:`ZenohFlags` is what they say, typed, for the library functions.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from typing import Callable, NoReturn


def add_zenoh_flags(p: argparse.ArgumentParser, mode: bool = True, connect: bool = True) -> None:
    """The standard zenoh-python connection flags, plus TLS files by path."""
    if mode:
        p.add_argument("-m", "--mode", choices=["peer", "client", "router"], help="zenoh session mode")
    if connect:
        p.add_argument("-e", "--connect", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable)")
    p.add_argument("-l", "--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable)")
    p.add_argument("-c", "--config", metavar="FILE", help="zenoh JSON5 configuration file")
    p.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                   help="zenoh configuration entry, e.g. 'transport/link/tx/lease:1000'")
    # a missing file would only show as the router's timeout (Zenoh reads it when it connects)
    p.add_argument("--tls-ca", type=readable_file, metavar="PEM",
                   help="CA certificate that signed the other side (tls/ endpoints)")
    p.add_argument("--tls-cert", type=readable_file, metavar="PEM", help="this side's TLS certificate")
    p.add_argument("--tls-key", type=readable_file, metavar="PEM", help="this side's TLS private key")


@dataclass(frozen=True)
class ZenohFlags:
    """The standard connection flags as given (``mode`` None: the command's default)."""

    mode: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config: str | None = None
    cfg: tuple[str, ...] = ()
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None

    @classmethod
    def of(cls, args: argparse.Namespace) -> "ZenohFlags":
        """The flags of a command line parsed with :func:`add_zenoh_flags`."""
        return cls(getattr(args, "mode", None), tuple(getattr(args, "connect", ())),
                   tuple(args.listen), args.config, tuple(args.cfg), args.tls_ca, args.tls_cert,
                   args.tls_key)


class OneLineParser(argparse.ArgumentParser):
    """Usage errors in one line naming the option (``etcnet run: error: argument --scale:
    expected a finite number > 0, found 'nan'``), exit 2, no usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def number(minimum: float | None = None, above: float | None = None) -> Callable[[str], float]:
    """An argparse type: a finite float, ``>= minimum`` or ``> above``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        bad = not math.isfinite(value) or (minimum is not None and value < minimum) or (
            above is not None and value <= above)
        if bad:
            bound = (f" >= {minimum:g}" if minimum is not None else
                     f" > {above:g}" if above is not None else "")
            raise argparse.ArgumentTypeError(f"expected a finite number{bound}, found {text!r}")
        return value
    return parse


def integer(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer ``>= minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, found {text!r}")
        return value
    return parse


PORTS = range(0, 65536)


def port(text: str) -> int:
    """An argparse type: a TCP port 0..65535 (0: any free port, where a listener takes it)."""
    if not text.isdigit() or int(text) not in PORTS:
        raise argparse.ArgumentTypeError(f"expected a port {PORTS.start}..{PORTS.stop - 1}, "
                                         f"found {text!r}")
    return int(text)


def readable_file(text: str) -> str:
    """An argparse type: the path of a file this process can read (opened once, to know)."""
    try:
        with open(text, "rb"):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"expected a readable file, found {text!r} ({exc.strerror})") from None
    return text


RUN_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def run_id(text: str) -> str:
    """An argparse type: a run id is one key-expression chunk (no '/', '*', '$', '?', '#')."""
    if not RUN_ID.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected 1-64 letters, digits, '_', '.' or '-', found {text!r}")
    return text


def rule_spec(text: str) -> str:
    """An argparse type: a trigger rule, ``NAME`` or ``module:Name``, either with
    ``(key=value,...)``; its syntax checked here, the rule itself when the scenario loads
    (its module may lie in the scenario's folder)."""
    from protocol.errors import ScenarioError
    from protocol.rules import split_spec

    try:
        split_spec(text)
    except ScenarioError as exc:
        raise argparse.ArgumentTypeError(f"expected {exc.expected}, found {exc.found}") from None
    return text.strip()
