"""Whether the planner runs its compiled kernels (numba, the ``fast`` extra) or numpy.

The kernels (``MODULES``; docs/kernels.md lists what each replaces) compute the same results
as the numpy code (to the last bits of ``atan2``), only faster. ``planner.kernels``:

* ``"numpy"``: never;
* ``"numba"``: always (loaded at first use; an error when numba is not installed);
* ``"auto"``: in processes that loaded them at start with ``load`` (``graspd bench``) or
  ``load_in_background`` (the daemon's planner worker, which plans on numpy until they are
  in), numpy elsewhere: a one-shot ``graspd plan`` would spend more on loading them (~0.5 s
  from numba's disk cache) than they save (a few ms).

The first load on a machine compiles them all (~50 s on the 2-core bench machine) into
numba's disk cache, later loads read them from there (~0.4-0.6 s). numba keys a cached kernel
by its own source file only, and ours call each other across files (the hull test, the shared
helpers), so the cache lives in a directory named by a digest of every kernel source: an edit
anywhere compiles all afresh. Its base is ``NUMBA_CACHE_DIR`` (the systemd unit points it at the
service's cache directory), else ``$XDG_CACHE_HOME/graspd/numba`` (``~/.cache``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

from graspd.errors import ConfigError

# The kernel modules, each with a ``warm_up()`` that compiles (or loads) all of its kernels.
MODULES = ("graspd.planner.hull_kernel", "graspd.planner.refine_kernel",
           "graspd.planner.reachability_kernel", "graspd.planner.regions_kernel",
           "graspd.planner.tolerance_kernel", "graspd.planner.triplets_kernel",
           "graspd.planner.hands.barrett_kernel", "graspd.planner.hands.tripod_kernel",
           "graspd.planner.hands.tripods_kernel", "graspd.planner.hands.rows_kernel")
_lock = threading.Lock()
_loader_lock = threading.Lock()
_on: ContextVar[bool] = ContextVar("graspd_kernels_on", default=False)


@dataclass(frozen=True)
class KernelStatus:
    """What ``load`` found: whether the kernels are in use, how long loading took, and why
    not when they are not."""

    loaded: bool
    seconds: float = 0.0
    why_not: str = ""
    loading: bool = False  # on load_in_background's thread, still

    def describe(self) -> str:
        if self.loaded:
            return f"numba kernels loaded in {self.seconds:.2f} s"
        return f"numpy ({self.why_not})"


_status: KernelStatus | None = None
_loader: threading.Thread | None = None  # load_in_background's thread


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


def load_in_background(wait_s: float) -> KernelStatus:
    """Load the kernels on a thread of their own and wait up to ``wait_s`` for them: a load
    from the cache (~0.5 s) ends within it, a first compile (~50 s) goes on while this
    process plans on numpy ("auto" uses them once they are in). Returns the status then."""
    global _loader
    with _loader_lock:  # not _lock, which the loading thread holds throughout
        if _status is None and _loader is None and available():
            _loader = threading.Thread(target=_load_or_say_why, name="kernels-load",
                                       daemon=True)
            _loader.start()
        loader = _loader
    if loader is not None:
        loader.join(wait_s)
    return load() if loader is None else status()


def _load_or_say_why() -> None:
    """``load``, where a failure becomes the status (the thread has nobody to raise to)."""
    global _status
    try:
        load()
    except Exception as err:  # any failure: numpy, and the status says why
        with _lock:
            _status = KernelStatus(False, why_not=f"loading the numba kernels failed: {err}")


def compile_all() -> None:
    """Compile every kernel into numba's disk cache (or load it from there), without using
    them in this process (``load`` does both). Needs numba."""
    use_versioned_cache()
    for name in MODULES:
        importlib.import_module(name).warm_up()


def use_versioned_cache() -> str:
    """Point numba's cache at the directory of this version of the kernels, before any kernel
    is defined (each reads numba's ``CACHE_DIR`` when it is decorated); returns it. Sets
    ``NUMBA_CACHE_DIR`` (for numba's import and child processes) and, when numba is imported
    already (a test's ``importorskip``, a script), numba's config as well: else its kernels
    would cache next to their sources, each keyed by its own file alone."""
    digest = hashlib.sha256()
    for name in ("graspd.planner.jit", *MODULES):
        spec = importlib.util.find_spec(name)
        assert spec is not None and spec.origin is not None, name
        with open(spec.origin, "rb") as f:
            digest.update(f.read())
    version = digest.hexdigest()[:16]
    current = os.environ.get("NUMBA_CACHE_DIR", "")
    if os.path.basename(current) == version:  # set already (an earlier call, a parent)
        return current
    base = current or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "graspd", "numba")
    path = os.environ["NUMBA_CACHE_DIR"] = os.path.join(base, version)
    if "numba" in sys.modules:  # it read the variable at its import: tell its config
        import numba.core.config

        numba.core.config.CACHE_DIR = path  # type: ignore[attr-defined]
    return path


def status() -> KernelStatus:
    """The status of this process's kernels (not loaded unless ``load`` ran)."""
    loading = _loader is not None and _loader.is_alive()  # first: the loader sets _status
    if _status is not None:  # before it ends, so a loader seen ending has set it
        return _status
    if loading:
        return KernelStatus(False, why_not="the numba kernels are loading in the background",
                            loading=True)
    return KernelStatus(False, why_not="not loaded in this process")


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


def main() -> int:
    """``python -m graspd.planner.kernels``: compile (or load) the kernels now - at install,
    so that the daemon's first start need not - and say how long it took."""
    got = load()
    print(got.describe())
    return 0 if got.loaded else 1


if __name__ == "__main__":
    raise SystemExit(main())
