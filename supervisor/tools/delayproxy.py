"""``etcnet delay-proxy``: a TCP proxy that holds every byte for a fixed time each way.

``tc netem`` is not available on every kernel; this stands in for it between network
namespaces (or hosts). Order and content are kept; only the time changes.
"""

from __future__ import annotations

import asyncio
import signal
from dataclasses import dataclass

from transport.flags import PORTS

CHUNK = 65536


@dataclass(frozen=True)
class ProxySpec:
    """Listen on ``listen`` (host, port), forward to ``target``, ``delay`` seconds each way."""

    listen: tuple[str, int]
    target: tuple[str, int]
    delay: float


def parse_hostport(text: str, field: str) -> tuple[str, int]:
    """``HOST:PORT`` (``tcp/`` allowed in front); ValueError names ``field`` otherwise."""
    host, sep, port = text.removeprefix("tcp/").rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) not in PORTS:
        raise ValueError(f"{field}: expected HOST:PORT (PORT {PORTS.start}..{PORTS.stop - 1}), "
                         f"found {text!r}")
    return host, int(port)


async def _pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: float) -> None:
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

    async def hold_and_send() -> None:
        while True:
            due, data = await queue.get()
            wait = due - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            if not data:
                writer.close()
                return
            writer.write(data)
            await writer.drain()

    sender = asyncio.create_task(hold_and_send())
    try:
        while data := await reader.read(CHUNK):
            queue.put_nowait((loop.time() + delay, data))
    except ConnectionError:
        pass
    queue.put_nowait((loop.time() + delay, b""))
    try:
        await sender
    except ConnectionError:
        pass


async def _serve(spec: ProxySpec, ready: asyncio.Event | None = None) -> None:
    async def handle(c_reader: asyncio.StreamReader, c_writer: asyncio.StreamWriter) -> None:
        try:
            t_reader, t_writer = await asyncio.open_connection(*spec.target)
        except OSError:
            c_writer.close()
            return
        try:
            await asyncio.gather(_pump(c_reader, t_writer, spec.delay),
                                 _pump(t_reader, c_writer, spec.delay), return_exceptions=True)
        except asyncio.CancelledError:  # the proxy is stopping: open connections just end
            pass

    server = await asyncio.start_server(handle, *spec.listen)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    print(f"delay-proxy: {spec.listen[0]}:{spec.listen[1]} -> {spec.target[0]}:{spec.target[1]}, "
          f"{spec.delay * 1e3:g} ms each way", flush=True)
    async with server:
        await stop.wait()


def serve(spec: ProxySpec) -> None:
    """Proxy until SIGTERM or SIGINT."""
    asyncio.run(_serve(spec))
