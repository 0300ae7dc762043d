"""Whether the planner runs its compiled kernels (numba, the ``fast`` extra) or numpy.

The kernels compute the same results as the numpy code (to the last bits of ``atan2``), only
faster: the hull test, the refined contacts' search, reachability and the Barrett Hand's wrist
search (``MODULES``). ``planner.kernels``:

* ``"numpy"``: never;
* ``"numba"``: always (loaded at first use; an error when numba is not installed);
* ``"auto"``: in processes that loaded them at start with ``load`` (the daemon's planner
  worker, ``graspd bench``), numpy elsewhere: a one-shot ``graspd plan`` would spend more on
  loading them (~0.5 s from numba's disk cache) than they save (a few ms).

The first load on a machine compiles them (~15 s on the 2-core bench machine) into numba's
cache: ``__pycache__`` beside the module when writable, else ``NUMBA_CACHE_DIR`` (the systemd
unit points it at the service's cache directory).
"""

from __future__ import annotations

import importlib.util
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

from graspd.errors import ConfigError

# The kernel modules, each with a ``warm_up()`` that compiles (or loads) all of its kernels.
MODULES = ("graspd.planner.hull_kernel", "graspd.planner.refine_kernel",
           "graspd.planner.reachability_kernel", "graspd.planner.hands.tripod_kernel")
_lock = threading.Lock()
_on: ContextVar[bool] = ContextVar("graspd_kernels_on", default=False)


@dataclass(frozen=True)
class KernelStatus:
    """What ``load`` found: whether the kernels are in use, how long loading took, and why
    not when they are not."""

    loaded: bool
    seconds: float = 0.0
    why_not: str = ""

    def describe(self) -> str:
        if self.loaded:
            return f"numba kernels loaded in {self.seconds:.2f} s"
        return f"numpy ({self.why_not})"


_status: KernelStatus | None = None


def available() -> bool:
    """Whether numba is installed."""
    return importlib.util.find_spec("numba") is not None


def load() -> KernelStatus:
    """Load (compiling on first use) the kernels in this process, once; without numba the
    status says so and the planner stays on numpy."""
    global _status
    with _lock:
        if _status is None:
            if not available():
                _status = KernelStatus(False, why_not="numba is not installed: pip install "
                                       "'graspd[fast]'")
            else:
                t0 = time.perf_counter()
                compile_all()
                _status = KernelStatus(True, time.perf_counter() - t0)
        return _status


def compile_all() -> None:
    """Compile every kernel into numba's disk cache (or load it from there), without using
    them in this process (``load`` does both). Needs numba."""
    for name in MODULES:
        importlib.import_module(name).warm_up()


def status() -> KernelStatus:
    """The status of this process's kernels (not loaded unless ``load`` ran)."""
    return _status or KernelStatus(False, why_not="not loaded in this process")


def use(choice: str) -> bool:
    """Whether a planner configured with ``planner.kernels = choice`` runs the kernels."""
    if choice == "numpy":
        return False
    if choice == "numba":
        got = load()
        if not got.loaded:
            raise ConfigError(f"config: planner.kernels = \"numba\", but {got.why_not}")
        return True
    return status().loaded


def on() -> bool:
    """Whether the code running now uses the kernels (inside ``scope``)."""
    return _on.get()


@contextmanager
def scope(choice: str) -> Iterator[None]:
    """Run the block with the kernels on or off as ``planner.kernels = choice`` says."""
    token = _on.set(use(choice))
    try:
        yield
    finally:
        _on.reset(token)
