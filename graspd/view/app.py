"""``graspd view``: one live page of the daemon, served by aiohttp.

aiohttp, not starlette + uvicorn: one maintained asyncio library that is the HTTP server, the
server-sent-events stream (a plain ``StreamResponse``) and the test client, with nothing else to
install or configure; the view is a few routes, not an ASGI application.

Routes (all JSON unless said)::

    GET  /                  the page (static/index.html; view.js, view.css under /static/)
    GET  /api/status        the daemon's ``status`` (and whether the view reaches it)
    GET  /api/plan          the latest plan (``plan`` with fresh=false), 404 before any
    GET  /api/frame         the latest frame as an image (?annotate=1 draws the plan on it);
                            ``X-Frame-Id`` / ``X-Frame-Time`` headers
    GET  /api/hand          one hand reading (``hand.state``)
    GET  /events            server-sent events: link, status, state, plan, action, hand, frame
    POST /api/plan          plan now
    POST /api/execute       {"rank": N}  (token)
    POST /api/open | /api/reset          (token)
    POST /api/stop | /api/estop          (no token: anyone may stop the hand)

Access rules are in :mod:`graspd.view.access`. A refused request is a JSON ``{"error",
"code"}`` with 403 (origin, token, not an operator), 409 (the daemon refused it now), 503 (the
daemon is not reachable) or 400 (bad input).
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import time
from dataclasses import dataclass
from importlib import resources
from typing import Any

from aiohttp import web

from graspd import __version__, logs
from graspd.rpc.client import DaemonUnavailable, RemoteError
from graspd.rpc.jsonrpc import Code
from graspd.view.access import TOKEN_HEADER, same_origin, token_ok
from graspd.view.backend import DaemonLink

log = logs.get("view")

MOTION = frozenset({"execute", "open", "reset"})
ANYONE = frozenset({"stop", "estop", "plan"})
STATIC = {"view.js": "text/javascript", "view.css": "text/css"}
SSE_KEEPALIVE_S = 15.0
CLOSE = "_close"  # tells the event streams that the server is shutting down
MAX_STREAMS = 32  # event streams at once (each has its bounded queue); more get 503
FORBIDDEN_CODES = {int(Code.NOT_PERMITTED)}


@dataclass(frozen=True)
class ViewSettings:
    token: str
    host_names: frozenset[str]  # names the Host header may carry (against DNS rebinding)


LINK_KEY = web.AppKey("link", DaemonLink)
SETTINGS_KEY = web.AppKey("settings", ViewSettings)


def host_names(host: str) -> frozenset[str]:
    """The bound address, and on loopback its usual names too."""
    loopback = {"127.0.0.1", "localhost", "[::1]"}
    name = f"[{host}]" if ":" in host else host
    return frozenset(loopback | {name} if name in loopback else {name})


def host_allowed(request: web.Request, names: frozenset[str]) -> bool:
    sock = request.transport.get_extra_info("sockname") if request.transport else None
    port = sock[1] if isinstance(sock, tuple) and len(sock) >= 2 else None
    host = request.host.lower()
    return any(host == f"{n}:{port}" or (port == 80 and host == n) for n in names)


def _static(name: str) -> bytes:
    return resources.files("graspd.view").joinpath("static", name).read_bytes()


def _error(status: int, message: str, code: int | None = None) -> web.Response:
    return web.json_response({"error": message, "code": code}, status=status)


def _remote(err: RemoteError) -> web.Response:
    if err.code in FORBIDDEN_CODES:
        return _error(403, err.message, err.code)
    if err.code in (Code.INVALID_PARAMS, Code.METHOD_NOT_FOUND):
        return _error(400, err.message, err.code)
    if err.code == Code.TIMEOUT:
        return _error(504, err.message, err.code)
    return _error(409, err.message, err.code)


@web.middleware
async def guard(request: web.Request, handler: Any) -> web.StreamResponse:
    """Host allow-list on every request, same origin on every POST, JSON errors."""
    settings = request.app[SETTINGS_KEY]
    if not host_allowed(request, settings.host_names):
        return _error(403, f"host {request.host!r} is not served here")
    if request.method == "POST" and not same_origin(
            request.host, request.scheme, request.headers.get("Origin"),
            request.headers.get("Referer"), request.headers.get("Sec-Fetch-Site")):
        return _error(403, "cross-origin request refused")
    try:
        return await handler(request)
    except DaemonUnavailable as err:
        return _error(503, str(err))
    except RemoteError as err:
        return _remote(err)


async def page(request: web.Request) -> web.Response:
    html = _static("index.html").decode().replace("{{version}}", __version__)
    return web.Response(text=html, content_type="text/html", headers={
        "Cache-Control": "no-store", "X-Frame-Options": "DENY",
        "Content-Security-Policy": "default-src 'self'; img-src 'self' blob:; "
                                   "frame-ancestors 'none'"})


async def static(request: web.Request) -> web.Response:
    name = request.match_info["name"]
    if name not in STATIC:
        raise web.HTTPNotFound()
    return web.Response(body=_static(name), content_type=STATIC[name],
                        headers={"Cache-Control": "no-cache"})


async def status(request: web.Request) -> web.Response:
    link = request.app[LINK_KEY]
    s = await link.call("status")
    return web.json_response({"connected": True, "topics": link.subscribed, "status": s})


async def latest_plan(request: web.Request) -> web.Response:
    link = request.app[LINK_KEY]
    s = await link.call("status")
    if s.get("plan") is None:
        return _error(404, "no plan yet", int(Code.NO_PLAN))
    return web.json_response(await link.call("plan", {"fresh": False}))


async def frame(request: web.Request) -> web.Response:
    link = request.app[LINK_KEY]
    annotate = request.query.get("annotate", "1") not in ("0", "false", "no")
    r = await link.call("frame", {"annotate": annotate})
    body = base64.b64decode(r["data"])
    return web.Response(body=body, content_type=f"image/{r['format']}", headers={
        "Cache-Control": "no-store", "X-Frame-Id": str(r["frame_id"]),
        "X-Frame-Time": str(r["frame_time"])})


async def hand(request: web.Request) -> web.Response:
    return web.json_response(await request.app[LINK_KEY].call("hand.state"))


async def events(request: web.Request) -> web.StreamResponse:
    """Server-sent events: one ``event: NAME`` / ``data: JSON`` per notification."""
    link = request.app[LINK_KEY]
    if len(link.listeners) >= MAX_STREAMS:
        return _error(503, f"too many event streams ({MAX_STREAMS}); close another page")
    resp = web.StreamResponse(headers={"Content-Type": "text/event-stream",
                                       "Cache-Control": "no-store", "X-Accel-Buffering": "no"})
    await resp.prepare(request)
    lst = link.listen()
    try:
        first: dict[str, Any] = {"connected": link.client is not None, "error": link.error,
                                 "hello": link.hello, "topics": link.subscribed}
        await _send(resp, "link", first)
        if link.status is not None and link.client is not None:
            with contextlib.suppress(DaemonUnavailable, RemoteError):
                await _send(resp, "status", await link.call("status"))
        while True:
            try:
                event, params = await lst.get(SSE_KEEPALIVE_S)
            except TimeoutError:
                await resp.write(b": keep-alive\n\n")
                continue
            if event == CLOSE:
                break
            await _send(resp, event, params)
    except (ConnectionResetError, asyncio.CancelledError):
        pass
    finally:
        link.unlisten(lst)
    return resp


async def _send(resp: web.StreamResponse, event: str, params: dict[str, Any]) -> None:
    data = json.dumps({**params, "_sent": time.time()}, separators=(",", ":"))
    await resp.write(f"event: {event}\ndata: {data}\n\n".encode())


async def command(request: web.Request) -> web.Response:
    name = request.match_info["name"]
    if name not in MOTION | ANYONE:
        raise web.HTTPNotFound()
    settings = request.app[SETTINGS_KEY]
    if name in MOTION and not token_ok(settings.token, request.headers.get(TOKEN_HEADER)):
        return _error(403, f"{name} needs the operator token (view.token_file)",
                      int(Code.NOT_PERMITTED))
    params: dict[str, Any] = {}
    if request.can_read_body:
        try:
            body = await request.json()
        except ValueError:
            return _error(400, "the body is not JSON")
        if not isinstance(body, dict):
            return _error(400, "the body must be a JSON object")
        params = body
    if name == "execute":
        rank = params.get("rank")
        if rank is not None and (not isinstance(rank, int) or isinstance(rank, bool)):
            return _error(400, "rank must be an integer")
        params = {} if rank is None else {"rank": rank}
    elif name == "plan":
        params = {"fresh": True}
    else:
        params = {}
    log.info("command", command=name, remote=request.remote)
    return web.json_response(await request.app[LINK_KEY].call(name, params))


def make_app(link: DaemonLink, settings: ViewSettings) -> web.Application:
    app = web.Application(middlewares=[guard], client_max_size=64 * 1024)
    app[LINK_KEY] = link
    app[SETTINGS_KEY] = settings
    app.router.add_get("/", page)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/api/status", status)
    app.router.add_get("/api/plan", latest_plan)
    app.router.add_get("/api/frame", frame)
    app.router.add_get("/api/hand", hand)
    app.router.add_get("/events", events)
    app.router.add_post("/api/{name}", command)

    async def lifecycle(app: web.Application) -> Any:
        link.start()
        yield
        await link.close()

    async def end_streams(app: web.Application) -> None:
        link.publish(CLOSE, {})  # an open event stream would hold the shutdown for a minute

    app.cleanup_ctx.append(lifecycle)
    app.on_shutdown.append(end_streams)
    return app
