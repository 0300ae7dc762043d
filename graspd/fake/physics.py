"""In-plane rigid-body physics of the fake table (pymunk, i.e. Chipmunk2D), seen from above.

The model is written down in ``docs/physics.md``; in short:

* Units: mm, kg, s (so a force is kg mm/s^2 = 1 mN inside the engine; the API speaks newtons).
* Each object is one dynamic body: its boundary (outer ring and holes) as thin segment shapes,
  its mass ``area x height x density`` and its moment of inertia from the same uniform slab
  (exact polygon integrals, holes subtracted), its centre of mass the area centroid.
* Support friction (the usual top-down construction): a pivot joint and a gear joint from the
  object to the static table body, both with zero bias (they only resist velocity), the pivot's
  maximum force ``mu_table m g`` (Coulomb sliding friction), the gear's maximum torque
  ``mu_table m g r_f`` with ``r_f`` the mean distance of the footprint from the centre of mass
  (the friction torque of a uniformly pressed footprint spinning about its centroid).
* Each fingertip is a small dynamic disc on its closing line: a groove joint to a kinematic
  *finger base* body (the pivot, turned to the closing direction, moved with the palm and the
  spread) keeps it on the line, and the finger's elastic link pulls it toward the motor's
  commanded extension with stiffness ``stiffness_n_per_mm`` (and critical damping). The
  strain gauge reads that link force, which in equilibrium is the contact force the engine
  applies; a motor cannot push its link beyond the stall force.
* Finger-object contact has friction ``mu_finger``, object-object ``mu_objects``; a finger
  only touches objects within its vertical reach (the caller says which, per object).
* Lift: :func:`lift_check` decides from the contact forces the engine reports whether the
  friction can carry the weight and the tilting moment of the centre of mass's offset from the
  contacts (point contacts with Coulomb friction, the in-plane tangential load counted against
  the same cone). A lifted object loses its table joints; in-plane it is then held by the
  fingers alone, so a grip that is not in equilibrium inside the friction cones squirts out.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pymunk
from numpy.typing import NDArray

from graspd.planner.geometry import point_segment_distance

Array = NDArray[np.float64]

G_MM_S2 = 9810.0  # gravity
MN_PER_N = 1000.0  # engine force unit (kg mm/s^2) per newton
_SEGMENT_RADIUS_MM = 0.5
_GROOVE_MM = 1000.0  # the groove runs this far out from the pivot
# Collision categories: fingertips touch objects within reach on the table and lifted ones;
# objects touch objects on the same level (the table, or up in the hand).
_REACH_BIT, _OUT_BIT, _LIFTED_BIT, _FINGER_BIT = 1, 2, 4, 8


def _filter(reachable: bool, lifted: bool) -> pymunk.ShapeFilter:
    if lifted:
        return pymunk.ShapeFilter(categories=_LIFTED_BIT, mask=_LIFTED_BIT | _FINGER_BIT)
    return pymunk.ShapeFilter(categories=_REACH_BIT if reachable else _OUT_BIT,
                              mask=_REACH_BIT | _OUT_BIT | _FINGER_BIT)


@dataclass(frozen=True)
class PhysicsParams:
    """Materials and the finger's elasticity (see the module doc)."""

    density_kg_m3: float = 600.0  # objects: a hardwood / dense plastic slab
    height_mm: float = 40.0  # objects: slab height (weight, not geometry)
    mu_finger: float = 0.5  # fingertip (rubber pad) on the object
    mu_table: float = 0.3  # object on the table
    mu_objects: float = 0.4  # object on object
    stiffness_n_per_mm: float = 5.0  # finger link: force per mm of tip lag behind the motor
    full_scale_n: float = 20.0  # link force at the strain gauge's full scale
    # The engine's segments follow each outline within this (mass, centre and the kinematic
    # world's contacts use the exact rings): a traced outline has a vertex every ~0.4 mm, and
    # every segment costs the engine a shape and the fingertips' contact tests.
    outline_tol_mm: float = 0.01
    tip_mass_kg: float = 0.2  # moving mass of a fingertip along its line
    # The engine's one step length: Chipmunk warm-starts each step with the last one's
    # impulses scaled by the ratio of the steps, but clamps (friction, the support joints'
    # max force) act on the unscaled sums, so a change of step jerks a squeezed object (a 4 ms
    # step after a 1 ms one threw the fingertips off a held box). Time short of a step is owed.
    engine_step_s: float = 0.002
    iterations: int = 20  # solver iterations per step
    rest_speed_mm_s: float = 0.05  # slower than this an object counts as at rest
    patch_mm: float = 5.0  # fingertip pad: lever of the moment it resists about a grip line


@dataclass(frozen=True)
class FingerLine:
    """A finger's closing line: pivot (mm) and unit direction k; contact = pivot + d k."""

    pivot: tuple[float, float]
    k: tuple[float, float]


@dataclass(frozen=True)
class Tip:
    """What one fingertip is doing: where it is and what its link pushes with."""

    extension_mm: float  # the contact point's extension along the line (disc edge, pivot side)
    force_n: float  # link force toward the pivot (>= 0: pressing), what the strain gauge reads
    object_index: int  # the object it touches (-1: none)


@dataclass(frozen=True)
class ContactForce:
    """One finger's contact with one object, as the engine resolved it in the last step."""

    finger: int
    object_index: int
    point_mm: tuple[float, float]
    normal: tuple[float, float]  # the object's inward unit normal at the contact
    normal_n: float  # force along the normal (pressing, >= 0)
    tangential_n: float  # magnitude of the in-plane friction force


@dataclass(frozen=True)
class LiftVerdict:
    """Whether the contacts carry the object off the table, and the numbers that decided."""

    holds: bool
    reason: str
    weight_n: float
    vertical_n: tuple[float, ...] = ()  # each contact's share of the weight (statics)
    capacity_n: tuple[float, ...] = ()  # each contact's vertical friction capacity


def polygon_mass_properties(rings: Sequence[Array]) -> tuple[float, Array, float]:
    """Area (mm^2), centroid (mm) and polar second moment about the centroid (mm^4) of a
    region bounded by ``rings`` (outer counter-clockwise in the shoelace sense, holes the other
    way, so their integrals subtract)."""
    area = 0.0
    cx = cy = 0.0
    jo = 0.0
    for ring in rings:
        p = np.asarray(ring, dtype=float)
        q = np.roll(p, -1, axis=0)
        cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        area += 0.5 * float(cross.sum())
        cx += float(((p[:, 0] + q[:, 0]) * cross).sum()) / 6.0
        cy += float(((p[:, 1] + q[:, 1]) * cross).sum()) / 6.0
        jo += float(((p[:, 0] ** 2 + p[:, 0] * q[:, 0] + q[:, 0] ** 2
                      + p[:, 1] ** 2 + p[:, 1] * q[:, 1] + q[:, 1] ** 2) * cross).sum()) / 12.0
    if area <= 0.0:
        raise ValueError("object polygon has no area (outer ring must be counter-clockwise "
                         "in the shoelace sense, holes the other way)")
    c = np.array([cx / area, cy / area])
    return area, c, jo - area * float(c @ c)


def inside(rings: Sequence[Array], pts: Array) -> NDArray[np.bool_]:
    """Even-odd point-in-region test of many points (N, 2) against all rings."""
    a = np.concatenate([np.asarray(r, dtype=float) for r in rings])
    b = np.concatenate([np.roll(np.asarray(r, dtype=float), -1, axis=0) for r in rings])
    x, y = pts[:, 0:1], pts[:, 1:2]
    crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1])
    out: NDArray[np.bool_] = (np.count_nonzero(crosses & (x < x_at), axis=1) % 2) == 1
    return out


def friction_radius_mm(rings: Sequence[Array], centroid: Array, cell_mm: float = 1.0) -> float:
    """Mean distance of the footprint from ``centroid`` (midpoint rule on a ``cell_mm`` grid)."""
    pts = np.concatenate([np.asarray(r, dtype=float) for r in rings])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    xs = np.arange(lo[0] + cell_mm / 2, hi[0], cell_mm)
    ys = np.arange(lo[1] + cell_mm / 2, hi[1], cell_mm)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    grid = grid[inside(rings, grid)]
    if grid.size == 0:
        return 0.0
    return float(np.linalg.norm(grid - centroid, axis=1).mean())


_FRICTION_RADIUS: dict[bytes, float] = {}


def _shape_key(local: Sequence[Array]) -> bytes:
    """An object's rings (about its centre, to 1e-6 mm) as a dictionary key."""
    return b"|".join(np.round(r, 6).tobytes() for r in local)


def _friction_radius_cached(local: Sequence[Array]) -> float:
    """:func:`friction_radius_mm` about the origin, remembered per shape (trials place the
    same objects again and again; the grid integral is the costly part of adding one)."""
    key = _shape_key(local)
    if key not in _FRICTION_RADIUS:
        _FRICTION_RADIUS[key] = friction_radius_mm(local, np.zeros(2))
    return _FRICTION_RADIUS[key]


def simplified_ring(ring: Array, tol_mm: float) -> Array:
    """The closed ring with the vertices (Douglas-Peucker) that keep every dropped one within
    ``tol_mm`` of the new outline; the kept ones are the ring's own, in order."""
    n = len(ring)
    if n <= 4 or tol_mm <= 0.0:
        return ring
    keep = np.zeros(n, dtype=bool)
    far = int(np.argmax(np.hypot(*(ring - ring[0]).T)))
    keep[0] = keep[far] = True
    spans = [(0, far), (far, n)]  # index n is vertex 0 again
    while spans:
        i, j = spans.pop()
        if j - i < 2:
            continue
        d = point_segment_distance(ring[i + 1:j], ring[i], ring[j % n])
        k = int(np.argmax(d))
        if d[k] > tol_mm:
            keep[i + 1 + k] = True
            spans += [(i, i + 1 + k), (i + 1 + k, j)]
    return ring[keep]


_ENGINE_RINGS: dict[tuple[bytes, float], tuple[Array, ...]] = {}


def _engine_rings(local: Sequence[Array], tol_mm: float) -> tuple[Array, ...]:
    """:func:`simplified_ring` of each ring, remembered per shape (as the friction radius)."""
    key = (_shape_key(local), tol_mm)
    if key not in _ENGINE_RINGS:
        _ENGINE_RINGS[key] = tuple(simplified_ring(r, tol_mm) for r in local)
    return _ENGINE_RINGS[key]


def lift_check(contacts: Sequence[ContactForce], com_mm: Sequence[float], weight_n: float,
               mu: float, patch_mm: float = 5.0) -> LiftVerdict:
    """Can the contacts, with Coulomb friction ``mu``, carry ``weight_n`` at ``com_mm``?

    All contacts lie at one height, so the vertical friction forces f_i obey statics: their sum
    is the weight and their moments about the centre of mass cancel (the tilting moment).
    Contact i can carry |f_i| <= c_i = sqrt((mu N_i)^2 - T_i^2), N_i its normal force and T_i
    the in-plane friction it already uses. Three non-collinear contacts fix the f_i (a tripod).
    Two contacts, or collinear ones, leave the moment about their line W*e (e: the centre of
    mass's distance from the line) to the fingertip pads: a pad of lever ``patch_mm`` carries
    a moment up to patch_mm * (c_i - |f_i|), the friction it has left (soft contact, linear
    interaction); the split of the weight along the line is searched exactly (its admissible
    interval and the break points of the remaining capacity). Holds when some statically
    admissible split fits.
    """
    pressing = [c for c in contacts if c.normal_n > 0.0]
    if not pressing:
        return LiftVerdict(False, "no finger presses on the object", weight_n)
    cap = np.array([math.sqrt(max(0.0, (mu * c.normal_n) ** 2 - c.tangential_n ** 2))
                    for c in pressing])
    capacity = tuple(float(v) for v in cap)
    pts = np.array([c.point_mm for c in pressing], dtype=float)
    com = np.asarray(com_mm, dtype=float)
    a = np.vstack([np.ones(len(pressing)), (pts - com).T])
    off = 0.0
    if len(pressing) > 3:
        raise ValueError("lift_check supports up to three contacts")
    if np.linalg.matrix_rank(a, tol=1e-9 * max(1.0, float(np.abs(a).max()))) < 3:
        # Collinear: statics along the line through the contacts, the moment about it to the
        # pads. The centre of mass is replaced by its foot on that line.
        mean = pts.mean(axis=0)
        d = (np.linalg.svd(pts - mean)[2][0] if len(pts) > 1 else np.array([1.0, 0.0]))
        foot = mean + float((com - mean) @ d) * d
        off = float(np.linalg.norm(com - foot))
        a = np.vstack([np.ones(len(pressing)), (pts - foot) @ d])
    b = np.zeros(a.shape[0])
    b[0] = weight_n
    f0, *_ = np.linalg.lstsq(a, b, rcond=None)
    if np.linalg.norm(a @ f0 - b) > 1e-9 * max(1.0, weight_n):
        return LiftVerdict(False, "one contact under the object's side: it tips out", weight_n,
                           capacity_n=capacity)
    null = _null_space(a)
    z = null[:, 0] if null.shape[1] else np.zeros(len(pressing))
    lo, hi = (-math.inf, math.inf) if null.shape[1] else (0.0, 0.0)
    for fi, zi, ci in zip(f0, z, cap, strict=True):
        if abs(zi) < 1e-12:
            if abs(fi) > ci + 1e-9:
                lo, hi = 1.0, 0.0
            continue
        t1, t2 = (-ci - fi) / zi, (ci - fi) / zi
        lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
    if lo > hi + 1e-12:
        f = f0
        worst = int(np.argmax(np.abs(f) - cap))
        return LiftVerdict(False, f"friction cannot carry the weight: a contact needs "
                           f"{abs(float(f[worst])):.2f} N vertically and can take "
                           f"{capacity[worst]:.2f} N", weight_n,
                           tuple(float(v) for v in f), capacity)
    # The split leaving the pads the most friction: ends of the interval or a zero crossing.
    cands = [lo, hi] + [-fi / zi for fi, zi in zip(f0, z, strict=True) if abs(zi) > 1e-12]
    cands = [t for t in cands if lo - 1e-12 <= t <= hi + 1e-12]
    best_t = max(cands, key=lambda t: float(np.sum(cap - np.abs(f0 + t * z))))
    f = f0 + best_t * z
    share = tuple(float(v) for v in f)
    slack = float(np.sum(cap - np.abs(f)))
    if off > 0.0 and weight_n * off > patch_mm * slack + 1e-12:
        return LiftVerdict(False, f"the centre of mass is {off:.1f} mm off the line of the "
                           f"{len(pressing)} contacts and the pads cannot resist the tilt "
                           f"({weight_n * off:.0f} N mm > {patch_mm * slack:.0f} N mm)",
                           weight_n, share, capacity)
    return LiftVerdict(True, "friction carries the weight and the tilting moment", weight_n,
                       share, capacity)


def _null_space(a: Array) -> Array:
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-9 * max(1.0, float(s.max()))))
    out: Array = vt[rank:].T
    return out


@dataclass
class _Object:
    name: str
    body: pymunk.Body
    local_rings: tuple[Array, ...]  # rings relative to the centre of mass at angle 0
    mass_kg: float
    support: tuple[pymunk.Constraint, ...]
    radius_mm: float  # farthest boundary point from the centre of mass
    reachable: bool = True
    lifted: bool = False

    @cached_property
    def edges(self) -> tuple[Array, Array]:
        """Start and end points of the boundary segments, relative to the centre of mass."""
        return (np.concatenate(self.local_rings),
                np.concatenate([np.roll(r, -1, axis=0) for r in self.local_rings]))


@dataclass
class _Finger:
    base: pymunk.Body  # kinematic: the pivot, turned to the closing direction
    motor: pymunk.Body  # kinematic: where the motor puts the link's end (the commanded tip)
    disc: pymunk.Body  # the fingertip
    line: FingerLine
    target: FingerLine
    command_mm: float  # the motor's commanded contact extension
    integrated_mm: float  # ... as far as the engine has integrated it (the next step's start)
    contact_object: int = -1
    contacts: list[ContactForce] = field(default_factory=list)
    tip: Tip | None = None  # cached until the next step or placement
    # A placement's line, not yet written to the (kinematic) base: the next step does it.
    pending: FingerLine | None = None
    base_moving: bool = False  # the base has a velocity set (it follows a turning line)
    disc_at_rest: bool = True  # the tip's velocity is zero (placed, not stepped since)


class PhysicsWorld:
    """Objects on the table and up to three fingertips (see the module doc)."""

    def __init__(self, params: PhysicsParams | None = None, fingertip_radius_mm: float = 8.0,
                 fingers: Iterable[int] = (1, 2, 3)) -> None:
        self.params = params or PhysicsParams()
        self.radius_mm = fingertip_radius_mm
        self.space = pymunk.Space()
        self.space.iterations = self.params.iterations
        self.space.collision_slop = 0.01  # mm of overlap allowed
        # Pair frictions are products of the shapes' (Chipmunk): fingertip x object = mu_finger,
        # object x object = mu_objects.
        self._object_friction = math.sqrt(self.params.mu_objects)
        self._finger_friction = self.params.mu_finger / max(self._object_friction, 1e-9)
        self._objects: list[_Object] = []
        self._shape_object: dict[pymunk.Shape, int] = {}
        self._fingers: dict[int, _Finger] = {}
        self.time_s = 0.0
        self._owed_s = 0.0  # time not integrated yet: less than one engine step
        self._fingers_down = True
        far = FingerLine((0.0, 0.0), (1.0, 0.0))
        for f in fingers:
            self._fingers[f] = self._make_finger(far)

    # ---- objects -------------------------------------------------------------------------

    def add_object(self, outer: Array, holes: Sequence[Array] = (), name: str = "",
                   density_kg_m3: float | None = None, height_mm: float | None = None) -> int:
        """Place a rigid object (table-frame rings, mm); returns its index."""
        p = self.params
        rings = (np.asarray(outer, dtype=float), *(np.asarray(h, dtype=float) for h in holes))
        area, com, polar = polygon_mass_properties(rings)
        rho = (p.density_kg_m3 if density_kg_m3 is None else density_kg_m3) * 1e-9  # kg/mm^3
        h = p.height_mm if height_mm is None else height_mm
        mass = rho * h * area
        body = pymunk.Body(mass, rho * h * polar)
        body.position = (float(com[0]), float(com[1]))
        local = tuple(r - com for r in rings)
        index = len(self._objects)
        shapes = []
        flt, friction = _filter(True, False), self._object_friction
        for ring in _engine_rings(local, p.outline_tol_mm):
            for a, b in zip(ring.tolist(), np.roll(ring, -1, axis=0).tolist(), strict=True):
                s = pymunk.Segment(body, a, b, _SEGMENT_RADIUS_MM)
                s.friction = friction
                s.filter = flt
                shapes.append(s)
        self._shape_object.update(dict.fromkeys(shapes, index))
        self.space.add(body, *shapes)
        support = self._support(body, mass, _friction_radius_cached(local))
        radius = max(1.0, float(np.linalg.norm(np.concatenate(local), axis=1).max()))
        self._objects.append(_Object(name, body, local, mass, support, radius))
        return index

    def _support(self, body: pymunk.Body, mass: float, r_f: float) -> tuple[pymunk.Constraint,
                                                                              ...]:
        friction = self.params.mu_table * mass * G_MM_S2
        pivot = pymunk.PivotJoint(self.space.static_body, body, (0, 0), (0, 0))
        gear = pymunk.GearJoint(self.space.static_body, body, 0.0, 1.0)
        for c, limit in ((pivot, friction), (gear, friction * r_f)):
            c.max_bias = 0.0
            c.max_force = limit
            c.collide_bodies = False
        self.space.add(pivot, gear)
        return pivot, gear

    def mass_kg(self, index: int) -> float:
        return self._objects[index].mass_kg

    def com_mm(self, index: int) -> tuple[float, float]:
        x, y = self._objects[index].body.position
        return float(x), float(y)

    def angle_deg(self, index: int) -> float:
        return math.degrees(self._objects[index].body.angle)

    def rings(self, index: int) -> tuple[Array, ...]:
        """The object's rings in the table frame now."""
        o = self._objects[index]
        a = o.body.angle
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        c = np.array(self.com_mm(index))
        return tuple(r @ rot.T + c for r in o.local_rings)

    def set_reachable(self, index: int, reachable: bool) -> None:
        """Whether the fingertips are at the object's height (the caller knows the palm z)."""
        o = self._objects[index]
        if o.reachable != reachable:
            o.reachable = reachable
            self._refilter(o)

    def _refilter(self, o: _Object) -> None:
        flt = _filter(o.reachable, o.lifted)
        for shape in o.body.shapes:
            shape.filter = flt

    def lifted(self, index: int) -> bool:
        return self._objects[index].lifted

    def set_lifted(self, index: int, lifted: bool) -> None:
        """Take the object off the table (no support friction) or put it back on it."""
        o = self._objects[index]
        if o.lifted == lifted:
            return
        o.lifted = lifted
        if lifted:
            self.space.remove(*o.support)
        else:
            self.space.add(*o.support)
        self._refilter(o)

    def moving(self) -> bool:
        """Is any object moving faster than ``rest_speed_mm_s`` (or spinning likewise)?"""
        rest = self.params.rest_speed_mm_s
        for o in self._objects:
            b = o.body
            if b.velocity.length > rest or abs(b.angular_velocity) * o.radius_mm > rest:
                return True
        return False

    # ---- fingers -------------------------------------------------------------------------

    def _make_finger(self, line: FingerLine) -> _Finger:
        base = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        base.position = line.pivot
        base.angle = math.atan2(line.k[1], line.k[0])
        disc = pymunk.Body(self.params.tip_mass_kg, math.inf)
        disc.position = _point(line, _GROOVE_MM / 2 + self.radius_mm)
        # The object's boundary segments are _SEGMENT_RADIUS_MM thick: the disc is that much
        # smaller, so contact happens where the geometry says.
        shape = pymunk.Circle(disc, max(0.01, self.radius_mm - _SEGMENT_RADIUS_MM))
        shape.friction = self._finger_friction
        shape.filter = pymunk.ShapeFilter(categories=_FINGER_BIT, mask=_REACH_BIT | _LIFTED_BIT)
        groove = pymunk.GrooveJoint(base, disc, (0.0, 0.0), (_GROOVE_MM, 0.0), (0.0, 0.0))
        groove.collide_bodies = False
        motor = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        motor.position = disc.position
        # The finger's link: a spring (rest length 0) from the motor's point to the tip, along
        # the groove; critically damped relative to the motor (which moves: no false force).
        p = self.params
        k = p.stiffness_n_per_mm * MN_PER_N
        link = pymunk.DampedSpring(motor, disc, (0.0, 0.0), (0.0, 0.0), 0.0, k,
                                   2.0 * math.sqrt(k * p.tip_mass_kg))
        link.collide_bodies = False
        self.space.add(base, motor, disc, shape, groove, link)
        return _Finger(base, motor, disc, line, line, _GROOVE_MM / 2, _GROOVE_MM / 2)

    def fingers(self) -> tuple[int, ...]:
        return tuple(self._fingers)

    def set_finger_line(self, finger: int, line: FingerLine) -> None:
        """Where the finger's closing line will be at the end of the next step (palm, spread)."""
        self._fingers[finger].target = line

    def place_finger(self, finger: int, line: FingerLine, extension_mm: float) -> None:
        """Put a free fingertip on ``line`` at ``extension_mm`` at once (no contact checks):
        for fingers that are out of reach or far from everything.

        The tip goes into the engine's spatial index now (the index's shape depends on every
        placement); the kinematic base and motor, which nothing reads until the next step, are
        set then (:meth:`_flush`): trials place free fingers at every arm tick."""
        f = self._fingers[finger]
        f.line = f.target = line
        f.pending = line
        f.command_mm = f.integrated_mm = extension_mm
        f.contact_object = -1
        f.contacts = []
        f.tip = None
        f.disc.position = _point(line, extension_mm + self.radius_mm)
        if not f.disc_at_rest:
            f.disc.velocity = (0.0, 0.0)
            f.disc_at_rest = True
        self.space.reindex_shapes_for_body(f.disc)

    def _flush(self, f: _Finger) -> None:
        """Finish a placement before a step: the base on the pivot, at rest."""
        if f.pending is None:
            return
        line, f.pending = f.pending, None
        f.base.position = line.pivot
        f.base.angle = math.atan2(line.k[1], line.k[0])
        if f.base_moving:
            f.base.velocity = (0.0, 0.0)
            f.base.angular_velocity = 0.0
            f.base_moving = False
        # (The motor's position and velocity: the step sets them.)

    def command(self, finger: int, extension_mm: float, dt_s: float = 0.0) -> None:
        """The motor drives the finger's link from where the engine has it to
        ``extension_mm`` over the next step (at an even speed)."""
        self._fingers[finger].command_mm = extension_mm

    def tip(self, finger: int) -> Tip:
        """The fingertip after the last step (or placement)."""
        f = self._fingers[finger]
        if f.tip is None and f.pending is not None:
            # Just placed: at rest on the commanded extension, the link unloaded (computing it
            # back from the engine's coordinates leaves a float residue the gauge would read).
            f.tip = Tip(f.command_mm, 0.0, -1)
        elif f.tip is None:
            ext = self._extension(f)
            force_n = self.params.stiffness_n_per_mm * (ext - f.command_mm)
            f.tip = Tip(ext, max(0.0, force_n), f.contact_object)
        return f.tip

    def tip_speed_mm_s(self, finger: int) -> float:
        """How fast the fingertip moves relative to its base."""
        f = self._fingers[finger]
        if f.pending is not None:
            return 0.0  # placed at rest
        return float((f.disc.velocity - f.base.velocity).length)

    def finger_contacts(self, finger: int) -> tuple[ContactForce, ...]:
        return tuple(self._fingers[finger].contacts)

    def contacts_on(self, index: int) -> tuple[ContactForce, ...]:
        """Every finger's contact with object ``index`` in the last step."""
        return tuple(c for f in self._fingers.values() for c in f.contacts
                     if c.object_index == index)

    def lift_verdict(self, index: int) -> LiftVerdict:
        """:func:`lift_check` of object ``index`` with the contact forces of the last step."""
        o = self._objects[index]
        return lift_check(self.contacts_on(index), self.com_mm(index),
                          o.mass_kg * G_MM_S2 / MN_PER_N, self.params.mu_finger,
                          self.params.patch_mm)

    def any_finger_near_object(self, margin_mm: float = 0.5) -> bool:
        """Is a fingertip within ``margin_mm`` of touching an object's boundary where it is?"""
        tips = [f.disc.position for f in self._fingers.values()]
        for o, (x, y, r2) in zip(self._objects, self._touch_circles(), strict=True):
            near = [(tx - x, ty - y) for tx, ty in tips if (tx - x) ** 2 + (ty - y) ** 2 <= r2]
            if not near:
                continue
            c, s = math.cos(o.body.angle), math.sin(o.body.angle)
            local = np.array([(c * dx + s * dy, c * dy - s * dx) for dx, dy in near])
            a, b = o.edges
            gap = point_segment_distance(local[:, None, :], a[None], b[None])
            if float(gap.min()) <= self.radius_mm + margin_mm:
                return True
        return False

    def _touch_circles(self) -> list[tuple[float, float, float]]:
        """Per object: centre and the squared distance within which a fingertip centre can
        touch it (farthest boundary point + the contact distance ``radius_mm``, and a 1 mm
        margin)."""
        out = []
        for o in self._objects:
            x, y = o.body.position
            out.append((x, y, (o.radius_mm + self.radius_mm + 1.0) ** 2))
        return out

    # ---- time ----------------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance by ``dt_s`` in whole steps of ``params.engine_step_s``, owing the rest to
        the next call. The motors move their link ends at an even speed from the last
        integrated command to the newest; the finger bases follow the palm and the spread
        from the last integrated lines to the newest ones."""
        h = self.params.engine_step_s
        self._owed_s += dt_s
        n = int(self._owed_s / h + 1e-9)
        if n == 0:
            return
        span = n * h
        self._owed_s = max(0.0, self._owed_s - span)
        r = self.radius_mm
        turning = []
        for f in self._fingers.values():
            self._flush(f)
            a = _point(f.line, f.integrated_mm + r)
            b = _point(f.target, f.command_mm + r)
            f.motor.position = a
            f.motor.velocity = ((b[0] - a[0]) / span, (b[1] - a[1]) / span)
            f.integrated_mm = f.command_mm
            if f.target is not f.line and f.target != f.line:
                turning.append(f)
            elif f.base_moving:
                f.base.velocity = (0.0, 0.0)
                f.base.angular_velocity = 0.0
                f.base_moving = False
        for i in range(1, n + 1):
            for f in turning:
                self._move_base(f, _lerp_line(f.line, f.target, i / n), h)
            self.space.step(h)
            self.time_s += h
        # (The motors' velocities stay set: only a step reads them, and each sets them first.)
        for f in self._fingers.values():
            f.line = f.target
            f.tip = None
            f.disc_at_rest = False
        self._collect(h)

    def _move_base(self, f: _Finger, line: FingerLine, h: float) -> None:
        b = f.base
        x, y = b.position
        b.velocity = ((line.pivot[0] - x) / h, (line.pivot[1] - y) / h)
        turn = (math.atan2(line.k[1], line.k[0]) - b.angle + math.pi) % (2 * math.pi) - math.pi
        b.angular_velocity = turn / h
        f.base_moving = True

    def _extension(self, f: _Finger) -> float:
        x, y = f.disc.position
        if f.pending is not None:  # the base as the placement puts it
            (bx, by), angle = f.pending.pivot, math.atan2(f.pending.k[1], f.pending.k[0])
        else:
            (bx, by), angle = f.base.position, f.base.angle
        return (x - bx) * math.cos(angle) + (y - by) * math.sin(angle) - self.radius_mm

    def _collect(self, h: float) -> None:
        """Read each fingertip's contacts (points, normals, forces) from the last step.

        Plain float arithmetic (the vectors are 2-D); a fingertip farther from every object
        than the two can reach has no arbiters to visit."""
        centres = self._touch_circles()
        for k, f in self._fingers.items():
            cx, cy = f.disc.position
            f.contacts = []
            f.contact_object = -1
            if not _near(cx, cy, centres):
                continue
            found: dict[int, list[tuple[float, float, float, float]]] = {}

            def visit(arb: pymunk.Arbiter, found: dict[int, list[tuple[float, float, float, float]]]
                      = found, cx: float = cx, cy: float = cy) -> None:
                index = next((self._shape_object[s] for s in arb.shapes
                              if s in self._shape_object), -1)
                pts = arb.contact_point_set.points
                if index < 0 or not pts:
                    return
                (ax, ay), (bx, by) = pts[0].point_a, pts[0].point_b
                near_a = math.sqrt((ax - cx) ** 2 + (ay - cy) ** 2) < math.sqrt(
                    (bx - cx) ** 2 + (by - cy) ** 2)
                jx, jy = arb.total_impulse
                found.setdefault(index, []).append(
                    (ax if near_a else bx, ay if near_a else by,
                     jx / h / MN_PER_N, jy / h / MN_PER_N))

            f.disc.each_arbiter(visit)
            for index, hits in found.items():
                px, py, tx, ty = hits[0]
                for hx, hy, jx, jy in hits[1:]:
                    px, py, tx, ty = px + hx, py + hy, tx + jx, ty + jy
                px, py = px / len(hits), py / len(hits)
                nx, ny = px - cx, py - cy
                norm = max(math.sqrt(nx * nx + ny * ny), 1e-9)
                nx, ny = nx / norm, ny / norm
                along = tx * nx + ty * ny
                rx, ry = tx - along * nx, ty - along * ny
                f.contacts.append(ContactForce(
                    k, index, (px + _SEGMENT_RADIUS_MM * nx, py + _SEGMENT_RADIUS_MM * ny),
                    (nx, ny), abs(along), math.sqrt(rx * rx + ry * ry)))
            if len(f.contacts) == 1:
                f.contact_object = f.contacts[0].object_index
            elif f.contacts:
                f.contact_object = max(f.contacts, key=lambda c: c.normal_n).object_index


def _near(x: float, y: float, circles: Iterable[tuple[float, float, float]]) -> bool:
    return any((x - cx) ** 2 + (y - cy) ** 2 <= r2 for cx, cy, r2 in circles)


def _point(line: FingerLine, s: float) -> tuple[float, float]:
    return line.pivot[0] + s * line.k[0], line.pivot[1] + s * line.k[1]


def _lerp_line(a: FingerLine, b: FingerLine, t: float) -> FingerLine:
    if a == b or t >= 1.0:
        return b
    ta, tb = math.atan2(a.k[1], a.k[0]), math.atan2(b.k[1], b.k[0])
    turn = (tb - ta + math.pi) % (2 * math.pi) - math.pi
    ang = ta + t * turn
    return FingerLine((a.pivot[0] + t * (b.pivot[0] - a.pivot[0]),
                       a.pivot[1] + t * (b.pivot[1] - a.pivot[1])),
                      (math.cos(ang), math.sin(ang)))
