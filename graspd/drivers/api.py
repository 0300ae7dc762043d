"""The one Hand API that both Barrett drivers (and the daemon's executor) use.

Units at this interface are the hand's joint angles in degrees (inner finger joint, spread),
strain in raw gauge counts, temperature in degrees Celsius. Every call that talks to the hand
takes or has a deadline; nothing here retries or resumes by itself.
"""

from __future__ import annotations

import abc
import contextlib
import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import NamedTuple

from graspd.errors import HandError, InputError
from graspd.kinematics import HandModel, LinkModel


class Motor(enum.IntEnum):
    """Barrett motor numbers, as in the BH8-262 prefixes (1..4) and puck ids 11..14 minus 10."""

    F1 = 1
    F2 = 2
    F3 = 3
    SPREAD = 4


FINGERS: tuple[Motor, Motor, Motor] = (Motor.F1, Motor.F2, Motor.F3)
ALL_MOTORS: tuple[Motor, ...] = (Motor.F1, Motor.F2, Motor.F3, Motor.SPREAD)


class StopReason(enum.StrEnum):
    """Why a finger stopped in close-until-contact."""

    CONTACT = "contact"  # strain gauge above its threshold
    STALL = "stall"  # stalled for TSTOP ms without enough strain
    LIMIT = "limit"  # reached its close target / joint stop without touching anything


@dataclass(frozen=True)
class FingerResult:
    """Outcome of one finger's close-until-contact."""

    motor: Motor
    reason: StopReason
    position_deg: float
    strain: int


@dataclass(frozen=True)
class CloseParams:
    """Close-until-contact parameters, per finger where it matters."""

    velocity_deg_s: Mapping[Motor, float]
    strain_threshold: int
    tstop_ms: int
    deadline_s: float


class Reading(NamedTuple):
    """Joint angles (deg) and raw strain-gauge values, read one after the other."""

    positions_deg: dict[Motor, float]
    strains: dict[Motor, int]


class Hand(abc.ABC):
    """An initialised-or-not Barrett Hand behind some transport.

    Implementations: ``bh262.SerialHand`` (RS-232 supervisory ASCII) and ``bh280.CanHand``
    (Puck CAN frames). Every method raises :class:`graspd.errors.HandError` subclasses for
    anything the link or the hand does, and :class:`graspd.errors.InputError` for an argument
    out of range, in which case nothing was sent.
    """

    model: HandModel
    links: LinkModel  # the finger link model: horizontal extension mm <-> inner joint deg

    @abc.abstractmethod
    async def connect(self) -> None:
        """Open the transport and synchronise with the hand (no motion)."""

    @abc.abstractmethod
    async def initialize(self, deadline_s: float) -> None:
        """Run HI (and, on CAN, wake and check the pucks first); the hand moves to open."""

    _exit_hooks: tuple[Callable[[], None], ...] = ()

    @abc.abstractmethod
    async def disconnect(self) -> None:
        """Stop the motors if still reachable, close the transport, then run the exit hooks."""

    def add_exit_hook(self, hook: Callable[[], None]) -> None:
        """Have :meth:`disconnect` call ``hook`` once the link is closed (not on reconnect):
        the factory stops the in-process fake a driver talks to this way."""
        self._exit_hooks = (*self._exit_hooks, hook)

    def _run_exit_hooks(self) -> None:
        for hook in self._exit_hooks:
            hook()

    async def reconnect(self) -> None:
        """Close the link (stopping the motors if they answer) and connect again.

        Only ever called on an explicit request (a reset after a fault); a driver never
        reconnects by itself, and nothing that was running resumes.
        """
        with contextlib.suppress(HandError):
            await self.disconnect()
        await self.connect()

    @abc.abstractmethod
    async def preshape(
        self, spread_deg: float, finger_deg: Mapping[Motor, float], deadline_s: float
    ) -> None:
        """Move the spread and the given fingers to absolute joint angles; blocks until done."""

    async def preshape_mm(self, spread_deg: float, extensions_mm: Mapping[Motor, float],
                          deadline_s: float) -> None:
        """Preshape with finger targets given as horizontal extensions (DESIGN section 4)."""
        finger_deg: dict[Motor, float] = {}
        for m, ext in extensions_mm.items():
            try:
                finger_deg[m] = self.links.inner_deg(ext)
            except ValueError as err:
                raise InputError(f"preshape: {m.name}: {err}") from None
        await self.preshape(spread_deg, finger_deg, deadline_s)

    @abc.abstractmethod
    async def close_until_contact(self, params: CloseParams) -> dict[Motor, FingerResult]:
        """Close the fingers in ``params.velocity_deg_s`` until each touches, stalls or ends."""

    @abc.abstractmethod
    async def open(self, deadline_s: float) -> None:
        """Open all fingers (spread left where it is); blocks until done."""

    @abc.abstractmethod
    async def stop(self) -> None:
        """Terminate every motor at once (motors off); safe to call at any time."""

    @abc.abstractmethod
    async def hold(self, enable: bool) -> None:
        """Servo the fingers at their present position (True) or let them go limp (False)."""

    @abc.abstractmethod
    async def read_positions(self) -> dict[Motor, float]:
        """Joint angles in degrees (inner joint for fingers, spread angle for SPREAD)."""

    @abc.abstractmethod
    async def read_strain(self) -> dict[Motor, int]:
        """Raw strain-gauge values of the three fingers."""

    async def read(self) -> Reading:
        """The finger positions, then the strains."""
        return Reading(await self.read_positions(), await self.read_strain())

    @abc.abstractmethod
    async def read_temperature(self) -> float:
        """Hand (or hottest puck) temperature in degrees Celsius."""

    @abc.abstractmethod
    async def get_property(self, motor: Motor | None, name: str) -> int:
        """Read a property by name; ``motor=None`` means a global (262 PGET) property."""

    @abc.abstractmethod
    async def set_property(self, motor: Motor | None, name: str, value: int) -> None:
        """Write a property by name; ``motor=None`` means global (262 PSET)."""
