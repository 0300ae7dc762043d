"""Request/reply exchanges with the hand pucks over one python-can bus, with a deadline on each.

``PuckLink`` is the synchronous transport under ``bh280.CanHand``: it sends GET/SET frames built
by ``bh280_codec`` and collects the replies a request asks for. It is used from one thread at a
time (CanHand runs it on a single-worker executor), so no frame is ever read by two readers.

Receive rules (reference section 4.4 item 3, as libbarrett filters):

* only group frames FROM a hand puck (11..14) to a reply group (3, 6, 7, 8, 9) are looked at;
  the host's own frames, WAM pucks, F/T frames and the safety broadcast 0x540 are dropped;
* a reply that does not match the outstanding request (a late answer to an earlier request
  that timed out, another puck, another property) is dropped; a hand-puck frame that does not
  parse raises ProtocolError at once, whether or not it was asked for;
* before each request (not before a SET) the bus's receive queue is drained (at most
  ``max_drain`` frames), so stale frames never accumulate or pose as the next reply;
* error frames: bus-off, missing ACK, TX timeout, bus errors and transceiver errors raise
  CommunicationError; controller warnings, protocol-violation reports, lost arbitration and
  "restarted" notices are informational and dropped.

Nothing is retried: a missing reply is a HandTimeoutError after ``timeout_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import can

from graspd.errors import CommunicationError, HandFaultError, HandTimeoutError
from graspd.protocol import bh280 as codec
from graspd.protocol.bh280 import fatal_error_frame

Matcher = Callable[[codec.HandReply], int | None]  # the puck a reply answers, or None


class PuckLink:
    """GET/SET exchanges with pucks 11..14 on ``bus`` as host node ``host_id``."""

    def __init__(self, bus: can.BusABC, host_id: int = codec.HOST_LIBBARRETT,
                 timeout_s: float = 0.5, max_drain: int = 256) -> None:
        if host_id in codec.HAND_PUCKS:
            raise ValueError(f"host id {host_id} is a hand puck's id")
        self.bus = bus
        self.host_id = host_id
        self.timeout_s = timeout_s
        self.max_drain = max_drain
        self.closed = False

    # -- frames --------------------------------------------------------------------------------

    def send(self, can_id: int, data: bytes) -> None:
        """Send one frame; CommunicationError if the bus refuses it."""
        if self.closed:
            raise CommunicationError("CAN link is closed")
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        try:
            self.bus.send(msg, timeout=self.timeout_s)
        except (can.CanError, OSError, ValueError) as err:
            raise CommunicationError(f"CAN send of 0x{can_id:03X} failed: {err}") from err

    def _recv(self, timeout_s: float) -> can.Message | None:
        try:
            msg = self.bus.recv(timeout=max(0.0, timeout_s))
        except (can.CanError, OSError, ValueError) as err:
            raise CommunicationError(f"CAN receive failed: {err}") from err
        if msg is not None and msg.is_error_frame:
            what = fatal_error_frame(msg.arbitration_id)
            if what is not None:
                raise CommunicationError(
                    f"CAN error frame 0x{msg.arbitration_id:03X}: {what}")
            return None
        return msg

    def drain(self) -> int:
        """Drop frames already queued; returns how many.

        A fatal error frame raises CommunicationError and a hand-puck frame that does not
        parse raises ProtocolError, even though nobody is waiting for them.
        """
        dropped = 0
        while dropped < self.max_drain:
            msg = self._recv(0.0)
            if msg is None:
                break
            if not msg.is_extended_id and codec.is_hand_reply_id(msg.arbitration_id):
                codec.decode_hand_reply(msg.arbitration_id, bytes(msg.data))
            dropped += 1
        return dropped

    def to_puck(self, puck: int) -> int:
        return codec.node_id(puck, self.host_id)

    def to_hand(self) -> int:
        return codec.group_id(codec.Group.HAND, self.host_id)

    # -- exchanges -----------------------------------------------------------------------------

    def set(self, can_id: int, prop_id: int, value: int, wide: bool) -> None:
        """Write a property (pucks never answer a SET). No drain first: a stale or bad frame
        must not keep a SET (a stop) off the bus; the next request's drain looks at it."""
        self.send(can_id, codec.encode_set(prop_id, value, wide))

    def request(self, can_id: int, payload: bytes, match: Matcher, pucks: Iterable[int],
                timeout_s: float | None = None) -> dict[int, codec.HandReply]:
        """Send ``payload`` and collect one matching reply from each puck in ``pucks``."""
        wanted = set(pucks)
        timeout = self.timeout_s if timeout_s is None else timeout_s
        self.drain()
        self.send(can_id, payload)
        deadline = time.monotonic() + timeout
        got: dict[int, codec.HandReply] = {}
        while wanted - got.keys():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                missing = ", ".join(str(p) for p in sorted(wanted - got.keys()))
                raise HandTimeoutError(
                    f"no reply from puck {missing} to 0x{can_id:03X} [{payload.hex(' ')}] "
                    f"within {timeout * 1000:.0f} ms")
            msg = self._recv(remaining)
            if msg is None or msg.is_extended_id or not codec.is_hand_reply_id(msg.arbitration_id):
                continue
            reply = codec.decode_hand_reply(msg.arbitration_id, bytes(msg.data))
            puck = match(reply)
            if puck is not None and puck in wanted:
                got[puck] = reply
        return got

    def get(self, puck: int, prop_id: int, timeout_s: float | None = None) -> int:
        """GET one property of one puck (reply on group 6)."""
        reply = self.request(self.to_puck(puck), codec.encode_get(prop_id),
                             _property_matcher(prop_id), (puck,), timeout_s)[puck]
        assert isinstance(reply, codec.PropertyReply)
        return reply.value

    def try_get(self, puck: int, prop_id: int, timeout_s: float) -> int | None:
        """Like ``get`` but None when the puck stays silent (wake-up and discovery probes)."""
        try:
            return self.get(puck, prop_id, timeout_s)
        except HandTimeoutError:
            return None

    def group_get(self, prop_id: int, pucks: Iterable[int] = codec.HAND_PUCKS,
                  timeout_s: float | None = None) -> dict[int, int]:
        """GET to the hand group 0x405: one group-6 reply per puck."""
        replies = self.request(self.to_hand(), codec.encode_get(prop_id),
                               _property_matcher(prop_id), pucks, timeout_s)
        return {p: r.value for p, r in replies.items() if isinstance(r, codec.PropertyReply)}

    def get_position(self, puck: int, prop_id: int) -> codec.PositionReply:
        """GET P of one puck: the packed group-3 reply."""
        reply = self.request(self.to_puck(puck), codec.encode_get(prop_id),
                             _position_matcher, (puck,))[puck]
        assert isinstance(reply, codec.PositionReply)
        return reply

    def group_positions(self, prop_id: int, pucks: Iterable[int] = codec.HAND_PUCKS
                        ) -> dict[int, codec.PositionReply]:
        """GET P to the hand group: four packed group-3 replies."""
        replies = self.request(self.to_hand(), codec.encode_get(prop_id), _position_matcher,
                               pucks)
        return {p: r for p, r in replies.items() if isinstance(r, codec.PositionReply)}

    def close(self) -> None:
        """Shut the bus down (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            self.bus.shutdown()
        except (can.CanError, OSError) as err:
            raise CommunicationError(f"CAN shutdown failed: {err}") from err


def _property_matcher(prop_id: int) -> Matcher:
    def match(reply: codec.HandReply) -> int | None:
        if isinstance(reply, codec.PropertyReply) and reply.prop_id == prop_id:
            return reply.puck
        return None
    return match


def _position_matcher(reply: codec.HandReply) -> int | None:
    return reply.puck if isinstance(reply, codec.PositionReply) else None


CHECKED_PROPERTIES = ("HOLD", "CMD", "MODE", "P", "T", "SG")


def check_ids(tables: dict[int, codec.PropertyTable],
              names: Iterable[str] = CHECKED_PROPERTIES) -> None:
    """libbarrett's check that ``names`` exist with the same id on every puck.

    Raises HandFaultError naming the first property that differs or is missing.
    """
    for name in names:
        ids = {p: t.ids.get(name) for p, t in sorted(tables.items())}
        if None in ids.values() or len(set(ids.values())) != 1:
            raise HandFaultError(f"property {name} has different ids on the pucks: {ids}")
