"""Build the configured devices: the hand, the arm and the frame source, real or fake.

The only module outside ``graspd.fake`` that knows the fakes exist.

``make_hand(cfg)`` with ``cfg.fake = false`` returns ``SerialHand`` (bh8-262) or ``CanHand``
(bh8-280) for the configured port / bus. With ``cfg.fake = true`` it builds a
:class:`~graspd.fake.hand_sim.HandSim` (time scaled by ``cfg.sim.speed``) over a world (the
given one, or a fresh one with ``cfg.sim.object`` under the palm), starts the protocol front
end -- the BH8-262 fake on a pty, or the BH8-280 pucks on a private python-can ``virtual``
channel -- and returns the same real driver, connected to that fake, with an exit hook that
stops the fake when the driver is disconnected (``make_fake`` also gives the sim, world and
fake). So the daemon and the tests exercise the real protocol code either way. Only this
module reads the config to build devices; the drivers take plain keyword arguments.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can

from graspd.calibration import Calibration
from graspd.config import ArmConfig, Config, HandConfig
from graspd.drivers.api import Hand
from graspd.drivers.arm import Arm, ArmError, ExternalArm
from graspd.drivers.bh262 import SerialHand
from graspd.drivers.bh280 import CanHand
from graspd.drivers.camera import (
    CameraError,
    CameraGrabber,
    FrameSource,
    Grabber,
    ReplayGrabber,
)
from graspd.fake.arm import FakeArm, PoseError, seeded_error
from graspd.fake.bh262 import Fake262, Fake262Options
from graspd.fake.bh280 import VirtualFake
from graspd.fake.clock import ScaledClock
from graspd.fake.faults import FaultPlan
from graspd.fake.hand_sim import HandSim
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.scene import build_world, scene_grabber
from graspd.fake.world import HandGeometry, World, sample_object
from graspd.kinematics import HandModel
from graspd.samples import Sample
from graspd.vision.lens import Lens, Undistorter


def needs_world(cfg: Config) -> bool:
    """The fake world exists when the fake hand, the fake arm or the scene camera need it."""
    return cfg.hand.fake or cfg.arm.kind == "fake" or cfg.camera.source == "scene"


def make_scene(cfg: Config, cal: Calibration) -> tuple[World | None, Sample | None]:
    """The fake world with the configured sample on the table, when anything fake needs it."""
    if not needs_world(cfg):
        return None, None
    return build_world(cfg.scene, cal)


def make_world(cfg: HandConfig) -> World:
    """A world with ``cfg.sim.object`` (if any) centred under the palm at the table origin."""
    world = World(geometry=HandGeometry(fingertip_radius_mm=cfg.sim.fingertip_radius_mm))
    if cfg.sim.object:
        world.add_object(sample_object(cfg.sim.object))
    return world


def make_sim(cfg: HandConfig, world: World | None = None, faults: FaultPlan | None = None,
             clock: Callable[[], float] | None = None) -> HandSim:
    """The simulated hand for ``cfg`` (its model, link model, time scale, stall faults); on
    ``clock`` when given (simulated time), else on real time scaled by ``cfg.sim.speed``."""
    return HandSim(cfg.model, clock=clock or ScaledClock(cfg.sim.speed),
                   world=world if world is not None else make_world(cfg),
                   faults=faults, links=cfg.link_model())


@dataclass(frozen=True)
class FakeRig:
    """A real driver connected to an in-process fake, and the fake's parts (for tests)."""

    hand: Hand
    sim: HandSim
    world: World
    fake: Fake262 | VirtualFake


def serial_hand(cfg: HandConfig, url: str) -> SerialHand:
    """The BH8-262 driver on ``url`` with the configured rate and deadlines."""
    return SerialHand(url, baud=cfg.serial.baud, exchange_timeout_s=cfg.exchange_timeout_s,
                      resync_quiet_s=cfg.serial.resync_quiet_s,
                      baud_switch_wait_s=cfg.serial.baud_switch_wait_s,
                      stop_timeout_s=cfg.stop_timeout_s, links=cfg.link_model())


def can_hand(cfg: HandConfig, open_bus: Callable[[], can.BusABC] | None = None) -> CanHand:
    """The BH8-280 driver on ``open_bus`` (default: the configured python-can bus)."""
    c = cfg.can

    def configured_bus() -> can.BusABC:
        return can.Bus(interface=c.interface, channel=c.channel, bitrate=c.bitrate)

    return CanHand(open_bus or configured_bus, host_id=c.host_id,
                   exchange_timeout_s=cfg.exchange_timeout_s, wake_time_s=c.wake_time_s,
                   wake_window_s=c.wake_window_s, wake_spacing_s=c.wake_spacing_s,
                   poll_interval_s=c.poll_interval_s, max_temp_c=c.max_temp_c,
                   position_tolerance_deg=c.position_tolerance_deg, links=cfg.link_model())


def make_fake(cfg: HandConfig, world: World | None = None,
              clock: Callable[[], float] | None = None) -> FakeRig:
    """The real driver for ``cfg.model`` on a started in-process fake; disconnecting the
    driver stops the fake (an exit hook), reconnecting keeps it. With ``clock`` (an event
    loop's simulated time, ``graspd trials``) the pucks wake at once: the driver's wake wait
    is simulated time, the fake's would be wall time."""
    faults = FaultPlan.parse(cfg.sim.faults)
    sim = make_sim(cfg, world, faults, clock)
    assert sim.world is not None
    fake: Fake262 | VirtualFake
    hand: Hand
    if cfg.model is HandModel.BH8_262:
        fake = Fake262(sim, faults, Fake262Options(baud=cfg.serial.baud, echo_cr=cfg.sim.echo_cr))
        hand = serial_hand(cfg, fake.open_pty())
        hand.add_exit_hook(fake.stop)
    else:
        wake_s = 0.0 if clock is not None else cfg.can.wake_time_s / max(1.0, cfg.sim.speed)
        fake = VirtualFake(sim, faults, wake_time_s=wake_s)
        hand = can_hand(cfg, fake.open_bus)
        hand.add_exit_hook(fake.close)
    return FakeRig(hand, sim, sim.world, fake)


def make_hand(cfg: HandConfig, world: World | None = None) -> Hand:
    """The hand ``cfg`` describes (see the module docstring); not yet connected."""
    if cfg.fake:
        return make_fake(cfg, world).hand
    if cfg.model is HandModel.BH8_262:
        return serial_hand(cfg, cfg.serial.port)
    return can_hand(cfg)


def make_arm(cfg: ArmConfig, world: World | None) -> Arm:
    """The arm the config names; the fake one needs the fake world."""
    if cfg.kind == "external":
        return ExternalArm(cfg.external_address, cfg.external_timeout_s)
    if world is None:
        raise ArmError("arm: the fake arm needs the fake world (hand.fake = true)")
    return FakeArm(world, cfg.speed_mm_s, cfg.turn_speed_deg_s, cfg.tick_s, arm_error(cfg))


@dataclass(frozen=True)
class FakeFacts:
    """What only the fake world and arm know about an execution (for the execution log)."""

    contacts: Callable[[], list[dict[str, Any]]] | None = None  # physical table's contacts
    mu: float | None = None  # fingertip friction of the physical table
    pose_error: dict[str, float] | None = None  # the fake arm's injected error


def fake_facts(world: World | None, arm: Arm) -> FakeFacts:
    """The log's fake-only columns for this world and arm (all None on hardware)."""
    from graspd.history.record import contact_json

    contacts, mu = None, None
    if isinstance(world, PhysicalWorld):
        table = world

        def contacts() -> list[dict[str, Any]]:
            return contact_json(table.contacts())

        mu = world.params.mu_finger
    return FakeFacts(contacts, mu, arm.error.to_json() if isinstance(arm, FakeArm) else None)


def arm_error(cfg: ArmConfig) -> PoseError:
    """The fake arm's positioning error: the fixed part plus one seeded random draw."""
    return seeded_error(cfg.error_seed, cfg.error_sigma_mm, cfg.error_sigma_deg, cfg.error_mm,
                        cfg.error_deg)


def make_frames(cfg: Config, cal: Calibration, world: World | None,
                sample: Sample | None) -> FrameSource:
    """The configured frame source: a camera, a replay, or the synthetic scene over ``world``.

    A camera's or replay's frames keep their colour (BGR) for the background segmentation
    (``vision.segmentation = "background"``), grey for the grey method. With a lens model in
    ``cfg.calibration`` a camera's or replay's frames are undistorted
    (one remap table per frame size, built on the first frame); the scene is rendered through
    the homography alone, so it has no lens to undo."""
    cam, max_px = cfg.camera, cfg.vision.max_image_px
    colour = cfg.vision.segmentation == "background"  # the grey method takes grey frames
    grabber: Grabber
    if cam.source == "camera":
        grabber = CameraGrabber(cam.device, cam.width_px, cam.height_px, cam.auto_exposure,
                                cam.exposure, max_px, colour)
    elif cam.source == "replay":
        grabber = ReplayGrabber.from_spec(cam.replay, cam.replay_loop, max_px,
                                          cfg.vision.max_input_mpx, colour)
    elif world is None or sample is None:
        raise CameraError("scene: the synthetic scene needs the fake world and its sample")
    else:
        grabber = scene_grabber(world, sample, cfg.scene, cal)
    lens = Lens.from_config(cfg.calibration) if cam.source != "scene" else None
    return FrameSource(grabber, rate_hz=cam.rate_hz, frame_timeout_s=cam.frame_timeout_s,
                       undistort=Undistorter(lens) if lens is not None else None)
