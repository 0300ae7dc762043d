"""``graspd demo``: the whole job with no hardware.

A bundled sample lies in the fake world; the synthetic camera renders it from above; the plan
is computed on that frame; the fake hand (the real BH8-262 or BH8-280 driver speaking its real
protocol to the protocol-faithful fake, through ``drivers.factory``) and the fake arm execute
the best reachable configuration: preshape, approach, close until contact (contacts checked
against the plan), hold, lift (grip checked), then release. Every step is printed with its
time, then the verdict -- held, dropped, or failed and why -- and the annotated picture is
written. Exit status 0 when the object was held.
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from graspd import logs
from graspd.calibration import Calibration
from graspd.config import Config, load_config
from graspd.daemon.executor import Action, Executor, Target
from graspd.daemon.methods import pick_configuration
from graspd.daemon.planning import PlanFunction, default_plan_function
from graspd.daemon.recorder import Recorder
from graspd.daemon.service import default_hand_factory
from graspd.drivers.factory import fake_facts, make_arm, make_frames
from graspd.errors import GraspdError, InputError
from graspd.fake.scene import build_world, place
from graspd.kinematics import HandModel
from graspd.plan import Configuration, Plan
from graspd.rpc.jsonrpc import RpcError
from graspd.samples import SAMPLES, get_sample

# What makes a config a demo: everything fake, the scene camera (the rest stays as loaded).
DEMO_OVERRIDES: dict[str, Any] = {"hand.fake": True, "arm.kind": "fake",
                                  "camera.source": "scene"}


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "demo", help="plan and execute a grasp on the fake hand, arm and scene",
        description="Synthetic scene, fake arm, fake hand through the real driver: plan, "
                    "execute the best reachable grasp, print each step and the verdict.")
    p.add_argument("--hand", choices=[m.value for m in HandModel], help="hand model (default: the "
                   "config's, bh8-262)")
    p.add_argument("--sample", type=sample_name, metavar="NAME",
                   help=f"bundled object (default: nut); one of {', '.join(sorted(SAMPLES))}")
    p.add_argument("--out", help="write the annotated picture here (PNG or JPEG; default "
                                 "graspd-demo-SAMPLE.png in the temporary directory)")
    p.add_argument("--config", help="start from this config (demo values override it)")
    p.add_argument("--rank", type=int, help="execute this rank instead of the best")
    p.add_argument("--speed", type=float, default=4.0,
                   help="fake hand runs this many times faster than real (default 4)")
    p.set_defaults(func=run)


def sample_name(name: str) -> str:
    """argparse type: a bundled sample's name, else a usage error that suggests one."""
    try:
        return get_sample(name).name
    except InputError as err:
        raise argparse.ArgumentTypeError(str(err).removeprefix("sample: ")) from None


def run(args: argparse.Namespace) -> int:
    overrides = dict(DEMO_OVERRIDES)
    overrides.update({"hand.model": args.hand, "scene.sample": args.sample,
                      "hand.sim.speed": args.speed})
    cfg = load_config(args.config, overrides)
    logs.setup("warning")  # the demo's own lines go to stdout; the log's warnings to stderr
    out = args.out or default_picture(cfg.scene.sample)
    return asyncio.run(demo(cfg, out=out, rank=args.rank))


def default_picture(sample: str) -> str:
    return str(Path(tempfile.gettempdir()) / f"graspd-demo-{sample}.png")


class Printer:
    """One line per event, stamped with the time since the demo started."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.step_started: dict[str, float] = {}

    def line(self, text: str) -> None:
        print(f"[{(time.monotonic() - self.t0) * 1000:7.0f} ms] {text}", flush=True)

    def executor_event(self, topic: str, p: Mapping[str, Any]) -> None:
        if topic != "action":
            return
        if p.get("event") == "step":
            self.line(f"  {p['state']:<12} {describe_step(p['state'], p.get('detail', {}))}")
            return
        for s in p.get("steps", []):
            if s["state"] == "CLOSING":
                for name, f in s["detail"].get("fingers", {}).items():
                    self.line(f"    {name}: {f['reason']} at {f['extension_mm']:.1f} mm "
                              f"(planned {f['planned_mm']:.1f}, error {f['error_mm']:+.1f} mm, "
                              f"strain {f['strain']})")


def describe_step(state: str, d: dict[str, Any]) -> str:
    if state == "PRESHAPING":
        fingers = " ".join(f"{k} {v:.1f}" for k, v in d.get("finger_deg", {}).items())
        return f"spread {d.get('spread_deg', 0):.1f} deg, inner joints {fingers} deg"
    if state == "APPROACHING":
        w = d.get("wrist", {})
        return (f"palm to ({w.get('x_mm', 0):.1f}, {w.get('y_mm', 0):.1f}) mm, "
                f"{w.get('theta_deg', 0):.1f} deg, {w.get('z_mm', 0):.0f} mm above the table")
    if state == "CLOSING":
        return "close until contact"
    if state == "HOLDING":
        return "servo the fingers where they stopped"
    if state == "LIFTING":
        return "lift and check the grip"
    if state == "RELEASING":
        return "open the hand and retract" + (" (put the object down first)"
                                              if d.get("put_down") else "")
    return ""


async def wait_done(action: Action, timeout_s: float) -> None:
    async with asyncio.timeout(timeout_s):
        while not action.done:
            await asyncio.sleep(0.01)


async def demo(cfg: Config, out: str | None = None, rank: int | None = None,
               plan_function: PlanFunction = default_plan_function) -> int:
    """Run the demo on ``cfg``; 0 when the object was held."""
    pr = Printer()
    cal = Calibration.from_config(cfg.calibration)
    world, sample = build_world(cfg.scene, cal)
    x, y = place(cfg.scene, cal)
    pr.line(f"scene: {sample.name} ({sample.description}) at ({x:.0f}, {y:.0f}) mm; camera "
            f"{cfg.scene.width_px}x{cfg.scene.height_px} px at {cal.mm_per_px:g} mm/px")
    frames = make_frames(cfg, cal, world, sample)
    hand = default_hand_factory(cfg, world)
    arm = make_arm(cfg.arm, world)
    recorder = Recorder(cfg, "demo", fake_facts(world, arm), sample.name)

    def listener(topic: str, params: Any) -> None:
        pr.executor_event(topic, params)
        recorder.on_event(topic, params)

    ex = Executor(hand, arm, cfg.executor, cfg.arm, cfg.hand,
                  preshape_clearance_mm=cfg.barrett.preshape_clearance_mm, listener=listener)
    frames.start()
    started = False  # nothing to stop or disconnect before the hand was started
    try:
        t = time.monotonic()
        frame = await frames.wait_frame()
        pr.line(f"camera: frame {frame.id} in {(time.monotonic() - t) * 1000:.0f} ms")
        t = time.monotonic()
        plan = await asyncio.to_thread(plan_function, frame.image, cfg)
        pr.line(f"plan: {summary(plan)} in {(time.monotonic() - t) * 1000:.0f} ms "
                f"({timings(plan)})")
        try:
            config = pick_configuration(plan, rank)
        except RpcError as err:
            write_picture(out, frame.image, plan, None, {}, pr)
            pr.line(f"verdict: failed: {err.message}")
            return 1
        pr.line(f"best: rank {config.rank}, {config.source} {config.index}, thumb on contact "
                f"{config.thumb}, spread {config.spread_deg:.1f} deg, extensions "
                + " ".join(f"{d:.1f}" for d in config.extensions_mm) + f" mm, Q {config.Q:.3f}")
        t = time.monotonic()
        pr.line(f"hand: initialising the {hand.model} (HI; about 20 s on a real hand) ...")
        started = True
        if not await ex.start():
            write_picture(out, frame.image, plan, config, {}, pr)
            pr.line(f"verdict: failed: {ex.reason}")
            return 1
        pr.line(f"hand: {hand.model} fake initialised in {(time.monotonic() - t) * 1000:.0f} ms")
        t = time.monotonic()
        try:
            action = ex.execute(Target(config, config.rank, frame.id))
            recorder.started(action.id, plan, config, frame.id)
        except GraspdError as err:
            write_picture(out, frame.image, plan, config, {}, pr)
            pr.line(f"verdict: failed: {err}")
            return 1
        await wait_done(action, 20 * cfg.executor.step_deadline_s)
        pr.line(f"grasp: {action.verdict} in {(time.monotonic() - t) * 1000:.0f} ms; steps "
                + ", ".join(f"{s.state.value} {s.duration_ms or 0:.0f}" for s in action.steps)
                + " ms")
        verdict, reason = action.verdict, action.reason or ex.reason
        if verdict == "held":
            lifted = [o for o in world.objects if o.z_mm > 0]
            reason = (f"{sample.name} lifted {lifted[0].z_mm:.0f} mm off the table"
                      if lifted else "the hand reports a grip")
            release = ex.release()
            await wait_done(release, 10 * cfg.executor.step_deadline_s)
            pr.line(f"release: {release.verdict} in "
                    f"{sum(s.duration_ms or 0 for s in release.steps):.0f} ms")
        write_picture(out, frame.image, plan, config, ex.last_contacts, pr)
        pr.line(f"verdict: {verdict}" + (f" ({reason})" if reason else ""))
        return 0 if verdict == "held" else 1
    finally:
        if started:
            await ex.shutdown()
        frames.stop(join_s=0.5)
        recorder.close()


def summary(plan: Plan) -> str:
    ok = sum(1 for c in plan.configurations if c.feasible and c.reachable)
    return (f"{len(plan.objects)} object(s), {len(plan.regions)} regions, {len(plan.pairs)} "
            f"pairs, {len(plan.triplets)} triplets, {len(plan.configurations)} configurations "
            f"({ok} reachable)")


def timings(plan: Plan) -> str:
    return ", ".join(f"{k} {v:.0f}" for k, v in plan.timings_ms.items() if k != "total") + " ms"


def write_picture(out: str | None, image: np.ndarray, plan: Plan, config: Configuration | None,
                  contacts: dict[str, Any], pr: Printer) -> None:
    if not out:
        return
    from graspd.draw.plan import draw_plan, measured_contacts, write_image

    measured = measured_contacts(config, contacts) if config is not None else None
    canvas = draw_plan(image, plan, executed=config, measured_mm=measured)
    try:
        write_image(Path(out), canvas)
    except InputError as err:
        raise GraspdError(f"demo: {err}") from None
    pr.line(f"picture: {out}")
