"""The page itself in headless Chromium: frame, execute -> HELD, E-stop -> ESTOP."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path
from typing import Any

import pytest
from aiohttp.test_utils import TestServer
from helpers.browser import CHROMIUM, chromium
from helpers.daemon_helpers import daemon

from graspd.view.app import ViewSettings, host_names, make_app
from graspd.view.backend import DaemonLink

pytestmark = [
    pytest.mark.skipif(CHROMIUM is None,
                       reason="no chromium on this machine (.ci/run installs Debian's chromium)"),
    pytest.mark.pty, pytest.mark.subprocess, pytest.mark.slow]

TOKEN = "browser-token"
SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "view.png"


async def test_page_shows_the_frame_executes_to_held_and_estops(tmp_path: Any) -> None:
    async with daemon("bh8-262", **{"hand.sim.speed": 5.0}) as (svc, _):
        link = DaemonLink(svc.socket)
        server = TestServer(make_app(link, ViewSettings(TOKEN, host_names("127.0.0.1"))),
                            host="127.0.0.1")
        await server.start_server()
        try:
            async with chromium() as tab:
                url = f"http://127.0.0.1:{server.port}/#token={TOKEN}"
                await tab.send("Page.navigate", url=url)
                first_ms = await tab.wait_for("window.graspd && window.graspd.firstFrameMs")
                assert await tab.js("document.getElementById('frame').naturalWidth") > 0
                await tab.wait_for("document.getElementById('state').textContent == 'IDLE'")
                await tab.js("document.getElementById('plan').click()")
                await tab.wait_for("document.querySelectorAll('#configs tbody tr').length")
                await tab.js("document.getElementById('execute').click()")
                await tab.wait_for("window.graspd.lastState == 'HELD'", 30)
                assert svc.executor.state.value == "HELD"
                await tab.wait_for("document.querySelectorAll('#timeline li').length >= 6")
                await tab.wait_for("window.graspd.frames >= 2")
                await asyncio.sleep(0.3)  # let the annotated frame of HELD paint
                if os.environ.get("GRASPD_SCREENSHOT") or not SCREENSHOT.exists():
                    await tab.screenshot(SCREENSHOT)
                await tab.js("document.getElementById('estop').click()")
                await tab.wait_for("document.getElementById('state').dataset.state == 'ESTOP'")
                assert svc.executor.state.value == "ESTOP"
                latencies = await tab.js("window.graspd.latenciesMs")
                assert not tab.console, tab.console
                print(f"\nfirst frame {first_ms:.0f} ms; state -> page latencies ms "
                      f"{[round(x, 1) for x in latencies]}")
        finally:
            await server.close()
