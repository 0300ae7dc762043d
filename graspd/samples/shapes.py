"""The sample objects as polygons in table millimetres, centred near the origin.

Each builder returns one scene: a list of objects, each a list of rings (outer boundary first,
then holes) oriented as graspd.plan wants (material on the left: outer rings positive, holes
negative shoelace area). Sizes are those of real objects a Barrett Hand can take (its fingers
reach about 100 mm from the palm), so most are 60-150 mm across. The polygonal ones are written
out vertex by vertex; the organic ones (scissors, pincers, rabbit, salamander) are traced from
implicit fields (graspd.samples.implicit).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspd.samples import implicit as im
from graspd.vision.moments import area_centroid
from graspd.vision.render import signed_area

Array = NDArray[np.float64]
Scene = list[list[Array]]


# -- geometry helpers (also used by tests) --------------------------------------------------

def oriented(rings: list[ArrayLike]) -> list[Array]:
    """Rings as float arrays, the first (outer) positive and the rest (holes) negative."""
    out = []
    for k, r in enumerate(rings):
        p = np.asarray(r, dtype=float).reshape(-1, 2)
        if (signed_area(p) > 0) != (k == 0):
            p = p[::-1]
        out.append(np.ascontiguousarray(p))
    return out


def transformed(scene: Scene, angle_deg: float = 0.0, offset: tuple[float, float] = (0, 0),
                scale: float = 1.0) -> Scene:
    """The scene scaled and rotated about the origin, then translated."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    R = scale * np.array([[c, -s], [s, c]])
    return [[r @ R.T + np.asarray(offset, dtype=float) for r in obj] for obj in scene]


def centred(scene: Scene) -> Scene:
    """The scene translated so its material's centroid is the origin."""
    _, (cx, cy) = area_centroid([r for obj in scene for r in obj])
    return transformed(scene, offset=(-cx, -cy))


def regular_polygon(n: int, circumradius_mm: float, phase_deg: float = 0.0) -> Array:
    t = np.radians(phase_deg) + 2 * np.pi * np.arange(n) / n
    return oriented([np.stack([np.cos(t), np.sin(t)], axis=1) * circumradius_mm])[0]


def ellipse(a_mm: float, b_mm: float, angle_deg: float = 0.0, n: int = 512) -> Array:
    t = 2 * np.pi * np.arange(n) / n
    p = np.stack([a_mm * np.cos(t), b_mm * np.sin(t)], axis=1)
    return transformed([[oriented([p])[0]]], angle_deg)[0][0]


def disk(r_mm: float, n: int = 360) -> Array:
    return ellipse(r_mm, r_mm, n=n)


def rectangle(w_mm: float, h_mm: float) -> Array:
    x, y = w_mm / 2, h_mm / 2
    return oriented([[(-x, -y), (x, -y), (x, y), (-x, y)]])[0]


def ring(r_out_mm: float, r_in_mm: float, n: int = 360) -> list[Array]:
    return oriented([disk(r_out_mm, n), disk(r_in_mm, n)])


def arc(cx: float, cy: float, r: float, a0_deg: float, a1_deg: float, n: int) -> Array:
    """n+1 points on a circular arc from angle a0 to a1 (degrees, either direction)."""
    t = np.radians(np.linspace(a0_deg, a1_deg, n + 1))
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1)


# -- the paper's objects ----------------------------------------------------------------------

def nut() -> Scene:
    """A hexagonal nut, 70 mm across flats, with its 30 mm round hole (paper fig. 1)."""
    across_flats = 70.0
    outer = regular_polygon(6, across_flats / 2 / math.cos(math.pi / 6), phase_deg=10.0)
    return [oriented([outer, disk(15.0, 240)])]


def allen_key() -> Scene:
    """An L-shaped hex key, 12 mm bar, arms 130 and 50 mm, bent with rounded corners."""
    w, long_arm, short_arm, r_out, r_in = 12.0, 130.0, 50.0, 14.0, 4.0
    path = np.vstack([
        [(r_out, 0.0), (long_arm, 0.0), (long_arm, w)],
        arc(w + r_in, w + r_in, r_in, -90.0, -180.0, 12),  # inner (concave) fillet
        [(w, short_arm), (0.0, short_arm)],
        arc(r_out, r_out, r_out, 180.0, 270.0, 24)[:-1],  # outer bend
    ])
    return transformed(centred([oriented([path])]), angle_deg=-25.0)


def scissors() -> Scene:
    """Closed scissors: pointed blades, pivot boss, two finger rings (two holes)."""
    field = im.subtract(
        im.smooth_union([
            im.ellipse(40.0, 0.0, 46.0, 7.0),  # the closed blades
            im.circle(0.0, 0.0, 9.0),  # pivot boss
            im.capsule(0.0, -2.5, -30.0, -16.0, 4.0),  # shanks
            im.capsule(0.0, 2.5, -30.0, 18.0, 4.0),
            im.ellipse(-42.0, -18.0, 15.0, 10.5, -10.0),  # finger rings
            im.ellipse(-44.0, 20.0, 18.0, 11.5, 10.0),
        ], 3.0),
        [im.ellipse(-42.0, -18.0, 10.0, 6.0, -10.0), im.ellipse(-44.0, 20.0, 13.0, 7.0, 10.0)],
    )
    return transformed(centred(_traced(field, (-65, -35, 90, 35))), angle_deg=15.0)


def pincers() -> Scene:
    """Carpenter's pincers: a round head with a jaw slit, two long handles with knobs."""
    field = im.subtract(
        im.smooth_union([
            im.ellipse(52.0, 0.0, 12.0, 20.0),  # jaws
            im.circle(36.0, 0.0, 9.0),  # pivot
            im.capsule(36.0, -4.0, -70.0, -15.0, 5.5),  # handles
            im.capsule(36.0, 4.0, -70.0, 15.0, 5.5),
            im.circle(-72.0, -15.5, 7.0),  # knobs at the handle ends
            im.circle(-72.0, 15.5, 7.0),
        ], 3.0),
        [im.capsule(58.0, 0.0, 70.0, 0.0, 1.2)],  # where the jaws meet
    )
    return transformed(centred(_traced(field, (-82, -28, 66, 28))), angle_deg=-8.0)


def rabbit() -> Scene:
    """A toy rabbit lying on its side: body, haunch, head, two ears, legs and a tail."""
    field = im.smooth_union([
        im.ellipse(0.0, 0.0, 40.0, 28.0),  # body
        im.circle(-24.0, 6.0, 25.0),  # haunch
        im.ellipse(40.0, -24.0, 19.0, 15.0, -20.0),  # head
        im.ellipse(36.0, -58.0, 6.5, 22.0, 12.0),  # ears
        im.ellipse(52.0, -55.0, 6.0, 20.0, 32.0),
        im.capsule(28.0, 18.0, 34.0, 40.0, 6.5),  # front leg
        im.ellipse(-16.0, 35.0, 22.0, 7.0),  # hind foot
        im.circle(-50.0, -16.0, 9.0),  # tail
    ], 5.0)
    return centred(_traced(field, (-72, -84, 70, 46)))


def salamander() -> Scene:
    """A toy salamander: head, a sinuous tapering body and tail, four splayed legs."""
    spine = [(40.0, 0.0, 9.0), (15.0, 4.0, 10.0), (-15.0, 0.0, 9.0), (-40.0, -6.0, 6.5),
             (-62.0, -4.0, 4.5), (-80.0, 4.0, 3.0), (-94.0, 12.0, 2.0)]
    parts = [im.ellipse(52.0, 0.0, 15.0, 10.5)]
    for (xa, ya, ra), (xb, yb, _) in itertools.pairwise(spine):
        parts.append(im.capsule(xa, ya, xb, yb, ra))
    for hip, knee, foot in [((26, -6), (32, -25), (43, -31)), ((26, 8), (31, 27), (42, 31)),
                            ((-27, -6), (-35, -24), (-25, -32)), ((-27, 5), (-37, 23), (-27, 30))]:
        parts.append(im.capsule(*hip, *knee, 3.6))
        parts.append(im.capsule(*knee, *foot, 3.0))
    field = im.scaled(im.smooth_union(parts, 4.0), 0.85)
    return transformed(centred(_traced(field, (-90, -35, 62, 35))), angle_deg=-12.0)


def ponce_polygon() -> Scene:
    """A non-convex 24-edge polygon in the style of Ponce and Faverjon's test object."""
    v = [(-66, -4), (-46, -30), (-34, -20), (-20, -30), (-12, -52), (12, -54), (18, -32),
         (40, -42), (62, -24), (48, -8), (70, 6), (60, 30), (36, 24), (30, 48), (6, 54),
         (0, 32), (-18, 52), (-40, 44), (-30, 22), (-52, 30), (-70, 14), (-52, 6), (-44, -6),
         (-56, -2)]
    return centred([oriented([v])])


# -- simple geometry with known grasps (the planner's tests) -----------------------------------

def hexagon() -> Scene:
    return [[regular_polygon(6, 45.0)]]


def triangle() -> Scene:
    side = 110.0
    return [[regular_polygon(3, side / math.sqrt(3), phase_deg=-90.0)]]


def rect() -> Scene:
    return [[rectangle(110.0, 60.0)]]


def round_disk() -> Scene:
    return [[disk(40.0)]]


def washer() -> Scene:
    return [ring(45.0, 20.0)]


def _traced(field: im.Field, bbox: tuple[float, float, float, float]) -> Scene:
    return [oriented(list(obj)) for obj in im.trace(field, bbox)]
