"""make_hand: real drivers on in-process fakes, with the sim and world reachable."""

from __future__ import annotations

from pathlib import Path

import pytest

from graspd.config import HandConfig, load_config
from graspd.drivers.api import FINGERS, CloseParams, StopReason
from graspd.drivers.bh262 import SerialHand
from graspd.drivers.factory import FakeHand, make_hand
from graspd.fake.world import World, sample_object


@pytest.mark.pty
@pytest.mark.parametrize("model", ["bh8-262", "bh8-280"])
async def test_fake_cycle_through_the_factory(model: str) -> None:
    cfg = HandConfig(model=model, fake=True, baud=115200, fake_speed=20.0,
                     exchange_timeout_s=0.3, can_wake_time_s=0.2)
    world = World([sample_object("box")])
    hand = make_hand(cfg, world)
    assert isinstance(hand, FakeHand) and hand.world is world and hand.model == model
    await hand.connect()
    try:
        await hand.initialize(5.0)
        result = await hand.close_until_contact(CloseParams(
            {m: cfg.close_velocity_deg_s for m in FINGERS}, cfg.strain_threshold_counts(),
            cfg.tstop_ms, 5.0))
        assert all(r.reason is StopReason.CONTACT for r in result.values())
        assert world.lift(50.0) == (0,)
        await hand.open(5.0)
        assert world.objects[0].z_mm == 0.0  # opened: the box dropped
    finally:
        await hand.disconnect()
    assert hand.sim.all_stopped()


@pytest.mark.pty
def test_fake_object_from_the_config() -> None:
    hand = make_hand(HandConfig(fake=True, fake_object="nut", baud=115200))
    assert isinstance(hand, FakeHand)
    try:
        assert hand.world is not None
        assert [o.name for o in hand.world.objects] == ["nut"]
    finally:
        hand.fake.stop()


def test_real_hand_config_gives_an_unconnected_driver() -> None:
    hand = make_hand(HandConfig(serial_port="/dev/ttyS9", baud=38400))
    assert isinstance(hand, SerialHand) and hand.url == "/dev/ttyS9" and hand.baud == 38400
    assert not hand.connected


def test_the_shipped_config_loads_with_the_hand_section() -> None:
    cfg = load_config(Path(__file__).resolve().parents[2] / "config" / "graspd.toml")
    assert cfg.hand.link_model().extension_mm(0.0) == pytest.approx(157.157, abs=0.01)
