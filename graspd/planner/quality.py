"""Quality of a hand configuration (paper section 5.3, DESIGN section 4): FL, FE, CD and Q.

Lower is better for every term. Each is divided by its normaliser so that "acceptable" is
below 1 and the three can be summed:

* FL = sum of Phi_i^2, Phi_i the angle (radians) between finger i's push direction and the
  desired one; N_FL = 3 (beta/2)^2.
* FE = (d1-d2)^2 + (d1-d3)^2 + (d2-d3)^2 over the finger extensions; N_FE = eta^2.
* CD = distance from the configuration focus to the object's centroid; N_CD = the mean of the
  object's principal semi-axes.

Everything is vectorised over leading batch axes so the wrist-orientation search can score a
whole grid of candidate orientations in one call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspd.plan import Pair, PairKind, SceneObject, Triplet

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Norms:
    """The three normalisers of Q for one object and one hand."""

    fl_rad2: float
    fe_mm2: float
    cd_mm: float

    @classmethod
    def of(cls, beta_deg: float, eta_mm: float, obj: SceneObject) -> Norms:
        beta = math.radians(beta_deg)
        return cls(fl_rad2=3.0 * (beta / 2.0) ** 2, fe_mm2=eta_mm**2,
                   cd_mm=max(mean_semi_axis_mm(obj), 1e-9))

    def q(self, fl: Array, fe: Array, cd: Array) -> Array:
        return normalised_sum(fl, fe, cd, self.fl_rad2, self.fe_mm2, self.cd_mm)


def mean_semi_axis_mm(obj: SceneObject) -> float:
    """The mean of the object's principal semi-axes (np.mean's bits, without its call)."""
    major, minor = obj.semi_axes_mm
    return float((major + minor) / 2)


def normalised_sum(fl: Array, fe: Array, cd: Array, n_fl: float | Array, n_fe: float | Array,
                   n_cd: float | Array) -> Array:
    """Q = FL/N_FL + FE/N_FE + CD/N_CD (normalisers may be per-element arrays)."""
    return np.asarray(fl / n_fl + fe / n_fe + cd / n_cd)


def norm(v: Array, keepdims: bool = False) -> Array:
    """Lengths of real vectors along the last axis: ``np.linalg.norm(v, axis=-1)``'s own
    steps (the same bits) without its Python."""
    sq = v * v
    return np.asarray(np.sqrt(np.add.reduce(sq, axis=-1, keepdims=True) if keepdims
                              else np.add.reduce(sq, axis=-1)))


def unit(v: Array) -> Array:
    """Unit vectors along the last axis (zero vectors stay zero)."""
    n = norm(v, keepdims=True)
    return np.asarray(v / np.where(n > 0, n, 1.0))


def desired_directions(source: Pair | Triplet) -> Array:
    """The push direction each contact of a pair or triplet should ideally get, (n, 2).

    A triplet's contacts push toward its grasp focus; a pair's push along the grasp line,
    each toward the other contact (a squeeze; an expansion pushes away from it).
    """
    c = np.asarray(source.contacts_mm, dtype=float)
    if isinstance(source, Triplet):
        return unit(np.asarray(source.focus_mm, dtype=float)[None, :] - c)
    toward = unit(c[::-1] - c)
    return toward if source.kind == PairKind.SQUEEZE else -toward


def angles_between(a: Array, b: Array) -> Array:
    """Angle in radians, in [0, pi], between direction vectors along the last axis."""
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = np.einsum("...k,...k->...", a, b)
    return np.asarray(np.arctan2(np.abs(cross), dot))


def criteria(push: Array, desired: Array, extensions_mm: Array, focus_mm: Array,
             centroid_mm: Array) -> tuple[Array, Array, Array]:
    """FL, FE and CD of a batch of configurations.

    push, desired: (..., F, 2) unit directions; extensions_mm: (..., F); focus_mm: (..., 2);
    centroid_mm: broadcastable to focus_mm. Returns three arrays of the batch shape.
    """
    phi = angles_between(push, desired)
    fl = np.add.reduce(phi**2, axis=-1)  # np.sum's reduction, without its Python
    d = np.asarray(extensions_mm, dtype=float)
    diff = d[..., :, None] - d[..., None, :]
    fe = 0.5 * np.add.reduce(diff**2, axis=(-2, -1))  # every unordered pair once
    cd = norm(np.asarray(focus_mm, dtype=float) - np.asarray(centroid_mm, dtype=float))
    return np.asarray(fl), np.asarray(fe), np.asarray(cd)
