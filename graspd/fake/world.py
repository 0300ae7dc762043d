"""The fake hand's world: objects on the table, the palm pose, finger contacts, lifting.

Everything is in the table frame (mm, x right, y down, angles from +x toward +y; DESIGN
section 2). The hand geometry is DESIGN section 4: palm centre C, axis u = (cos t, sin t),
side v = (-sin t, cos t); F1's pivot is C + (w/2)v and it closes along k1 = u rotated by
+spread, F2's pivot is C - (w/2)v with k2 = u rotated by -spread, the thumb F3 pivots at C with
k3 = -u. A finger's contact lies at *extension* d along k from its pivot and pushes toward the
pivot (-k).

Contact model. The fingertip is a disc of radius r whose pivot-side edge is the contact
point, i.e. the disc centre is at pivot + (d + r)k. Closing sweeps d downwards; the world
answers the largest d (<= the start) at which the disc first touches material -- the inside of
an object's outer polygon and outside its holes -- of an object within reach. The hand only
reaches objects when it is lowered: an object is *reachable* when ``palm.z_mm - obj.z_mm <=
geometry.reach_mm`` (the palm height above the object's base is at most the finger reach).

Holding rule (``lift``): an object is *held* when at least two fingers press on it with a
strain of at least ``hold_strain_frac`` of full scale and two of those fingers push in
directions at least ``opposing_min_deg`` apart (120 deg by default: the thumb against F1/F2 at
any spread, F1 against F2 at spreads >= 60 deg). Held objects move rigidly with the palm (x, y,
rotation and height); an object that is above the table and no longer held drops back to
z = 0 where it is. Who presses with what strain comes from the hand simulation through
:meth:`World.bind_grip` (the world never calls into the sim while holding its own lock).

Thread-safe: one lock; every change bumps :attr:`World.version` so the sim can cache contacts.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_EPS = 1e-9


@dataclass(frozen=True)
class PalmPose:
    """Where the arm holds the palm: centre (mm), wrist angle (deg) and height above the table."""

    x_mm: float = 0.0
    y_mm: float = 0.0
    theta_deg: float = 0.0
    z_mm: float = 0.0


@dataclass(frozen=True)
class HandGeometry:
    """The planar hand as the world needs it (DESIGN section 4)."""

    wrist_width_mm: float = 50.0  # F1/F2 spread pivots at +-w/2 along v
    fingertip_radius_mm: float = 8.0  # the fingertip disc
    reach_mm: float = 80.0  # fingers touch objects whose base is at most this far below the palm


@dataclass(frozen=True, eq=False)
class WorldObject:
    """One rigid object: outer polygon and holes in the table frame (mm), base height z."""

    name: str
    outer: Array  # (N, 2), positive shoelace area (material on the left)
    holes: tuple[Array, ...] = ()
    z_mm: float = 0.0

    def rings(self) -> tuple[Array, ...]:
        return (self.outer, *self.holes)

    @cached_property
    def edge_ends(self) -> NDArray[np.intp]:
        """Index into ``edges[0]`` of each edge's end point (the next vertex of its ring)."""
        return _ring_successors(tuple(len(r) for r in self.rings()))

    @cached_property
    def edges(self) -> tuple[Array, Array]:
        """Start and end points of every boundary edge (outer ring and holes), (M, 2) each."""
        a = np.concatenate(self.rings())
        return a, a[self.edge_ends]

    def contains(self, point: Array) -> bool:
        """Is ``point`` in the material? (Even-odd over all rings: inside the outer ring and
        outside every hole, for holes that lie inside the outer ring.)"""
        a, b = self.edges
        x, y = float(point[0]), float(point[1])
        crosses = (a[:, 1] > y) != (b[:, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        return bool(np.count_nonzero(crosses & (x < x_at)) % 2)

    def moved(self, rotate_deg: float, pivot: Array, shift: Array, dz_mm: float) -> WorldObject:
        """This object rotated about ``pivot``, then shifted, raised by dz (floor at z = 0)."""
        a = math.radians(rotate_deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

        def tf(poly: Array) -> Array:
            out: Array = (poly - pivot) @ rot.T + pivot + shift
            return out

        return replace(self, outer=tf(self.outer), holes=tuple(tf(h) for h in self.holes),
                       z_mm=max(0.0, self.z_mm + dz_mm))


@lru_cache(maxsize=64)
def _ring_successors(sizes: tuple[int, ...]) -> NDArray[np.intp]:
    """For rings of ``sizes`` vertices stored one after the other: each vertex's successor."""
    out, offset = [], 0
    for n in sizes:
        out.append(offset + np.roll(np.arange(n, dtype=np.intp), -1))
        offset += n
    return np.concatenate(out)


@dataclass(frozen=True)
class Contact:
    """Where a closing finger first meets material."""

    extension_mm: float
    object_index: int


@dataclass(frozen=True)
class FingerPress:
    """A finger pressing on an object, as reported by the hand simulation."""

    finger: int  # 1..3
    object_index: int
    strain_frac: float  # strain above rest, as a fraction of the gauge's full scale


@dataclass(frozen=True)
class GripState:
    """What the hand is doing to the world: its spread angle and its pressing fingers."""

    spread_deg: float = 0.0
    presses: tuple[FingerPress, ...] = field(default_factory=tuple)


def sweep_contact(obj: WorldObject, origin: Array, k: Array, radius_mm: float,
                  s_from: float, s_to: float) -> float | None:
    """Largest s in [s_to, s_from] where a disc centred at ``origin + s*k`` touches ``obj``.

    ``k`` is a unit vector; the disc moves from s_from toward s_to (s decreasing). Exact for
    polygons: the first touch is with an edge's interior (a line offset by the radius) or with
    a vertex (a circle of the radius). Returns None when the disc never touches.

    Worked in the line's frame (u along k from ``origin``, v across it): an edge can only be
    touched over [s_to, s_from] if it comes within the radius of the line there, and only the
    edges crossing the line decide whether the start is inside; one vector pass picks those
    and the exact tests run on them alone.
    """
    r = radius_mm
    a, _ = obj.edges
    ends = obj.edge_ends
    kx, ky = float(k[0]), float(k[1])
    ox, oy = float(origin[0]), float(origin[1])
    dx, dy = a[:, 0] - ox, a[:, 1] - oy
    u, v = dx * kx + dy * ky, dy * kx - dx * ky
    ub, vb = u[ends], v[ends]
    lim = r + 1e-6
    near = ((np.minimum(v, vb) <= lim) & (np.maximum(v, vb) >= -lim)
            & (np.maximum(u, ub) >= s_to - lim) & (np.minimum(u, ub) <= s_from + lim))
    idx = np.flatnonzero(near | ((v > 0.0) != (vb > 0.0)))
    if idx.size == 0:
        return None
    rr = r * r
    inside = False
    best: float | None = None
    for u0, v0, u1, v1 in zip(u[idx].tolist(), v[idx].tolist(), ub[idx].tolist(),
                              vb[idx].tolist(), strict=True):
        du, dv = u1 - u0, v1 - v0
        # The start: within the radius of this edge (point-to-segment distance)?
        den = du * du + dv * dv
        t = min(1.0, max(0.0, ((s_from - u0) * du - v0 * dv) / den)) if den > 0 else 0.0
        if math.hypot(s_from - (u0 + t * du), v0 + t * dv) <= r:
            return s_from
        if (v0 > 0.0) != (v1 > 0.0) and s_from < u0 - v0 * du / dv:
            inside = not inside  # even-odd count of a ray from the start along +u
        # The vertex at this edge's start: |(u0, v0) - (s, 0)| = r, larger root.
        if v0 * v0 <= rr:
            root = u0 + math.sqrt(rr - v0 * v0)
            if s_to - _EPS <= root <= s_from + _EPS:
                best = root if best is None else max(best, root)
        # The interior: the line meets the edge offset by +-r along its normal.
        if abs(dv) > _EPS:
            length = max(math.sqrt(den), _EPS)
            for sign in (1.0, -1.0):
                ou, ov = -sign * r * dv / length, sign * r * du / length
                t = -(v0 + ov) / dv
                s = u0 + ou + t * du
                if -_EPS <= t <= 1 + _EPS and s_to - _EPS <= s <= s_from + _EPS:
                    best = s if best is None else max(best, s)
    return s_from if inside else best


class World:
    """Objects on the table and the palm above them (see the module doc for the rules).

    The objects of this world are fixed to the table (only lifting moves them);
    :class:`~graspd.fake.physical_world.PhysicalWorld` makes them rigid bodies."""

    physical = False  # True: the hand simulation drives advance() and reads tip()

    def __init__(self, objects: Iterable[WorldObject] = (), palm: PalmPose | None = None,
                 geometry: HandGeometry | None = None, *, hold_strain_frac: float = 0.1,
                 opposing_min_deg: float = 120.0) -> None:
        self._lock = threading.Lock()
        self._objects: list[WorldObject] = list(objects)
        self._palm = palm or PalmPose()
        self.geometry = geometry or HandGeometry()
        self.hold_strain_frac = hold_strain_frac
        self.opposing_min_deg = opposing_min_deg
        self._version = 0
        self._grip: Callable[[], GripState] = GripState

    # ---- state -------------------------------------------------------------------------

    @property
    def version(self) -> int:
        """Bumped on every change of objects or palm (contact caches key on it)."""
        return self._version

    @property
    def palm(self) -> PalmPose:
        return self._palm

    @property
    def objects(self) -> tuple[WorldObject, ...]:
        """The objects now (drops anything lifted but no longer held first)."""
        self._settle(self._grip())
        with self._lock:
            return tuple(self._objects)

    @property
    def approached(self) -> bool:
        """True when some object is within the fingers' reach of the palm."""
        with self._lock:
            return any(self._reachable(o) for o in self._objects)

    def add_object(self, obj: WorldObject) -> int:
        """Place an object; returns its index."""
        with self._lock:
            self._placed(obj)
            self._objects.append(obj)
            self._version += 1
            return len(self._objects) - 1

    def clear_objects(self) -> None:
        with self._lock:
            self._objects.clear()
            self._cleared()
            self._version += 1

    def _placed(self, obj: WorldObject) -> None:
        """Hook (lock held): ``obj`` is being added."""

    def _cleared(self) -> None:
        """Hook (lock held): every object was removed."""

    def bind_grip(self, source: Callable[[], GripState]) -> None:
        """Tell the world how to ask the hand which fingers press with what strain."""
        self._grip = source

    # ---- the arm's side ----------------------------------------------------------------

    def set_palm(self, x_mm: float, y_mm: float, theta_deg: float,
                 z_mm: float | None = None) -> None:
        """Move the palm; held objects move with it. ``z_mm=None`` keeps the height."""
        grip = self._grip()
        with self._lock:
            old = self._palm
            new = PalmPose(x_mm, y_mm, theta_deg, old.z_mm if z_mm is None else z_mm)
            held = self._held_indices(grip)
            pivot = np.array([old.x_mm, old.y_mm])
            shift = np.array([new.x_mm - old.x_mm, new.y_mm - old.y_mm])
            for i in held:
                self._objects[i] = self._objects[i].moved(
                    new.theta_deg - old.theta_deg, pivot, shift, new.z_mm - old.z_mm)
            self._palm = new
            self._drop_unheld(held)
            self._version += 1

    def lift(self, dz_mm: float) -> tuple[int, ...]:
        """Raise the palm by ``dz_mm`` (negative lowers); returns the indices of held objects."""
        grip = self._grip()
        with self._lock:
            held = self._held_indices(grip)
            origin = np.zeros(2)
            for i in held:
                self._objects[i] = self._objects[i].moved(0.0, origin, origin, dz_mm)
            self._palm = replace(self._palm, z_mm=self._palm.z_mm + dz_mm)
            self._drop_unheld(held)
            self._version += 1
            return held

    def held_objects(self) -> tuple[int, ...]:
        """Indices of objects the hand holds now (the rule in the module doc)."""
        grip = self._grip()
        with self._lock:
            return self._held_indices(grip)

    # ---- the hand's side ---------------------------------------------------------------

    def finger_line(self, finger: int, spread_deg: float) -> tuple[Array, Array]:
        """Pivot (mm) and unit closing direction k of ``finger`` (1..3) at ``spread_deg``."""
        with self._lock:
            return self._finger_line(finger, spread_deg)

    def first_contact(self, finger: int, spread_deg: float, from_extension_mm: float,
                      to_extension_mm: float) -> Contact | None:
        """Where ``finger`` closing from ``from_extension_mm`` toward ``to_extension_mm`` first
        touches a reachable object, or None if it moves freely all the way."""
        with self._lock:
            if finger in (1, 2, 3) and not any(self._reachable(o) for o in self._objects):
                return None  # the palm is above everything (the preshape, the moves)
            pivot, k = self._finger_line(finger, spread_deg)
            r = self.geometry.fingertip_radius_mm
            origin = pivot + r * k
            best: Contact | None = None
            for i, obj in enumerate(self._objects):
                if not self._reachable(obj):
                    continue
                s = sweep_contact(obj, origin, k, r, from_extension_mm, to_extension_mm)
                if s is not None and (best is None or s > best.extension_mm):
                    best = Contact(s, i)
            return best

    # ---- internals (lock held) -----------------------------------------------------------

    def _finger_line(self, finger: int, spread_deg: float) -> tuple[Array, Array]:
        p = self._palm
        t = math.radians(p.theta_deg)
        u = np.array([math.cos(t), math.sin(t)])
        v = np.array([-math.sin(t), math.cos(t)])
        c = np.array([p.x_mm, p.y_mm])
        half = self.geometry.wrist_width_mm / 2.0
        if finger == 3:
            return c, -u
        sign = 1.0 if finger == 1 else -1.0
        if finger not in (1, 2):
            raise ValueError(f"finger must be 1, 2 or 3, not {finger}")
        phi = math.radians(spread_deg) * sign
        k = np.array([math.cos(t + phi), math.sin(t + phi)])
        return c + sign * half * v, k

    def _reachable(self, obj: WorldObject) -> bool:
        return self._palm.z_mm - obj.z_mm <= self.geometry.reach_mm

    def _held_indices(self, grip: GripState) -> tuple[int, ...]:
        by_object: dict[int, list[int]] = {}
        for press in grip.presses:
            if press.strain_frac >= self.hold_strain_frac and 0 <= press.object_index < len(
                    self._objects):
                by_object.setdefault(press.object_index, []).append(press.finger)
        held = []
        cos_min = math.cos(math.radians(self.opposing_min_deg))
        for index, fingers in sorted(by_object.items()):
            pushes = [-self._finger_line(f, grip.spread_deg)[1] for f in fingers]
            if any(float(pushes[i] @ pushes[j]) <= cos_min + _EPS
                   for i in range(len(pushes)) for j in range(i + 1, len(pushes))):
                held.append(index)
        return tuple(held)

    def _drop_unheld(self, held: Sequence[int]) -> None:
        for i, obj in enumerate(self._objects):
            if i not in held and obj.z_mm > 0.0:
                self._objects[i] = replace(obj, z_mm=0.0)

    def _settle(self, grip: GripState) -> None:
        with self._lock:
            if any(o.z_mm > 0.0 for o in self._objects):
                held = self._held_indices(grip)
                if any(o.z_mm > 0.0 and i not in held for i, o in enumerate(self._objects)):
                    self._drop_unheld(held)
                    self._version += 1


# ---- sample objects ----------------------------------------------------------------------

def _rect(cx: float, cy: float, w: float, h: float, angle_deg: float) -> Array:
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), math.sin(a)])
    v = np.array([-math.sin(a), math.cos(a)])
    c = np.array([cx, cy])
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    pts: Array = np.array([c + sx * w / 2 * u + sy * h / 2 * v for sx, sy in corners])
    return pts


def _ngon(cx: float, cy: float, radius: float, n: int, angle_deg: float) -> Array:
    a = math.radians(angle_deg) + np.arange(n) * 2 * math.pi / n
    pts: Array = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], axis=1)
    return pts


def sample_object(name: str, x_mm: float = 0.0, y_mm: float = 0.0,
                  angle_deg: float = 0.0) -> WorldObject:
    """A bundled test object centred at (x, y), rotated by ``angle_deg``.

    ``box`` 200 x 80 mm (long side along the angle: at spread 0 all three fingers meet its
    ends at extension 100 mm), ``bar`` 140 x 40 mm, ``disc`` 120 mm across, ``nut`` a hexagon
    120 mm across the corners with a 50 mm hole.
    """
    if name == "box":
        return WorldObject("box", _rect(x_mm, y_mm, 200.0, 80.0, angle_deg))
    if name == "bar":
        return WorldObject("bar", _rect(x_mm, y_mm, 140.0, 40.0, angle_deg))
    if name == "disc":
        return WorldObject("disc", _ngon(x_mm, y_mm, 60.0, 72, angle_deg))
    if name == "nut":
        return WorldObject("nut", _ngon(x_mm, y_mm, 60.0, 6, angle_deg),
                           (_ngon(x_mm, y_mm, 25.0, 36, angle_deg)[::-1],))
    raise ValueError(f"unknown sample object {name!r} (choose from {', '.join(SAMPLES)})")


SAMPLES = ("box", "bar", "disc", "nut")
