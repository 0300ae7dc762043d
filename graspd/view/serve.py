"""Run an aiohttp application on a TCP address until SIGTERM / SIGINT."""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Callable, Coroutine
from typing import Any

from aiohttp import web

from graspd.errors import ConfigError

LOOPBACK = ("127.0.0.1", "::1", "localhost")
SHUTDOWN_S = 2.0  # requests still running then are cancelled


def check_host(key: str, host: str, allow_remote: bool) -> None:
    """Loopback only, unless the configuration says otherwise in so many words."""
    if host not in LOOPBACK and not allow_remote:
        raise ConfigError(f"{key}: {host!r} is not a loopback address; set allow_remote = "
                          "true to serve other interfaces")


def stop_on_signals() -> asyncio.Event:
    """An event that SIGTERM or SIGINT sets (a clean stop instead of a default death)."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(signum, stop.set)
    return stop


async def serve(app: web.Application, host: str, port: int,
                started: Callable[[int], None],
                also: Callable[[], Coroutine[Any, Any, None]] | None = None) -> int:
    """Serve ``app`` (and run ``also`` beside it) until a signal; 0."""
    runner = web.AppRunner(app, handle_signals=False, access_log=None,
                           shutdown_timeout=SHUTDOWN_S)
    await runner.setup()
    stop = stop_on_signals()
    extra: asyncio.Task[None] | None = None
    try:
        site = web.TCPSite(runner, host, port, reuse_address=True)
        try:
            await site.start()
        except OSError as err:
            raise ConfigError(f"cannot listen on {host}:{port}: {err.strerror or err}") \
                from None
        server = site._server
        sockets = getattr(server, "sockets", None) or []
        started(int(sockets[0].getsockname()[1]) if sockets else port)
        if also is not None:
            extra = asyncio.create_task(also())
        await stop.wait()
    finally:
        if extra is not None:
            extra.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await extra
        await runner.cleanup()
    return 0
