"""One trial: plan a bundled sample once (per process), then execute one of its configurations
with the arm off by a seeded error, in simulated time.

The stack is the daemon's: the scene's physical world, the BH8-280 fake pucks, the real
``CanHand`` driver, the fake arm and the :class:`~graspd.daemon.executor.Executor`, on a
:class:`~graspd.fake.virtual_time.VirtualTimeLoop` whose clock also drives the simulated hand,
so no step sleeps in real time and a trial is a pure function of its inputs and seed. Two
things differ from the daemon, both below the driver's code: the pucks answer on a loopback
bus (:mod:`graspd.fake.can_loopback`) instead of a python-can virtual channel served by a
thread, and the loop runs the driver's ``run_in_executor`` calls inline instead of on its bus
thread (the same calls, awaited the same way; one thread, no wake-ups).
"""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.config.loader import config_from_mapping
from graspd.daemon.executor import Executor, Target
from graspd.drivers.factory import can_hand, make_sim
from graspd.fake.arm import FakeArm, seeded_error
from graspd.fake.can_loopback import LoopbackFake
from graspd.fake.physical_world import PhysicalWorld
from graspd.fake.scene import build_world, scene_grabber
from graspd.fake.virtual_time import run as run_virtual
from graspd.history.record import contact_json, execution_row
from graspd.history.schema import Row
from graspd.plan import Configuration, Plan
from graspd.planner.pipeline import plan_image

# What makes a config a trial rig (the rest, e.g. materials and ranking, stays as loaded).
TRIAL_OVERRIDES: dict[str, Any] = {"hand": {"fake": True, "model": "bh8-280"},
                                   "arm": {"kind": "fake"}, "camera": {"source": "scene"},
                                   "scene": {"physics": True}}


@dataclass(frozen=True)
class TrialSpec:
    """One execution: which sample and rank, how much error, which seed."""

    sample: str
    rank: int
    pose_mm: float  # standard deviation of the palm's x and y error
    angle_deg: float  # standard deviation of the wrist angle error
    seed: int


_CONFIGS: dict[tuple[int, str], Config] = {}


def trial_config(cfg: Config, sample: str) -> Config:
    """``cfg`` as a trial rig for ``sample`` (cached per process)."""
    key = (id(cfg), sample)
    if key not in _CONFIGS:
        _CONFIGS[key] = _trial_config(cfg, sample)
    return _CONFIGS[key]


def _trial_config(cfg: Config, sample: str) -> Config:
    data = dataclasses.asdict(cfg)
    for section, values in TRIAL_OVERRIDES.items():
        data[section].update(values)
    data["scene"]["sample"] = sample
    return config_from_mapping(data)


_PLANS: dict[tuple[str, int], tuple[Plan, list[Configuration]]] = {}


def plan_for(cfg: Config, sample: str) -> tuple[Plan, list[Configuration]]:
    """The plan of ``sample`` as the daemon would make it (the scene camera's picture), and its
    usable configurations best first; cached per process."""
    key = (sample, id(cfg))
    if key not in _PLANS:
        tcfg = trial_config(cfg, sample)
        cal = Calibration.from_config(tcfg.calibration)
        world, s = build_world(tcfg.scene, cal)
        grabbed = scene_grabber(world, s, tcfg.scene, cal).grab()
        assert grabbed is not None
        plan = plan_image(grabbed[0], tcfg)
        _PLANS[key] = (plan, [c for c in plan.configurations if c.rank >= 1])
    return _PLANS[key]


def seed_plans(cfg: Config, plans: Mapping[str, tuple[Plan, list[Configuration]]]) -> None:
    """Take plans made elsewhere (the parent process) as :func:`plan_for`'s for ``cfg``: a
    worker then does not plan every sample again (planning is deterministic, so the plans are
    the ones it would make)."""
    for sample, plan in plans.items():
        _PLANS[(sample, id(cfg))] = plan


def run_trial(cfg: Config, spec: TrialSpec) -> Row | None:
    """Execute ``spec``; its log row, or None when the sample has no configuration of that
    rank."""
    plan, usable = plan_for(cfg, spec.sample)
    if spec.rank > len(usable):
        return None
    tcfg = trial_config(cfg, spec.sample)
    return run_virtual(_execute(tcfg, plan, usable[spec.rank - 1], spec), inline_executor=True)


async def _execute(cfg: Config, plan: Plan, c: Configuration, spec: TrialSpec) -> Row:
    loop = asyncio.get_running_loop()
    cal = Calibration.from_config(cfg.calibration)
    world, sample = build_world(cfg.scene, cal)
    assert isinstance(world, PhysicalWorld)
    sim = make_sim(cfg.hand, world, clock=loop.time)
    fake = LoopbackFake(sim)
    hand = can_hand(cfg.hand, fake.open_bus)
    hand.add_exit_hook(fake.close)
    error = seeded_error(spec.seed, spec.pose_mm, spec.angle_deg)
    arm = FakeArm(world, cfg.arm.speed_mm_s, cfg.arm.turn_speed_deg_s, cfg.arm.tick_s, error)
    at_lift: list[dict[str, Any]] = []

    def listener(topic: str, p: Any) -> None:
        if topic == "action" and p.get("event") == "step" and p.get("state") == "LIFTING":
            at_lift[:] = contact_json(world.contacts())

    ex = Executor(hand, arm, cfg.executor, cfg.arm, cfg.hand,
                  preshape_clearance_mm=cfg.barrett.preshape_clearance_mm, listener=listener)
    try:
        if not await ex.start():
            action: dict[str, Any] = {"verdict": "aborted", "reason": ex.reason, "steps": []}
        else:
            act = ex.execute(Target(c, c.rank, 1))
            while not act.done:
                await asyncio.sleep(0.05)
            action = dict(act.to_json())  # the verdict is in: no release (a third of a trial)
    finally:
        await ex.shutdown()
    return execution_row("trials", plan, c, action, object_name=sample.name, frame_id=1,
                         actual_contacts=at_lift or contact_json(world.contacts()),
                         mu=cfg.scene.mu_finger, pose_error=error.to_json(),
                         noise={"pose_mm": spec.pose_mm, "angle_deg": spec.angle_deg},
                         seed=spec.seed)
