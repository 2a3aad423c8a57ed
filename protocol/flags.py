"""The command-line flags every etcnet process shares (argparse only, no zenoh, no I/O)."""

from __future__ import annotations

import argparse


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
    p.add_argument("--tls-ca", metavar="PEM", help="CA certificate that signed the other side (tls/ endpoints)")
    p.add_argument("--tls-cert", metavar="PEM", help="this side's TLS certificate")
    p.add_argument("--tls-key", metavar="PEM", help="this side's TLS private key")
