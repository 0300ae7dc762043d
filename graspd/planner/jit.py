"""What the numba kernels share (imported only where numba is installed): the decorator,
and numpy's nan-propagating minimum and maximum for scalars."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from graspd.planner.kernels import use_versioned_cache

use_versioned_cache()  # before numba is imported: a kernel imported directly caches there too

from numba import njit  # noqa: E402

# Cached on disk; float division by zero gives inf and nan, as numpy's does; no GIL held.
# (Typed as returning Any: numba's Dispatcher types its calls by no kernel's signature.)
jit: Callable[[Callable[..., Any]], Any] = njit(cache=True, error_model="numpy", nogil=True)
# A small helper of a hot loop, inlined into each kernel that calls it (numba's IR inlining):
# a call of a compiled function costs ~13 ns per array it is passed (its reference counting),
# more than the arithmetic of most helpers (the wrist search ran 20-30 % faster inlined).
jit_inline: Callable[[Callable[..., Any]], Any] = njit(cache=True, error_model="numpy",
                                                        nogil=True, inline="always")


@jit
def nan_min(a: float, b: float) -> float:
    """np.minimum: nan when either is nan."""
    return a if (a < b or a != a) else b


@jit
def nan_max(a: float, b: float) -> float:
    """np.maximum: nan when either is nan."""
    return a if (a > b or a != a) else b
