"""``graspd metrics``: the daemon's figures in the Prometheus exposition format.

A client of the control socket (like the view), so the daemon stays free of HTTP. It keeps one
:class:`DaemonLink` and reads ``status`` at every scrape: the daemon's own counters (faults by
kind, hand exchange timeouts, E-stops, actions by verdict; they count since the daemon
started, so an exporter restart loses nothing) and the gauges (loop lag, frames and frame age,
clients). Plan times come from the ``plan`` notifications into a histogram (that one starts
empty with the exporter). Served by prometheus-client on ``/metrics`` of an HTTP server bound
to 127.0.0.1 by default, and/or written atomically every ``interval_s`` to a ``.prom`` file for
the node exporter's textfile collector. While the daemon is away ``graspd_up`` is 0 and the
rest is absent.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from aiohttp import web
from prometheus_client import CollectorRegistry, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.exposition import CONTENT_TYPE_LATEST
from prometheus_client.registry import Collector

from graspd import logs
from graspd.rpc.client import DaemonUnavailable, RemoteError
from graspd.view.backend import DaemonLink

log = logs.get("metrics")

PLAN_BUCKETS_S = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)


class Exporter(Collector):
    """The metrics of one daemon; ``collect`` is what prometheus-client calls at each scrape."""

    def __init__(self, link: DaemonLink) -> None:
        self.link = link
        self.registry = CollectorRegistry(auto_describe=True)
        self.plan_seconds = Histogram("graspd_plan_seconds", "time to compute a plan",
                                      buckets=PLAN_BUCKETS_S, registry=self.registry)
        self.registry.register(self)
        self.status: dict[str, Any] | None = None
        self.scrape_ms = 0.0

    # -- events -----------------------------------------------------------------------------

    def observe(self, event: str, p: dict[str, Any]) -> None:
        if event == "plan" and isinstance(p.get("compute_ms"), int | float):
            self.plan_seconds.observe(float(p["compute_ms"]) / 1000.0)

    async def follow(self) -> None:
        """Count the notifications for as long as the exporter runs."""
        lst = self.link.listen()
        try:
            while True:
                event, params = await lst.get()
                self.observe(event, params)
        finally:
            self.link.unlisten(lst)

    async def refresh(self) -> None:
        """The latest ``status`` (None while the daemon is away)."""
        try:
            self.status = await self.link.call("status", timeout_s=2.0)
        except (DaemonUnavailable, RemoteError):
            self.status = None

    # -- exposition -------------------------------------------------------------------------

    def describe(self) -> Iterator[Metric]:
        return iter(())

    def collect(self) -> Iterator[Metric]:
        s = self.status
        scrape = GaugeMetricFamily("graspd_exporter_scrape_seconds",
                                   "how long the previous scrape took (status call + rendering)")
        scrape.add_metric([], self.scrape_ms / 1000.0)
        yield scrape
        up = GaugeMetricFamily("graspd_up", "1 when the daemon answered the last status call")
        up.add_metric([], 0.0 if s is None else 1.0)
        yield up
        if s is None:
            return
        st = GaugeMetricFamily("graspd_state", "the executor state (1 for the current one)",
                               labels=["state"])
        st.add_metric([str(s.get("state"))], 1.0)
        yield st
        lag = s.get("loop_lag_ms") or {}
        g = GaugeMetricFamily("graspd_event_loop_lag_seconds", "the daemon's event-loop lag",
                              labels=["which"])
        for which in ("last", "max", "max_while_planning"):
            if isinstance(lag.get(which), int | float):
                g.add_metric([which], float(lag[which]) / 1000.0)
        yield g
        cam = s.get("camera") or {}
        frames = CounterMetricFamily("graspd_frames", "frames delivered by the frame source")
        frames.add_metric([], float(cam.get("frames") or 0))
        yield frames
        if cam.get("age_s") is not None:
            age = GaugeMetricFamily("graspd_frame_age_seconds", "age of the latest frame")
            age.add_metric([], float(cam["age_s"]))
            yield age
        fault = GaugeMetricFamily("graspd_camera_fault", "1 while the camera is in fault")
        fault.add_metric([], 1.0 if cam.get("fault") else 0.0)
        yield fault
        clients = GaugeMetricFamily("graspd_clients", "clients connected to the control socket")
        clients.add_metric([], float(s.get("clients") or 0))
        yield clients
        uptime = GaugeMetricFamily("graspd_uptime_seconds", "time since the daemon started")
        uptime.add_metric([], float(s.get("uptime_s") or 0))
        yield uptime
        yield from counter_families(s.get("counters") or {})

    async def exposition(self) -> bytes:
        t0 = time.perf_counter()
        await self.refresh()
        text = generate_latest(self.registry)
        self.scrape_ms = (time.perf_counter() - t0) * 1000.0
        return text


def make_app(exporter: Exporter) -> web.Application:
    async def metrics(request: web.Request) -> web.Response:
        body = await exporter.exposition()
        return web.Response(body=body, headers={"Content-Type": CONTENT_TYPE_LATEST})

    async def lifecycle(app: web.Application) -> Any:
        exporter.link.start()
        task = asyncio.create_task(exporter.follow(), name="metrics-follow")
        yield
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await exporter.link.close()

    app = web.Application()
    app.router.add_get("/metrics", metrics)
    app.cleanup_ctx.append(lifecycle)
    return app


def write_textfile(path: Path, body: bytes) -> None:
    """Atomically replace ``path`` (the textfile collector reads ``*.prom`` files)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(body)
    tmp.replace(path)


async def textfile_loop(exporter: Exporter, path: Path, interval_s: float) -> None:
    while True:
        write_textfile(path, await exporter.exposition())
        await asyncio.sleep(interval_s)


def counter_families(c: dict[str, Any]) -> Iterator[Metric]:
    """The daemon's ``status.counters`` as Prometheus counters."""
    faults = CounterMetricFamily("graspd_faults", "entries into FAULT by kind", labels=["kind"])
    for kind, n in sorted((c.get("faults") or {}).items()):
        faults.add_metric([kind], float(n))
    yield faults
    timeouts = CounterMetricFamily("graspd_hand_exchange_timeouts",
                                   "faults because the hand did not answer an exchange in time")
    timeouts.add_metric([], float(c.get("hand_timeouts") or 0))
    yield timeouts
    estops = CounterMetricFamily("graspd_estops", "entries into ESTOP")
    estops.add_metric([], float(c.get("estops") or 0))
    yield estops
    actions = CounterMetricFamily("graspd_actions", "finished actions by kind and verdict",
                                  labels=["kind", "verdict"])
    for key, n in sorted((c.get("actions") or {}).items()):
        kind, _, verdict = key.partition(":")
        actions.add_metric([kind, verdict], float(n))
    yield actions
