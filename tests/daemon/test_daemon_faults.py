"""Faults during a grasp through the whole daemon, the real BH8-262 driver and the fake hand.

The fake is made to drop the reply to the close command ('C'), or to overheat while the arm
lifts; the FAULT reason must name the command and the device (not a step deadline) and the
motors must be stopped.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from helpers.daemon_helpers import action_notes, daemon, rig_of, wait_state

from graspd.fake.faults import ExchangeFaults, FaultPlan

pytestmark = pytest.mark.pty


async def test_a_dropped_close_reply_faults_naming_the_command_and_the_port() -> None:
    async with daemon("bh8-262", **{"hand.close_deadline_s": 1.0}) as (svc, c):
        fake: Any = rig_of(svc).fake
        dropped_at: list[float] = []
        execute, deliver = fake._execute, fake._deliver
        last: list[bytes] = [b""]

        def remember(line: bytes, faults: ExchangeFaults) -> bytes:
            last[0] = line
            return bytes(execute(line, faults))

        def drop_close(reply: bytes, faults: ExchangeFaults) -> None:
            if last[0].endswith(b"C") and not dropped_at:
                dropped_at.append(time.monotonic())
                faults = ExchangeFaults(drop=True)
            deliver(reply, faults)

        fake._execute, fake._deliver = remember, drop_close
        await c.call("plan")
        await c.call("subscribe", {"topics": ["state"]})
        started = await c.call("execute", {})
        fault = await wait_state(c, "FAULT")
        took_s = time.monotonic() - dropped_at[0]
        assert fault["reason"] == (f"CLOSING: BH8-262 on {fake.path}: no reply to '123C' "
                                   "(close) within 1.00 s")
        notes = await action_notes(c, started["action"])
        assert notes[-1]["verdict"] == "failed"
        assert rig_of(svc).sim.all_stopped()
        print(f"dropped close reply -> FAULT in {took_s:.3f} s (hand.close_deadline_s = 1.0)")


async def test_an_overheating_bh8_262_faults_instead_of_ending_held() -> None:
    async with daemon("bh8-262", **{"arm.speed_mm_s": 100.0}) as (svc, c):
        await c.call("plan")
        await c.call("subscribe", {"topics": ["state"]})
        started = await c.call("execute", {})
        await wait_state(c, "LIFTING")
        rig_of(svc).sim.force_overtemp()
        fault = await wait_state(c, "FAULT")
        assert fault["reason"].startswith("LIFTING: bh8-262: over temperature, ")
        assert fault["reason"].endswith(" C (hand.max_temp_c = 65 C)")
        notes = await action_notes(c, started["action"])
        assert notes[-1]["verdict"] == "failed"
        assert rig_of(svc).sim.all_stopped()


async def test_a_reply_delayed_by_a_timed_fault_is_caught_by_the_idle_health_check() -> None:
    # The late reply still holds the line at exit, so the final stop fails too: exit 1.
    async with daemon("bh8-262", exit_code=1) as (svc, c):
        rig = rig_of(svc)
        fake: Any = rig.fake
        await c.call("subscribe", {"topics": ["state"]})
        # Aimed by simulated time (no exchange counting): 2 s of sim time from now.
        in_2_s = rig.sim.clock_s() - fake._fault_clock.t0_s + 2.0
        fake.faults = FaultPlan.parse(f"delay_ms=5000@{in_2_s:.3f}s")
        fault = await wait_state(c, "FAULT")
        assert fault["reason"] == (f"hand lost while IDLE: BH8-262 on {fake.path}: no reply to "
                                   "'PGET TEMP' within 0.50 s")
