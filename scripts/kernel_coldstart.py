"""Measure the cold-start cost of the planner's numba kernels (``planner.kernels``).

Usage: python scripts/kernel_coldstart.py [N]. Each figure is the median of N fresh Python
processes (default 3): importing the planner (the numpy path's start), importing numba, the
first load on a machine (a fresh NUMBA_CACHE_DIR: every kernel compiled and written to the
cache), and a later load (read from that cache) - what the daemon's planner worker and
``graspd bench`` pay once at start and a one-shot ``graspd plan`` does not (it stays on numpy).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile

PROBE = """
import json, time
t0 = time.perf_counter()
import graspd.planner.pipeline
t1 = time.perf_counter()
out = dict(import_planner_s=t1 - t0)
if LOAD:
    import numba
    t2 = time.perf_counter()
    from graspd.planner import kernels
    status = kernels.load()
    assert status.loaded, status
    out.update(import_numba_s=t2 - t1, load_s=status.seconds)
print(json.dumps(out))
"""


def probe(load: bool, cache_dir: str) -> dict[str, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    proc = subprocess.run([sys.executable, "-c", f"LOAD = {load}\n" + PROBE], env=env,
                          capture_output=True, text=True, check=True)
    result: dict[str, float] = json.loads(proc.stdout)
    return result


def main(argv: list[str]) -> int:
    n = int(argv[1]) if len(argv) > 1 else 3
    rows: dict[str, list[float]] = {}
    for _ in range(n):
        with tempfile.TemporaryDirectory() as cache:
            rows.setdefault("numpy path: import the planner", []).append(
                probe(False, cache)["import_planner_s"])
            first = probe(True, cache)
            rows.setdefault("import numba", []).append(first["import_numba_s"])
            rows.setdefault("first load (compile, write the cache)", []).append(first["load_s"])
            rows.setdefault("later load (from the cache)", []).append(
                probe(True, cache)["load_s"])
    print(f"median of {n} fresh processes, seconds (load {os.getloadavg()[0]:.2f}):")
    for name, values in rows.items():
        print(f"  {name:40s} {statistics.median(values):7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
