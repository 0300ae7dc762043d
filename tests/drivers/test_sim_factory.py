"""make_hand: real drivers on in-process fakes, with the sim and world reachable."""

from __future__ import annotations

from pathlib import Path

import pytest

from graspd.config import HandCanConfig, HandConfig, HandSerialConfig, HandSimConfig, load_config
from graspd.drivers.api import FINGERS, CloseParams, StopReason
from graspd.drivers.bh262 import SerialHand
from graspd.drivers.factory import make_fake, make_hand
from graspd.fake.bh262 import Fake262
from graspd.fake.world import World, sample_object


def fast_fake(model: str) -> HandConfig:
    return HandConfig(model=model, fake=True, exchange_timeout_s=0.3,  # type: ignore[arg-type]
                      serial=HandSerialConfig(baud=115200), can=HandCanConfig(wake_time_s=0.2),
                      sim=HandSimConfig(speed=20.0))


@pytest.mark.pty
@pytest.mark.parametrize("model", ["bh8-262", "bh8-280"])
async def test_fake_cycle_through_the_factory(model: str) -> None:
    cfg = fast_fake(model)
    world = World([sample_object("box")])
    rig = make_fake(cfg, world)
    hand = rig.hand
    assert rig.world is world and hand.model == model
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
    assert rig.sim.all_stopped()


@pytest.mark.pty
def test_fake_object_from_the_config() -> None:
    rig = make_fake(HandConfig(fake=True, serial=HandSerialConfig(baud=115200),
                               sim=HandSimConfig(object="nut")))
    try:
        assert [o.name for o in rig.world.objects] == ["nut"]
    finally:
        rig.fake.stop()


def test_real_hand_config_gives_an_unconnected_driver() -> None:
    hand = make_hand(HandConfig(serial=HandSerialConfig(port="/dev/ttyS9", baud=38400)))
    assert isinstance(hand, SerialHand) and hand.url == "/dev/ttyS9" and hand.baud == 38400
    assert not hand.connected


def test_the_shipped_config_loads_with_the_hand_section() -> None:
    cfg = load_config(Path(__file__).resolve().parents[2] / "config" / "graspd.toml")
    assert cfg.hand.link_model().extension_mm(0.0) == pytest.approx(157.157, abs=0.01)


@pytest.mark.pty
@pytest.mark.parametrize("model", ["bh8-262", "bh8-280"])
async def test_disconnect_stops_the_fake_and_reconnect_keeps_it(model: str) -> None:
    rig = make_fake(fast_fake(model))
    thread = rig.fake._thread if isinstance(rig.fake, Fake262) else rig.fake.pucks._thread
    await rig.hand.connect()
    await rig.hand.reconnect()
    assert thread is not None and thread.is_alive()  # the exit hook did not run
    await rig.hand.disconnect()
    assert not thread.is_alive()  # it did now: the fake was stopped
