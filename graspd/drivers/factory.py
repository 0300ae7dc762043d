"""Build the configured devices: the hand, the arm and the frame source, real or fake.

The only module outside ``graspd.fake`` that knows the fakes exist.

``make_hand(cfg)`` with ``cfg.fake = false`` returns ``SerialHand`` (bh8-262) or ``CanHand``
(bh8-280) for the configured port / bus. With ``cfg.fake = true`` it builds a
:class:`~graspd.fake.hand_sim.HandSim` (time scaled by ``cfg.fake_speed``) over a world (the
given one, or a fresh one with ``cfg.fake_object`` under the palm), starts the protocol front
end -- the BH8-262 fake on a pty, or the BH8-280 pucks on a private python-can ``virtual``
channel -- and returns a :class:`FakeHand`: the same real driver, connected to that fake,
which also exposes ``sim``, ``world`` and ``fake`` and stops the fake when it is disconnected.
So the daemon and the tests exercise the real protocol code either way.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from graspd.calibration import Calibration
from graspd.config import ArmConfig, Config, HandConfig
from graspd.drivers.api import CloseParams, FingerResult, Hand, Motor
from graspd.drivers.arm import Arm, ArmError, ExternalArm
from graspd.drivers.camera import CameraError, FrameSource, make_source
from graspd.fake.arm import FakeArm
from graspd.fake.clock import ScaledClock
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.fake.scene import scene_grabber
from graspd.fake.world import HandGeometry, World, sample_object
from graspd.kinematics import HandModel
from graspd.samples import Sample


def make_world(cfg: HandConfig) -> World:
    """A world with ``cfg.fake_object`` (if any) centred under the palm at the table origin."""
    world = World(geometry=HandGeometry(fingertip_radius_mm=cfg.fingertip_radius_mm))
    if cfg.fake_object:
        world.add_object(sample_object(cfg.fake_object))
    return world


def make_sim(cfg: HandConfig, world: World | None = None,
             faults: FaultPlan | None = None) -> HandSim:
    """The simulated hand for ``cfg`` (its model, link model, time scale, stall faults)."""
    return HandSim(cfg.model, clock=ScaledClock(cfg.fake_speed),
                   world=world if world is not None else make_world(cfg),
                   faults=faults, links=cfg.link_model())


class FakeHand(Hand):
    """A real driver talking to an in-process fake; owns the fake and stops it on disconnect."""

    def __init__(self, driver: Hand, sim: HandSim, fake: Any,
                 stop_fake: Callable[[], None]) -> None:
        self.driver = driver
        self.model = driver.model
        self.links = driver.links
        self.sim = sim
        self.world = sim.world
        self.fake = fake
        self._stop_fake = stop_fake

    async def connect(self) -> None:
        await self.driver.connect()

    async def initialize(self, deadline_s: float) -> None:
        await self.driver.initialize(deadline_s)

    async def disconnect(self) -> None:
        """Disconnect the driver (it stops the motors), then stop the fake."""
        try:
            await self.driver.disconnect()
        finally:
            self._stop_fake()

    async def reconnect(self) -> None:
        """Reconnect the driver and keep the fake running (a reset after a fault)."""
        await self.driver.reconnect()

    async def preshape(self, spread_deg: float, finger_deg: Mapping[Motor, float],
                       deadline_s: float) -> None:
        await self.driver.preshape(spread_deg, finger_deg, deadline_s)

    async def close_until_contact(self, params: CloseParams) -> dict[Motor, FingerResult]:
        return await self.driver.close_until_contact(params)

    async def open(self, deadline_s: float) -> None:
        await self.driver.open(deadline_s)

    async def stop(self) -> None:
        await self.driver.stop()

    async def hold(self, enable: bool) -> None:
        await self.driver.hold(enable)

    async def read_positions(self) -> dict[Motor, float]:
        return await self.driver.read_positions()

    async def read_strain(self) -> dict[Motor, int]:
        return await self.driver.read_strain()

    async def read_temperature(self) -> float:
        return await self.driver.read_temperature()

    async def get_property(self, motor: Motor | None, name: str) -> int:
        return await self.driver.get_property(motor, name)

    async def set_property(self, motor: Motor | None, name: str, value: int) -> None:
        await self.driver.set_property(motor, name, value)


def make_hand(cfg: HandConfig, world: World | None = None) -> Hand:
    """The hand ``cfg`` describes (see the module docstring); not yet connected."""
    if not cfg.fake:
        if cfg.model is HandModel.BH8_262:
            from graspd.drivers.bh262 import SerialHand
            return SerialHand.from_config(cfg)
        from graspd.drivers.bh280 import CanHand
        return CanHand.from_config(cfg)
    faults = FaultPlan.parse(cfg.fake_faults)
    sim = make_sim(cfg, world, faults)
    if cfg.model is HandModel.BH8_262:
        from graspd.drivers.bh262 import SerialHand
        from graspd.fake.bh262 import Fake262, Fake262Options

        fake262 = Fake262(sim, faults, Fake262Options(baud=cfg.baud, echo_cr=cfg.fake_echo_cr))
        path = fake262.open_pty()
        driver = SerialHand(path, baud=cfg.baud, exchange_timeout_s=cfg.exchange_timeout_s,
                            resync_quiet_s=cfg.resync_quiet_s,
                            baud_switch_wait_s=cfg.baud_switch_wait_s,
                            stop_timeout_s=cfg.stop_timeout_s, links=cfg.link_model())
        return FakeHand(driver, sim, fake262, fake262.stop)
    from graspd.drivers.bh280 import CanHand
    from graspd.fake.bh280 import VirtualFake

    fake280 = VirtualFake(sim, faults, wake_time_s=cfg.can_wake_time_s / max(1.0, cfg.fake_speed))
    return FakeHand(CanHand(fake280.open_bus, cfg), sim, fake280, fake280.close)


def make_arm(cfg: ArmConfig, world: World | None) -> Arm:
    """The arm the config names; the fake one needs the fake world."""
    if cfg.kind == "external":
        return ExternalArm(cfg.external_address, cfg.external_timeout_s)
    if world is None:
        raise ArmError("arm: the fake arm needs the fake world (hand.fake = true)")
    return FakeArm(world, cfg.speed_mm_s, cfg.turn_speed_deg_s, cfg.tick_s)


def make_frames(cfg: Config, cal: Calibration, world: World | None,
                sample: Sample | None) -> FrameSource:
    """The configured frame source: a camera, a replay, or the synthetic scene over ``world``."""
    if cfg.camera.source != "scene":
        return make_source(cfg.camera, cfg.vision.max_image_px)
    if world is None or sample is None:
        raise CameraError("scene: the synthetic scene needs the fake world and its sample")
    grabber = scene_grabber(world, sample, cfg.scene, cal)
    return FrameSource(grabber, rate_hz=cfg.camera.rate_hz,
                       frame_timeout_s=cfg.camera.frame_timeout_s)
