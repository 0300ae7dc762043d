"""The fake pucks against a client written from reference/barrett-protocol.md alone, talking
the way libbarrett and Barrett's pyHand do: raw python-can frames, hand-built bytes and
hand-decoded replies (no graspd codec on the client side)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import can
import pytest

from graspd.fake.bh280 import VirtualFake
from graspd.fake.clock import ScaledClock
from graspd.fake.hand_sim import HandSim

WAKE_S = 0.05
# property ids (reference section 2.5) and values (2.6)
VERS, ROLE, STAT, MODE, LOCK, TEMP, THERM, SG, CMD, T, P, M, CTS, PIDX, HOLD, TSTOP, TACT = (
    0, 1, 5, 8, 8, 9, 20, 25, 29, 42, 48, 58, 68, 70, 77, 78, 106)
CMD_HI, CMD_T = 13, 21
HAND = (11, 12, 13, 14)


def get_msg(to: int, prop: int, host: int = 0) -> can.Message:
    return can.Message(arbitration_id=(host << 5) | to, data=[prop], is_extended_id=False)


def set_msg(to: int, prop: int, value: int, host: int = 0, wide: bool = False) -> can.Message:
    n = 4 if wide else 2
    data = [0x80 | prop, 0] + [(value >> (8 * i)) & 0xFF for i in range(n)]
    return can.Message(arbitration_id=(host << 5) | to, data=data, is_extended_id=False)


def group(g: int, host: int = 0) -> int:
    return 0x400 | (host << 5) | g


def value_of(data: bytes | bytearray) -> int:
    """libbarrett's reading of a reply: little-endian, sign-extended from its last byte."""
    v = int.from_bytes(data[2:], "little")
    return v - (1 << (8 * (len(data) - 2))) if data[-1] & 0x80 else v


def position_of(data: bytes | bytearray) -> int:
    """22-bit packed position, most significant byte first, bit 21 the sign."""
    v = ((data[0] & 0x3F) << 16) | (data[1] << 8) | data[2]
    return v - (1 << 22) if v & (1 << 21) else v


class Client:
    """A bus, and the two ways hosts read: blocking (libbarrett) and pyHand's get_16."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.late = 0  # pyHand-style reads that found the queue still empty after 2 ms

    def recv_all(self, n: int, timeout_s: float = 0.5) -> list[can.Message]:
        out: list[can.Message] = []
        end = time.monotonic() + timeout_s
        while len(out) < n and time.monotonic() < end:
            msg = self.bus.recv(timeout=end - time.monotonic())
            if msg is not None:
                out.append(msg)
        return out

    def get(self, puck: int, prop: int, host: int = 0) -> int:
        self.bus.send(get_msg(puck, prop, host))
        (msg,) = self.recv_all(1)
        assert msg.arbitration_id == 0x400 | (puck << 5) | 6
        assert msg.data[0] == 0x80 | prop and msg.data[1] == 0
        return value_of(msg.data)

    def get_16(self, puck: int, prop: int) -> int:
        """pyHand: write the GET, sleep 2 ms, take the next frame in the queue; it must be the
        reply. (pyHand's read is non-blocking and treats an empty queue as an error; here a
        late reply, possible on a loaded test machine, is waited for and counted, so the test
        checks what arrives, not how fast: the latency is measured separately.)"""
        self.bus.send(get_msg(puck, prop))
        time.sleep(0.002)
        msg = self.bus.recv(timeout=0)
        if msg is None:
            self.late += 1
            msg = self.bus.recv(timeout=0.5)
        assert msg is not None, "no reply to the GET"
        assert msg.arbitration_id == 0x400 | (puck << 5) | 6 and msg.data[0] == 0x80 | prop
        return int.from_bytes(msg.data[2:4], "little")  # pyHand decodes unsigned

    def group_get(self, prop: int, host: int = 0) -> dict[int, bytes]:
        self.bus.send(can.Message(arbitration_id=group(5, host), data=[prop],
                                  is_extended_id=False))
        return {(m.arbitration_id >> 5) & 0x1F: bytes(m.data) for m in self.recv_all(4)}

    def quiet(self, timeout_s: float = 0.05) -> bool:
        return self.bus.recv(timeout=timeout_s) is None


class PausableClock:
    """Simulated time at ``speed`` x real time that a test can hold still (a move in progress
    stays in progress however slowly the test's frames travel)."""

    def __init__(self, speed: float) -> None:
        self.speed = speed
        self._lock = threading.Lock()
        self._base = 0.0
        self._since: float | None = time.monotonic()

    def __call__(self) -> float:
        with self._lock:
            return self._now()

    def _now(self) -> float:
        if self._since is None:
            return self._base
        return self._base + (time.monotonic() - self._since) * self.speed

    def pause(self) -> None:
        with self._lock:
            self._base, self._since = self._now(), None

    def resume(self) -> None:
        with self._lock:
            self._since = time.monotonic()


@pytest.fixture
def clock() -> PausableClock:
    return PausableClock(10.0)


@pytest.fixture
def fake(clock: PausableClock) -> Iterator[tuple[VirtualFake, HandSim]]:
    sim = HandSim("bh8-280", clock=clock)
    f = VirtualFake(sim, wake_time_s=WAKE_S)
    yield f, sim
    f.close()


@pytest.fixture
def client(fake: tuple[VirtualFake, HandSim]) -> Iterator[Client]:
    bus = fake[0].open_bus()
    yield Client(bus)
    bus.shutdown()


def wait_awake(client: Client, timeout_s: float = 10.0) -> list[int]:
    """After SET STAT 2: the pucks are silent for WAKE_S, then GET STAT of each until it is
    answered (a GET while the transceiver restarts gets no reply). Returns the STATs. A poll,
    not one sleep: on a loaded machine the fake may take longer than WAKE_S."""
    time.sleep(WAKE_S)  # known silent: no point asking before
    end = time.monotonic() + timeout_s
    stats = []
    for puck in HAND:
        while True:
            assert time.monotonic() < end, f"puck {puck} did not answer after SET STAT 2"
            client.bus.send(get_msg(puck, STAT))
            msg = next(iter(client.recv_all(1)), None)
            if msg is not None:
                assert msg.arbitration_id == 0x400 | (puck << 5) | 6
                stats.append(value_of(msg.data))
                break
    return stats


def wake(client: Client) -> None:
    """pyHand's wake-up (SET STAT 2 to the whole bus), then wait until every puck answers."""
    client.bus.send(can.Message(arbitration_id=0x400, data=[0x85, 0x00, 0x02, 0x00],
                                is_extended_id=False))
    assert wait_awake(client) == [2, 2, 2, 2]


def test_monitor_then_wake(client: Client) -> None:
    for puck in HAND:
        assert client.get(puck, STAT) == 0
    assert client.get(11, LOCK) == 0  # Monitor table: id 8 is LOCK
    client.bus.send(get_msg(11, P))  # P is no Monitor property: no answer
    assert client.quiet()
    client.bus.send(can.Message(arbitration_id=0x400, data=[0x85, 0x00, 0x02, 0x00],
                                is_extended_id=False))
    client.bus.send(get_msg(12, STAT))
    assert client.quiet(WAKE_S / 2)  # silent while the transceivers restart
    assert wait_awake(client) == [2, 2, 2, 2]
    assert all(client.get(p, VERS) >= 175 for p in HAND)
    assert [client.get(p, ROLE) & 0x1F for p in HAND] == [5, 5, 5, 5]
    assert client.get(11, ROLE) & 0x0800  # fingers have strain gauges
    assert client.get(11, MODE) == 0  # the motor table now: id 8 is MODE


def test_both_hosts_and_both_groups(client: Client) -> None:
    wake(client)
    assert client.get(13, CTS, host=6) == 4096
    for host in (0, 6):
        replies = client.group_get(STAT, host)
        assert replies == {p: bytes([0x80 | STAT, 0, 2, 0]) for p in HAND}
    client.bus.send(can.Message(arbitration_id=group(0), data=[TSTOP], is_extended_id=False))
    assert {(m.arbitration_id >> 5) & 0x1F: value_of(m.data) for m in client.recv_all(4)} == {
        11: 50, 12: 50, 13: 50, 14: 150}


def test_libbarrett_style_init_and_moves(client: Client, fake: tuple[VirtualFake, HandSim],
                                         clock: PausableClock) -> None:
    wake(client)
    hold = {p: value_of(d) for p, d in client.group_get(HOLD).items()}
    assert hold == {11: 0, 12: 0, 13: 0, 14: 1}
    assert all(client.get(p, TSTOP) > 0 for p in HAND)

    def wait_done(pucks: tuple[int, ...]) -> None:
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            modes = {p: value_of(d) for p, d in client.group_get(MODE).items()}
            if all(modes[p] == 0 or (modes[p] == 3 and hold[p] != 0) for p in pucks):
                return
            time.sleep(0.01)
        raise AssertionError(f"still moving: {modes}")

    for p in (11, 12, 13):
        client.bus.send(set_msg(p, CMD, CMD_HI))
    wait_done((11, 12, 13))
    client.bus.send(set_msg(14, CMD, CMD_HI))
    wait_done((14,))
    # SET M = 45000 to F2 (32-bit, 6 bytes); 17975 to the spread. Simulated time is held
    # while the moves are checked as running (they take ~25 ms of real time at 10x).
    clock.pause()
    client.bus.send(set_msg(12, M, 45000, wide=True))
    client.bus.send(set_msg(14, M, 17975, wide=True))
    modes = {p: value_of(d) for p, d in client.group_get(MODE).items()}
    assert modes == {11: 0, 12: 5, 13: 0, 14: 5}  # both trapezoids running, F1 and F3 idle
    clock.resume()
    wait_done(HAND)
    positions = client.group_get(P)
    assert {p: position_of(d) for p, d in positions.items()} == {
        11: 0, 12: 45000, 13: 0, 14: 17975}
    assert all(len(d) == 3 and d[0] & 0x80 for d in positions.values())
    # a GET P to one puck is answered packed on group 3 too
    client.bus.send(get_msg(12, P))
    (msg,) = client.recv_all(1)
    assert msg.arbitration_id == 0x583 and position_of(msg.data) == 45000
    assert value_of(client.group_get(MODE)[14]) == 3  # spread done, holding (HOLD = 1)
    # CMD = T to the hand group: everything idle
    client.bus.send(can.Message(arbitration_id=0x405, data=[0x80 | CMD, 0, CMD_T, 0],
                                is_extended_id=False))
    assert {p: value_of(d) for p, d in client.group_get(MODE).items()} == dict.fromkeys(HAND, 0)
    assert fake[1].all_stopped()


def test_pyhand_get_16_and_no_unsolicited_frames(client: Client) -> None:
    wake(client)
    assert client.get_16(11, TSTOP) == 50
    assert client.get_16(14, HOLD) == 1
    assert client.get_16(12, TEMP) == 25
    assert client.get_16(13, THERM) == 0
    assert client.get_16(11, SG) == 0
    client.bus.send(can.Message(arbitration_id=0x405, data=[0xCE, 0x00, 0x32, 0x00],
                                is_extended_id=False))
    client.bus.send(set_msg(11, HOLD, 0))
    assert client.quiet(0.1)  # never a reply to a SET, never a frame of its own
    for _ in range(20):
        assert client.get_16(11, MODE) == 0


def test_ignores_frames_not_from_a_host(client: Client) -> None:
    wake(client)
    foreign = [
        can.Message(arbitration_id=(3 << 5) | 11, data=[STAT], is_extended_id=False),  # WAM 3
        can.Message(arbitration_id=0x540, data=[STAT], is_extended_id=False),  # safety
        can.Message(arbitration_id=0x566, data=[0x88, 0, 5, 0], is_extended_id=False),
        can.Message(arbitration_id=(11 << 5) | 12, data=[STAT], is_extended_id=False),
        can.Message(arbitration_id=0x00B, data=[0x85, 0x00], is_extended_id=False),  # short
    ]
    for msg in foreign:
        client.bus.send(msg)
    assert client.quiet(0.1)
    assert client.get(11, STAT) == 2


def test_packed_torques_by_pidx(client: Client, fake: tuple[VirtualFake, HandSim]) -> None:
    wake(client)
    pidx = {p: value_of(d) for p, d in client.group_get(PIDX).items()}
    assert pidx == {11: 1, 12: 2, 13: 3, 14: 4}  # pyHand's id - 10
    # A = 100, B = -100, C = 0, D = 8191 (reference section 2.4 example)
    client.bus.send(can.Message(arbitration_id=0x405, data=bytes.fromhex("AA0193F9C0001FFF"),
                                is_extended_id=False))
    torques = {p: value_of(d) for p, d in client.group_get(T).items()}
    assert torques == {11: 100, 12: -100, 13: 0, 14: 8191}


def test_full_tactile_frames() -> None:
    sim = HandSim("bh8-280", clock=ScaledClock(10.0))
    f = VirtualFake(sim, wake_time_s=WAKE_S, tactile=True)
    bus = f.open_bus()
    try:
        client = Client(bus)
        wake(client)
        assert client.get(11, ROLE) & 0x1000
        bus.send(set_msg(11, TACT, 2))
        frames = client.recv_all(5)
        assert [m.arbitration_id for m in frames] == [0x569] * 5
        assert sorted(m.data[0] >> 4 for m in frames) == [0, 1, 2, 3, 4]
        assert all(len(m.data) == 8 for m in frames)
        assert client.quiet()
    finally:
        bus.shutdown()
        f.close()
