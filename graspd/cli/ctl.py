"""``graspctl``: the operator's client of the control socket.

::

    graspctl [--socket PATH | --config F] [--timeout S] COMMAND
      status [--json]            state, hand, camera, latest plan, last action
      watch [--json]             live state, plan and action notifications (Ctrl-C ends)
      plan [--json] [--object N | --near X Y] [--cached]
      execute [N] [--no-wait]    grasp with the configuration of rank N (default: the best)
      open                       release: put the object down, open, retract
      stop | estop | reset
      get NAME [--motor M]       read a hand property;  set NAME VALUE [--motor M]
      hand [--json]              one reading: joint angles, strain, temperature
      frame OUT [--annotate]     save the latest frame (.jpg or .png), the plan drawn on it
      raw JSON                   send one request object, print the reply

Exit status: 0 done (for ``execute``: the object is held), 1 refused or failed (one line on
stderr says why), 2 bad usage, 3 the daemon is not running or not reachable.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

from graspd import __version__
from graspd.cli import helptext, pipes
from graspd.config import Config, load_config
from graspd.daemon.wire import ActionDone, PlanResult, Status
from graspd.errors import GraspdError
from graspd.rpc.client import DaemonUnavailable, RemoteError, RpcClient
from graspd.rpc.jsonrpc import Code, Notification

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_UNAVAILABLE = 0, 1, 2, 3


def code_name(code: int) -> str:
    try:
        return Code(code).name
    except ValueError:
        return str(code)


def default_socket(config: str | None) -> str:
    """--config's socket, else $GRASPD_SOCKET, else the built-in default."""
    if config:
        cfg: Config = load_config(config)
        return os.path.expandvars(os.path.expanduser(cfg.daemon.socket))
    env = os.environ.get("GRASPD_SOCKET")
    if env:
        return env
    return os.path.expanduser(Config().daemon.socket)


# -- formatting -------------------------------------------------------------------------------

def format_status(s: Status) -> str:
    lines = [f"state:   {s['state']}" + (f" ({s['reason']})" if s.get("reason") else "")]
    lines.append(f"hand:    {s.get('hand')}{' (fake)' if s.get('fake') else ''}")
    cam = s.get("camera") or {}
    cam_line = f"camera:  {cam.get('source')}, {cam.get('frames', 0)} frames"
    if cam.get("age_s") is not None:
        cam_line += f", latest {cam['age_s']:.1f} s ago"
    if cam.get("fault"):
        cam_line += f"; FAULT: {cam['fault']}"
    lines.append(cam_line)
    plan = s.get("plan")
    if plan:
        best = plan.get("best")
        lines.append(
            f"plan:    frame {plan['frame_id']}, {plan['age_s']:.1f} s old, "
            f"{plan['configurations']} configurations ({plan['reachable']} reachable)"
            + (f", best rank {best['rank']} on object {best['object']} (Q {best['Q']:.3f})"
               if best else ""))
    else:
        lines.append("plan:    none yet")
    action = s.get("action")
    if action:
        what = action.get("verdict") or "running"
        lines.append(f"action:  #{action['action']} {action['kind']}"
                     + (f" rank {action['rank']}" if action.get("rank") is not None else "")
                     + f": {what}" + (f" ({action['reason']})" if action.get("reason") else ""))
    return "\n".join(lines)


def format_plan(result: PlanResult, limit: int = 10) -> str:
    plan = result["plan"]
    configs = plan.get("configurations", [])
    head = (f"frame {result['frame_id']} ({result['age_s']:.1f} s old, planned in "
            f"{result['compute_ms']:.0f} ms): {len(plan.get('objects', []))} objects, "
            f"{len(plan.get('pairs', []))} pairs, {len(plan.get('triplets', []))} triplets, "
            f"{len(configs)} configurations")
    lines = [head]
    for c in configs[:limit]:
        w = c["wrist"]
        ext = " ".join(f"{d:.1f}" for d in c["extensions_mm"])
        lines.append(
            f"  rank {c['rank']:>2}  object {c['object']}  {c['source']:<7}  spread "
            f"{c['spread_deg']:6.1f} deg  ext {ext} mm  wrist ({w['x_mm']:.1f}, {w['y_mm']:.1f})"
            f" mm {w['theta_deg']:.1f} deg  Q {c['quality']['Q']:.3f}"
            f"  {'reachable' if c['reachable'] else 'unreachable'}")
    if len(configs) > limit:
        lines.append(f"  ... {len(configs) - limit} more (--json shows all)")
    if not configs and plan.get("rejections"):
        for stage, reasons in plan["rejections"].items():
            lines.append(f"  {stage}: " + ", ".join(f"{k} {v}" for k, v in reasons.items()))
    return "\n".join(lines)


def format_event(n: Notification) -> str:
    method, p = n.get("method"), n.get("params", {})
    stamp = time.strftime("%H:%M:%S")
    if method == "state":
        extra = f" ({p['reason']})" if p.get("reason") else ""
        cam = f" camera fault: {p['camera']}" if p.get("camera") else ""
        return f"{stamp} state {p.get('previous') or '-'} -> {p.get('state')}{extra}{cam}"
    if method == "action":
        if p.get("event") == "done":
            return (f"{stamp} action #{p.get('action')} done: {p.get('verdict')}"
                    + (f" ({p['reason']})" if p.get("reason") else "")
                    + f" after {p.get('t_ms', 0):.0f} ms")
        return f"{stamp} action #{p.get('action')} {p.get('state')} at {p.get('t_ms', 0):.0f} ms"
    if method == "plan":
        best = p.get("best")
        return (f"{stamp} plan frame {p.get('frame_id')}: {p.get('configurations')} "
                f"configurations, {p.get('reachable')} reachable"
                + (f", best rank {best['rank']}" if best else ""))
    return f"{stamp} {method} {json.dumps(p)}"


def format_hand(h: dict[str, Any]) -> str:
    pos, strain = h.get("positions_deg") or {}, h.get("strain") or {}
    lines = [f"{'(stale: ' + str(h.get('why')) + ') ' if h.get('stale') else ''}"
             f"state {h.get('state')}, temperature "
             + ", ".join(f"{k} {v:.1f} C" for k, v in (h.get("temperature_c") or {}).items())]
    for m in ("F1", "F2", "F3", "SPREAD"):
        if m in pos:
            lines.append(f"  {m:<6} {pos[m]:7.2f} deg" + (f"  strain {strain[m]:5d} of "
                                                         f"{h.get('strain_full_scale')}"
                                                         if m in strain else ""))
    return "\n".join(lines)


def format_steps(done: ActionDone) -> str:
    lines = []
    for s in done.get("steps", []):
        dur = s.get("duration_ms")
        lines.append(f"  {s['state']:<12} {'' if dur is None else f'{dur:8.0f} ms'}")
    return "\n".join(lines)


# -- commands ---------------------------------------------------------------------------------

async def follow_action(client: RpcClient, action: int, timeout_s: float,
                        quiet: bool = False) -> ActionDone:
    """Print an action's progress until it is done; its final notification."""
    end = time.monotonic() + timeout_s
    while True:
        n = await client.notification(max(0.1, end - time.monotonic()))
        p = n.get("params", {})
        if n.get("method") != "action" or p.get("action") != action:
            continue
        if not quiet:
            print(format_event(n), flush=True)
        if p.get("event") == "done":
            return cast(ActionDone, p)


async def run_command(args: argparse.Namespace) -> int:
    client = await RpcClient.connect(args.socket, timeout_s=min(args.timeout, 5.0))
    try:
        return await _dispatch(client, args)
    finally:
        await client.close()


async def _dispatch(client: RpcClient, args: argparse.Namespace) -> int:
    cmd, t = args.command, args.timeout
    if cmd == "status":
        s = await client.call("status", timeout_s=t)
        print(json.dumps(s, indent=2) if args.json else format_status(s))
        return EXIT_OK
    if cmd == "watch":
        await client.call("subscribe", {"topics": ["state", "plan", "action"]}, timeout_s=t)
        print(f"watching {args.socket} (state {client.hello.get('state')}); Ctrl-C ends",
              flush=True)
        while True:
            n = await client.notification()
            print(json.dumps(n) if args.json else format_event(n), flush=True)
    if cmd == "plan":
        params: dict[str, Any] = {}
        if args.object is not None:
            params["object"] = args.object
        if args.near is not None:
            params["near_px"] = list(args.near)
        if args.cached:
            params["fresh"] = False
        r = await client.call("plan", params, timeout_s=t)
        print(json.dumps(r["plan"], indent=2) if args.json else format_plan(r))
        return EXIT_OK
    if cmd in ("execute", "open"):
        params = {} if cmd == "open" or args.rank is None else {"rank": args.rank}
        r = await client.call(cmd, params, timeout_s=t)
        label = (f"rank {r['rank']} on object {r['object']} (frame {r['frame_id']})"
                 if cmd == "execute" else "release")
        print(f"action #{r['action']} started: {label}", flush=True)
        if cmd == "execute" and args.no_wait:
            return EXIT_OK
        done = await follow_action(client, r["action"], t)
        print(format_steps(done))
        ok = done.get("verdict") in ("held", "released")
        print(f"verdict: {done.get('verdict')}" + (f" ({done['reason']})" if done.get("reason")
                                                   else ""))
        return EXIT_OK if ok else EXIT_FAILED
    if cmd == "history":
        from graspd.cli.commands.history import render_rows, render_summary

        r = await client.call("history", {"last": args.last}, timeout_s=t)
        if args.json:
            print(json.dumps(r, indent=2))
        else:
            print(render_summary(r["summary"]))
            if r["rows"]:
                print()
                print(render_rows(r["rows"]))
        return EXIT_OK
    if cmd in ("stop", "estop", "reset"):
        if cmd == "reset":
            print("reset: re-initialising the hand (about 20 s on a real BH8-262) ...",
                  flush=True)
        r = await client.call(cmd, timeout_s=t)
        print(f"{cmd}: state {r['state']}" + (f" ({r['reason']})" if r.get("reason") else ""))
        return EXIT_OK if cmd != "reset" or r["state"] == "IDLE" else EXIT_FAILED
    if cmd == "get":
        r = await client.call("hand.get", {"name": args.name, "motor": args.motor}, timeout_s=t)
        print(r["value"])
        return EXIT_OK
    if cmd == "set":
        await client.call("hand.set", {"name": args.name, "motor": args.motor,
                                       "value": args.value}, timeout_s=t)
        return EXIT_OK
    if cmd == "hand":
        h = await client.call("hand.state", timeout_s=t)
        print(json.dumps(h, indent=2) if args.json else format_hand(h))
        return EXIT_OK
    if cmd == "frame":
        fmt = "png" if args.out.lower().endswith(".png") else "jpeg"
        r = await client.call("frame", {"annotate": args.annotate, "format": fmt}, timeout_s=t)
        try:
            Path(args.out).write_bytes(base64.b64decode(r["data"]))
        except OSError as err:
            raise GraspdError(f"frame: cannot write {args.out}: {err.strerror or err}") \
                from None
        print(f"wrote {args.out}: frame {r['frame_id']}, {r['width']}x{r['height']}"
              + (f", plan of frame {r['plan_frame_id']}" if r["annotated"] else ""))
        return EXIT_OK
    if cmd == "raw":
        try:
            req = json.loads(args.json_request)
        except ValueError as err:
            raise GraspdError(f"raw: not JSON: {err}") from None
        if not isinstance(req, dict) or "method" not in req:
            raise GraspdError('raw: expected an object with a "method"')
        r = await client.call(str(req["method"]), req.get("params"), timeout_s=t)
        print(json.dumps(r, indent=2))
        return EXIT_OK
    raise GraspdError(f"unknown command {cmd}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="graspctl", description="Control a running graspd over its control socket "
                                     "(docs/socket-protocol.md).",
        epilog=helptext.CTL, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"graspctl {__version__}")
    p.add_argument("--socket", help="control socket (default: $GRASPD_SOCKET, or --config's, "
                                    "or /run/graspd/graspd.sock)")
    p.add_argument("--config", help="read the socket path from this graspd config")
    p.add_argument("--timeout", type=float, default=60.0,
                   help="seconds to wait for a reply or an action (default 60)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    s = sub.add_parser("status", help="daemon state")
    s.add_argument("--json", action="store_true")
    s = sub.add_parser("watch", help="live state, plan and action notifications")
    s.add_argument("--json", action="store_true")
    s = sub.add_parser("plan", help="plan (summary or --json)")
    s.add_argument("--json", action="store_true")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--object", type=int, help="only this object's grasps")
    g.add_argument("--near", type=float, nargs=2, metavar=("X", "Y"),
                   help="only the object at or nearest this pixel")
    s.add_argument("--cached", action="store_true", help="the latest plan, not a new one")
    s = sub.add_parser("execute", help="grasp with configuration of rank N")
    s.add_argument("rank", type=int, nargs="?", help="rank (default: the best reachable)")
    s.add_argument("--no-wait", action="store_true", help="return once started")
    sub.add_parser("open", help="release the object and open the hand")
    sub.add_parser("stop", help="stop the hand and the arm")
    sub.add_parser("estop", help="stop at once and latch until reset")
    sub.add_parser("reset", help="leave FAULT or ESTOP (re-initialises the hand)")
    s = sub.add_parser("get", help="read a hand property")
    s.add_argument("name")
    s.add_argument("--motor", type=int, choices=(1, 2, 3, 4))
    s = sub.add_parser("set", help="write a hand property")
    s.add_argument("name")
    s.add_argument("value", type=int)
    s.add_argument("--motor", type=int, choices=(1, 2, 3, 4))
    s = sub.add_parser("hand", help="one hand reading: joint angles, strain, temperature")
    s.add_argument("--json", action="store_true")
    s = sub.add_parser("frame", help="save the latest camera frame")
    s.add_argument("out", metavar="OUT", help="file to write (.png lossless, else JPEG)")
    s.add_argument("--annotate", action="store_true", help="draw the latest plan on it")
    s = sub.add_parser("history", help="the daemon's execution log: summary, last rows")
    s.add_argument("--last", type=int, default=10, help="rows to list (default 10)")
    s.add_argument("--json", action="store_true")
    s = sub.add_parser("raw", help="send one request object")
    s.add_argument("json_request", metavar="JSON")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if not args.socket:
            args.socket = default_socket(args.config)
        return asyncio.run(run_command(args))
    except DaemonUnavailable as err:
        print(f"graspctl: {err}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    except RemoteError as err:
        print(f"graspctl: {args.command} refused ({code_name(err.code)}): {err.message}",
              file=sys.stderr)
        return EXIT_FAILED
    except GraspdError as err:
        print(f"graspctl: error: {err}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return pipes.stdout_closed()


if __name__ == "__main__":
    sys.exit(main())
