"""The physical fake world: the objects are rigid bodies on a table (``fake.physics``).

:class:`PhysicalWorld` is a :class:`~graspd.fake.world.World` whose objects are not bolted
down. The hand simulation drives it (:meth:`advance`, once per integration step, with the
spread and each finger's commanded extension); the fingertips are the engine's discs, so the
first finger to arrive pushes the object, objects slide, turn and push each other, and the
strain a finger reads is its link force (:meth:`tip`). Lifting (the palm rising while fingers
press) is decided by :func:`~graspd.fake.physics.lift_check` from the contact forces: an object
that is carried leaves the table (no support friction; in-plane only the fingers hold it) and
rises with the palm; one that is not stays on the table, and a carried one whose grip stops
carrying it (checked every step) falls back. ``docs/physics.md`` has the model.

Vertical geometry: the fingertips touch an object when the palm is at most ``reach_mm`` above
its base (as in :class:`World`). A carried object keeps its height below the palm.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import replace

from graspd.fake.physics import (
    ContactForce,
    FingerLine,
    LiftVerdict,
    PhysicsParams,
    PhysicsWorld,
    Tip,
)
from graspd.fake.world import Contact, HandGeometry, PalmPose, World, WorldObject

FINGERS = (1, 2, 3)


class PhysicalWorld(World):
    """Objects as rigid bodies (see the module doc); thread-safe like :class:`World`."""

    physical = True

    def __init__(self, objects: Iterable[WorldObject] = (), palm: PalmPose | None = None,
                 geometry: HandGeometry | None = None,
                 params: PhysicsParams | None = None) -> None:
        super().__init__((), palm, geometry)
        self.params = params or PhysicsParams()
        self._phys = PhysicsWorld(self.params, self.geometry.fingertip_radius_mm, FINGERS)
        self._commands: dict[int, float] = {}
        self._lines: dict[int, FingerLine] = {}
        self._rings_at = -1  # world version the cached object rings are from
        self._spread_deg = 0.0
        self._unplaced = False  # the engine's fingertips lag behind the palm (out of reach)
        self._lines_key: tuple[PalmPose, float] | None = None
        self._lines_cached: dict[int, FingerLine] = {}
        self.last_lift: dict[int, LiftVerdict] = {}
        self._gripped_at: dict[int, float] = {}  # palm z when fingers began to press it
        for obj in objects:
            self.add_object(obj)

    # ---- objects -------------------------------------------------------------------------

    def _placed(self, obj: WorldObject) -> None:
        self._phys.add_object(obj.outer, obj.holes, obj.name)

    def _cleared(self) -> None:
        self._phys = PhysicsWorld(self.params, self.geometry.fingertip_radius_mm, FINGERS)
        self._unplaced = False
        self._lines, self._commands = {}, {}  # (new dicts: the lines dict is the cache's)
        self._lines_key = None
        self._gripped_at.clear()

    @property
    def objects(self) -> tuple[WorldObject, ...]:
        with self._lock:
            self._sync_rings()
            return tuple(self._objects)

    def mass_kg(self, index: int) -> float:
        with self._lock:
            return self._phys.mass_kg(index)

    def com_mm(self, index: int) -> tuple[float, float]:
        with self._lock:
            return self._phys.com_mm(index)

    def held_objects(self) -> tuple[int, ...]:
        with self._lock:
            return tuple(i for i in range(len(self._objects)) if self._phys.lifted(i))

    # ---- the hand's side -----------------------------------------------------------------

    def advance(self, dt_s: float, spread_deg: float, extensions_mm: Mapping[int, float]
                ) -> None:
        """Integrate ``dt_s``: the fingers' links pull toward ``extensions_mm`` (commanded
        contact extensions) on their closing lines at ``spread_deg``; objects respond (the
        engine steps at one fixed length: :attr:`PhysicsParams.engine_step_s`)."""
        with self._lock:
            self._spread_deg = spread_deg
            lines = self._finger_lines(spread_deg)
            reach = [self._reachable(o) for o in self._objects]
            for i, r in enumerate(reach):
                self._phys.set_reachable(i, r or self._phys.lifted(i))
            if not any(reach) and not self._phys.moving():
                # In the air, far from everything: no dynamics to run; the fingertips are put
                # where they belong when they next matter (_place).
                self._unplaced = True
                self._phys.time_s += dt_s
                self._lines = lines
                self._commands = dict(extensions_mm)
                return
            placed = not self._lines or self._unplaced
            if placed:
                self._lines = self._lines or lines
                self._commands = self._commands or dict(extensions_mm)
                self._place(self._lines, self._commands)
            if (lines == self._lines and all(abs(extensions_mm[f] - self._commands[f]) < 1e-9
                                             for f in FINGERS)
                    and not self._phys.moving() and self._tips_settled()
                    and not (placed and self._phys.any_finger_near_object())):
                # Static equilibrium (fingertips just put down count only where they touch
                # nothing): nothing changes.
                self._phys.time_s += dt_s
            else:
                for f in FINGERS:
                    self._phys.set_finger_line(f, lines[f])
                    self._phys.command(f, extensions_mm[f], dt_s)
                before = self._poses()
                self._phys.step(dt_s)
                self._check_carried()
                if self._poses() != before:
                    self._version += 1  # contact caches key on it: only when objects moved
            self._lines = lines
            self._commands = dict(extensions_mm)

    def within_reach(self) -> bool:
        """Can the fingertips touch anything (an object at their height, or a held one)?"""
        with self._lock:
            return any(self._reachable(o) for o in self._objects) or any(
                self._phys.lifted(i) for i in range(len(self._objects)))

    def tip(self, finger: int) -> Tip:
        """Where fingertip ``finger`` is and what its link pushes with (the strain)."""
        with self._lock:
            if self._unplaced:
                self._place(self._lines, self._commands)
            return self._phys.tip(finger)

    def contacts(self) -> tuple[ContactForce, ...]:
        """Every finger contact the engine resolved in the last step (for the log)."""
        with self._lock:
            return tuple(c for f in FINGERS for c in self._phys.finger_contacts(f))

    def first_contact(self, finger: int, spread_deg: float, from_extension_mm: float,
                      to_extension_mm: float) -> Contact | None:
        with self._lock:
            self._sync_rings()
        return super().first_contact(finger, spread_deg, from_extension_mm, to_extension_mm)

    # ---- the arm's side ------------------------------------------------------------------

    def set_palm(self, x_mm: float, y_mm: float, theta_deg: float,
                 z_mm: float | None = None) -> None:
        """Move the palm; carried objects rise and fall with it (the fingers hold them
        in-plane), a pressed object is lifted only if :func:`lift_check` says it is carried."""
        with self._lock:
            old = self._palm
            new = PalmPose(x_mm, y_mm, theta_deg, old.z_mm if z_mm is None else z_mm)
            dz = new.z_mm - old.z_mm
            self._palm = new
            for i, obj in enumerate(self._objects):
                if self._phys.lifted(i):
                    z = obj.z_mm + dz
                    if z <= 0.0:
                        self._phys.set_lifted(i, False)  # put down on the table
                        self._gripped_at.pop(i, None)
                    self._objects[i] = replace(obj, z_mm=max(0.0, z))
            self._try_lift()
            if self._lines and not any(self._reachable(o) for o in self._objects):
                # Above everything: the fingertips go with the palm (placed when they next
                # matter), so that no step drags them from the old place through objects.
                self._lines = self._finger_lines(self._spread_deg)
                self._unplaced = True
            self._version += 1

    def lift(self, dz_mm: float) -> tuple[int, ...]:
        p = self.palm
        self.set_palm(p.x_mm, p.y_mm, p.theta_deg, p.z_mm + dz_mm)
        return self.held_objects()

    # ---- internals (lock held) -----------------------------------------------------------

    def _check_carried(self) -> None:
        for i, obj in enumerate(self._objects):
            if self._phys.lifted(i):
                verdict = self._phys.lift_verdict(i)
                if not verdict.holds:
                    self.last_lift[i] = verdict
                    self._phys.set_lifted(i, False)
                    self._gripped_at.pop(i, None)
                    self._objects[i] = replace(obj, z_mm=0.0)  # it falls back on the table
        self._try_lift()

    def _try_lift(self) -> None:
        """An object on the table that fingers press is taken up once the palm has risen
        above where it was when they first pressed and the friction carries it (checked at
        every step while the fingertips still reach it: until then they slide up its sides)."""
        z = self._palm.z_mm
        for i, obj in enumerate(self._objects):
            if self._phys.lifted(i):
                continue
            if not self._phys.contacts_on(i):
                self._gripped_at.pop(i, None)
                continue
            start = self._gripped_at.setdefault(i, z)
            if z <= start + 1e-9:
                self._gripped_at[i] = min(start, z)
                continue
            verdict = self._phys.lift_verdict(i)
            self.last_lift[i] = verdict
            if verdict.holds:
                self._phys.set_lifted(i, True)
                self._objects[i] = replace(obj, z_mm=z - start)

    def _place(self, lines: Mapping[int, FingerLine], commands: Mapping[int, float]) -> None:
        for f in FINGERS:
            self._phys.place_finger(f, lines[f], commands[f])
        self._unplaced = False

    def _finger_lines(self, spread_deg: float) -> dict[int, FingerLine]:
        """Each finger's closing line for the palm now (DESIGN section 4), cached."""
        key = (self._palm, spread_deg)
        if self._lines_key != key:
            self._lines_key, self._lines_cached = key, self._compute_lines(spread_deg)
        return self._lines_cached

    def _compute_lines(self, spread_deg: float) -> dict[int, FingerLine]:
        p = self._palm
        t = math.radians(p.theta_deg)
        c, s = math.cos(t), math.sin(t)
        half = self.geometry.wrist_width_mm / 2.0
        phi = math.radians(spread_deg)
        return {1: FingerLine((p.x_mm - half * s, p.y_mm + half * c),
                              (math.cos(t + phi), math.sin(t + phi))),
                2: FingerLine((p.x_mm + half * s, p.y_mm - half * c),
                              (math.cos(t - phi), math.sin(t - phi))),
                3: FingerLine((p.x_mm, p.y_mm), (-c, -s))}

    def _poses(self) -> list[tuple[float, float, float, bool]]:
        return [(*self._phys.com_mm(i), self._phys.angle_deg(i), self._phys.lifted(i))
                for i in range(len(self._objects))]

    def _tips_settled(self) -> bool:
        rest = self.params.rest_speed_mm_s
        return all(self._phys.tip_speed_mm_s(f) <= rest for f in FINGERS)

    def _sync_rings(self) -> None:
        if self._rings_at == self._version:  # bumped whenever an object moved
            return
        for i, obj in enumerate(self._objects):
            outer, *holes = self._phys.rings(i)
            self._objects[i] = replace(obj, outer=outer, holes=tuple(holes))
        self._rings_at = self._version

