"""Measure the daemon: status round trips (1 and 50 clients), loop lag while planning, demo steps.

Starts ``graspd run`` on config/demo.toml (fake hand, fake arm, synthetic scene) as a
subprocess with its socket in a temporary directory, then, from this process:

1. ``status`` round trips, one client, N sequential calls: p50, p99 (ms);
2. the same with 50 clients connected at once, each making N/50... calls concurrently;
3. while ``plan`` requests keep the planner thread busy, ``status`` round trips from another
   client and the daemon's own event-loop lag (``status.loop_lag_ms``, sampled by its
   supervisor every 0.1 s: how late a timer fires);
4. one grasp: the executor's step durations from the ``action`` done notification.

Usage: ``python scripts/measure_daemon.py [--calls 2000] [--model bh8-262]``. Round trips are
wall-clock times of ``RpcClient.call`` (client encode, socket, daemon dispatch, reply).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from graspd.rpc.client import RemoteError, RpcClient

ROOT = Path(__file__).resolve().parent.parent


def pct(values: list[float], p: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, round(p / 100 * (len(s) - 1)))]


def fmt(values: list[float]) -> str:
    return (f"p50 {pct(values, 50):.3f} ms, p99 {pct(values, 99):.3f} ms, max "
            f"{max(values):.3f} ms (n={len(values)})")


async def timed_calls(c: RpcClient, n: int, method: str = "status") -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        await c.call(method)
        out.append((time.perf_counter() - t0) * 1000)
    return out


async def measure(sock: Path, calls: int) -> dict[str, Any]:
    results: dict[str, Any] = {}
    one = await RpcClient.connect(sock)
    await timed_calls(one, 50)  # warm up
    results["status_1_client"] = fmt(await timed_calls(one, calls))
    clients = [await RpcClient.connect(sock) for _ in range(50)]
    per = max(20, calls // 50)
    lists = await asyncio.gather(*(timed_calls(c, per) for c in clients))
    results["status_50_clients"] = fmt([v for lst in lists for v in lst])
    for c in clients:
        await c.close()

    # Planning load: plan requests back to back from one client, status from another.
    planner = await RpcClient.connect(sock)
    stop = asyncio.Event()
    plan_ms: list[float] = []

    async def keep_planning() -> None:
        while not stop.is_set():
            r = await planner.call("plan", {"fresh": True}, timeout_s=60)
            plan_ms.append(r["compute_ms"])

    task = asyncio.create_task(keep_planning())
    await asyncio.sleep(0.5)
    during: list[float] = []
    end = time.monotonic() + 8.0
    while time.monotonic() < end:
        during.extend(await timed_calls(one, 10))
        await asyncio.sleep(0.01)
    stop.set()
    await task
    s = await one.call("status")
    results["plans_computed"] = (f"{len(plan_ms)}, compute median "
                                 f"{statistics.median(plan_ms):.0f} ms")
    results["status_while_planning"] = fmt(during)
    results["loop_lag_ms"] = s["loop_lag_ms"]

    # One grasp, if the planner offers a reachable configuration.
    try:
        started = await one.call("execute", {})
    except RemoteError as err:
        results["grasp"] = f"not run: {err.message[:160]}"
    else:
        while True:
            n = await one.notification(60)
            p = n["params"]
            if n["method"] == "action" and p.get("event") == "done":
                results["grasp"] = {"verdict": p["verdict"], "reason": p["reason"],
                                    "steps_ms": {st["state"]: round(st["duration_ms"] or 0)
                                                 for st in p["steps"]},
                                    "total_ms": round(p["t_ms"])}
                break
        _ = started
    await one.close()
    await planner.close()
    return results


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--model", default="bh8-262", choices=("bh8-262", "bh8-280"))
    ap.add_argument("--sample", default="nut")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="gdm", dir="/tmp") as d:
        sock = Path(d) / "g.sock"
        cfg = Path(d) / "c.toml"
        cfg.write_text((ROOT / "config" / "demo.toml").read_text()
                       .replace('model = "bh8-262"', f'model = "{args.model}"')
                       .replace('sample = "nut"', f'sample = "{args.sample}"')
                       .replace('log_level = "info"', 'log_level = "warning"'))
        proc = subprocess.Popen([sys.executable, "-m", "graspd", "run", "--config", str(cfg),
                                 "--socket", str(sock)], stderr=subprocess.DEVNULL)
        try:
            for _ in range(300):
                if sock.exists():
                    break
                time.sleep(0.05)
            time.sleep(1.5)  # hand initialisation
            results = asyncio.run(measure(sock, args.calls))
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(20)
    print(f"machine: {os.cpu_count()} cores, python {sys.version.split()[0]}")
    for k, v in results.items():
        print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
