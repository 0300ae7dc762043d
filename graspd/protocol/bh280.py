"""BH8-280 Puck CAN frames, sans-IO: identifiers, payloads, property tables, enumerations.

Everything here is a pure function of its arguments (reference/barrett-protocol.md sections 2.2
to 2.6): the driver (``bh280.CanHand``) and the fake pucks (``fake280.FakePucks``) share it, so
a byte that one side writes is decoded by the same rules the other side follows. Decoders raise
only :class:`graspd.errors.ProtocolError`; so do encoders for values the wire cannot carry.

Identifier layout (11 bits): bit 10 = group flag, bits 9-5 = FROM node, bits 4-0 = TO node or
group number. Host -> puck is ``(host << 5) | puck``, host -> group ``(host << 5) | 0x400 | g``
and puck -> host ``0x400 | (puck << 5) | reply_group``.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from graspd.errors import ProtocolError

# -- nodes and groups (section 2.1, 2.3) -------------------------------------------------------

GROUP_FLAG = 0x400
FROM_MASK = 0x3E0
TO_MASK = 0x01F
MAX_ID = 0x7FF

HOST_LIBBARRETT = 0  # libbarrett and pyHand send as node 0
HOST_BHAND = 6  # Barrett's BHand API sends as node 6
HOST_IDS = frozenset({HOST_LIBBARRETT, HOST_BHAND})

PUCK_F1, PUCK_F2, PUCK_F3, PUCK_SPREAD = 11, 12, 13, 14
HAND_PUCKS: tuple[int, int, int, int] = (PUCK_F1, PUCK_F2, PUCK_F3, PUCK_SPREAD)
WAM_PUCKS = frozenset(range(1, 8))
FT_NODE = 8
SAFETY_NODE = 10
SAFETY_BROADCAST_ID = 0x540  # safety node 10 -> group 0; libbarrett ignores it


class Group(enum.IntEnum):
    """CAN groups (libbarrett ``puck_group.h``)."""

    BUS = 0
    WAM_LOWER = 1
    WAM_UPPER = 2
    POSITION = 3  # packed motor-encoder position, puck -> host
    WAM = 4
    HAND = 5  # pucks 11..14, host -> pucks
    PROPERTY = 6  # GET replies, puck -> host
    SECONDARY = 7  # secondary (joint / breakaway) encoder, puck -> host
    TACT_TOP10 = 8
    TACT_FULL = 9
    FT_FORCE = 10
    FT_TORQUE = 11
    FT_ACCEL = 12


REPLY_GROUPS = frozenset(
    {Group.POSITION, Group.PROPERTY, Group.SECONDARY, Group.TACT_TOP10, Group.TACT_FULL})


@dataclass(frozen=True)
class CanAddress:
    """The three fields of an 11-bit identifier."""

    from_node: int
    to: int  # a node id, or the group number when ``is_group``
    is_group: bool


def _check_node(node: int, what: str) -> None:
    if not 0 <= node <= 31:
        raise ProtocolError(f"{what} {node} is not a CAN node id (0..31)")


def parse_id(can_id: int) -> CanAddress:
    """Split an 11-bit identifier into FROM, TO/group and the group flag."""
    if not 0 <= can_id <= MAX_ID:
        raise ProtocolError(f"CAN id 0x{can_id:X} is not an 11-bit identifier")
    return CanAddress((can_id & FROM_MASK) >> 5, can_id & TO_MASK, bool(can_id & GROUP_FLAG))


def node_id(to_node: int, from_node: int = HOST_LIBBARRETT) -> int:
    """Identifier of a frame from ``from_node`` to one node: ``(from << 5) | to``."""
    _check_node(to_node, "node")
    _check_node(from_node, "node")
    return (from_node << 5) | to_node


def group_id(group: int, from_node: int = HOST_LIBBARRETT) -> int:
    """Identifier of a frame to a group: ``0x400 | (from << 5) | group``."""
    _check_node(group, "group")
    _check_node(from_node, "node")
    return GROUP_FLAG | (from_node << 5) | group


def reply_id(puck: int, group: int) -> int:
    """Identifier a puck answers on: ``0x400 | (puck << 5) | group`` (e.g. F1 P -> 0x563)."""
    return group_id(group, puck)


# -- enumerations (section 2.6) ----------------------------------------------------------------


class Mode(enum.IntEnum):
    """MODE (motor controller mode)."""

    IDLE = 0
    DUTY = 1
    TORQUE = 2
    PID = 3
    VELOCITY = 4
    TRAPEZOIDAL = 5


class Stat(enum.IntEnum):
    """STAT: a puck is awake when READY, in its Monitor (bootloader) when RESET."""

    RESET = 0
    ERROR = 1
    READY = 2


class Cmd(enum.IntEnum):
    """Values written to CMD (BHand ``puck2.h``, libbarrett ``hand.h``)."""

    LOAD = 0
    SAVE = 1
    RESET = 2
    DEF = 3
    GET = 4
    FIND = 5
    SET = 6
    HOME = 7
    KEEP = 8
    LOOP = 9
    PASS = 10
    VERS = 11
    ERR = 12
    HI = 13
    IC = 14
    IO = 15
    TC = 16
    TO = 17
    C = 18
    M = 19
    O = 20  # noqa: E741 - the firmware's name
    T = 21
    HELP = 22


class Role(enum.IntEnum):
    """The low five bits of ROLE."""

    TATER = 0
    GIMBALS = 1
    SAFETY = 2
    WRAPTOR = 3
    TRIGGER = 4
    BHAND = 5
    FORCE = 6


class RoleOption(enum.IntFlag):
    """ROLE option bits, named as libbarrett names them (pyHand differs on bit 12)."""

    MAG_ENC_ON_SERIAL = 0x0100
    MAG_ENC_ON_HALL = 0x0200
    MAG_ENC_ON_ENC = 0x0400
    STRAIN = 0x0800
    TACT = 0x1000
    IMU = 0x2000
    OPTICAL_ENC_ON_ENC = 0x4000


ROLE_MASK = 0x1F


def role_kind(role: int) -> int:
    """The role number (``Role``) in a ROLE value."""
    return role & ROLE_MASK


def role_options(role: int) -> RoleOption:
    """The option bits of a ROLE value."""
    return RoleOption(role & 0x7F00)


class Tact(enum.IntEnum):
    """Values written to TACT."""

    NONE = 0
    TOP10 = 1
    FULL = 2
    TARE = 3


# -- property tables (section 2.5) -------------------------------------------------------------

# Motor-puck firmware ids from VERS 132 on (libbarrett PL_Motor); None marks the high word of
# the 32-bit property just before it, which is named "<name>2".
_MOTOR_IDS: tuple[str | None, ...] = (
    "VERS", "ROLE", "SN", "ID", "ERROR", "STAT", "ADDR", "VALUE", "MODE", "TEMP",
    "PTEMP", "OTEMP", "BAUD", "LOCK", "DIG0", "DIG1", "FET0", "FET1", "ANA0", "ANA1",
    "THERM", "VBUS", "IMOTOR", "VLOGIC", "ILOGIC", "SG", "GRPA", "GRPB", "GRPC", "CMD",
    "SAVE", "LOAD", "DEF", "FIND", "X0", "X1", "X2", "X3", "X4", "X5",
    "X6", "X7", "T", "MT", "V", "MV", "MCV", "MOV", "P", None,
    "DP", None, "E", None, "OT", None, "CT", None, "M", None,
    "DS", "MOFST", "IOFST", "UPSECS", "OD", "MDS", "MECH", None, "CTS", None,
    "PIDX", "HSG", "LSG", "IVEL", "IOFF", None, "MPE", "HOLD", "TSTOP", "KP",
    "KD", "KI", "ACCEL", "TENST", "TENSO", "JIDX", "IPNM", "HALLS", "HALLH", None,
    "POLES", "IKP", "IKI", "IKCOR", "EN", None, "JP", None, "JOFST", None,
    "TIE", "ECMAX", "ECMIN", "LFLAGS", "LCTC", "LCVC", "TACT", "TACTID", "IHIT",
)
_MONITOR_IDS: tuple[str, ...] = (
    "VERS", "ROLE", "SN", "ID", "ERROR", "STAT", "ADDR", "VALUE", "LOCK", "SAVE", "LOAD",
)
WIDE_PROPERTIES = frozenset(
    {"P", "DP", "E", "OT", "CT", "M", "MECH", "CTS", "IOFF", "HALLH", "EN", "JP", "JOFST"})
ALIASES: Mapping[str, str] = MappingProxyType(
    {"AP": "P", "AP2": "P2", "TORQ": "T", "B": "FET0", "TENSION": "FET1", "MSG": "HSG"})

MIN_SUPPORTED_VERS = 132  # libbarrett's modern table (HOLD = 77) starts here
TACT_MIN_VERS = 142  # TACT exists from here on


@dataclass(frozen=True)
class PropertyTable:
    """One firmware's property ids: name <-> id, and which properties are 32-bit."""

    label: str
    ids: Mapping[str, int]
    names: Mapping[int, str]

    @staticmethod
    def build(label: str, ordered: Iterable[str | None], skip: frozenset[str] = frozenset()
              ) -> PropertyTable:
        ids: dict[str, int] = {}
        last = ""
        for pid, name in enumerate(ordered):
            full = f"{last}2" if name is None else name
            last = full if name is not None else last
            if full in skip or (name is None and last in skip):
                continue
            ids[full] = pid
        return PropertyTable(label, MappingProxyType(ids),
                             MappingProxyType({v: k for k, v in ids.items()}))

    def canonical(self, name: str) -> str:
        """The table's own name for ``name`` (upper-cased, aliases resolved)."""
        upper = name.upper()
        return ALIASES.get(upper, upper)

    def id_of(self, name: str) -> int:
        """The id of property ``name``; ProtocolError if this firmware has no such property."""
        canon = self.canonical(name)
        try:
            return self.ids[canon]
        except KeyError:
            raise ProtocolError(f"no property {name!r} in the {self.label} table") from None

    def is_wide(self, name: str) -> bool:
        """True for a 32-bit property (SET length 6, reply length 6)."""
        return self.canonical(name) in WIDE_PROPERTIES

    def has(self, name: str) -> bool:
        return self.canonical(name) in self.ids


MOTOR_TABLE = PropertyTable.build("motor (VERS >= 142)", _MOTOR_IDS)
MOTOR_TABLE_NO_TACT = PropertyTable.build(
    "motor (VERS 132..141)", _MOTOR_IDS, frozenset({"TACT"}))
MONITOR_TABLE = PropertyTable.build("monitor", _MONITOR_IDS)


def motor_table(vers: int) -> PropertyTable | None:
    """The motor-firmware table for ``vers``, or None for firmware older than VERS 132."""
    if vers >= TACT_MIN_VERS:
        return MOTOR_TABLE
    if vers >= MIN_SUPPORTED_VERS:
        return MOTOR_TABLE_NO_TACT
    return None


# -- payloads (section 2.4) --------------------------------------------------------------------

SET_FLAG = 0x80
PROPERTY_MASK = 0x7F


def encode_get(prop_id: int) -> bytes:
    """A GET request: one byte, the property id with bit 7 clear."""
    if not 0 <= prop_id <= PROPERTY_MASK:
        raise ProtocolError(f"property id {prop_id} is not 0..127")
    return bytes((prop_id,))


def encode_set(prop_id: int, value: int, wide: bool) -> bytes:
    """A SET: ``0x80|id, 0``, then the value little-endian in 2 (16-bit) or 4 (32-bit) bytes.

    Signed and unsigned values are both accepted (two's complement on the wire).
    """
    if not 0 <= prop_id <= PROPERTY_MASK:
        raise ProtocolError(f"property id {prop_id} is not 0..127")
    width = 4 if wide else 2
    lo, hi = -(1 << (8 * width - 1)), (1 << (8 * width)) - 1
    if not lo <= value <= hi:
        raise ProtocolError(f"value {value} does not fit a {8 * width}-bit property")
    return bytes((SET_FLAG | prop_id, 0)) + (value & hi).to_bytes(width, "little")


def _sign_extend(value: int, bits: int) -> int:
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


@dataclass(frozen=True)
class PropertyValue:
    """A SET payload, or a GET reply (which has the SET layout)."""

    prop_id: int
    value: int
    wide: bool  # the frame carried 4 value bytes


def decode_property(data: bytes) -> PropertyValue:
    """Decode a SET-layout payload the way libbarrett's parser does.

    Length 4 or 6, SET bit set, byte 1 zero; the value is little-endian and sign-extended from
    the top bit of its last byte (so 16-bit replies come back signed, as libbarrett reads them).
    """
    if len(data) not in (4, 6):
        raise ProtocolError(f"property frame of length {len(data)} (expected 4 or 6)")
    if not data[0] & SET_FLAG:
        raise ProtocolError(f"property frame without the SET bit (byte 0 = 0x{data[0]:02X})")
    if data[1] != 0:
        raise ProtocolError(f"property frame with byte 1 = 0x{data[1]:02X} (expected 0)")
    raw = int.from_bytes(data[2:], "little")
    return PropertyValue(data[0] & PROPERTY_MASK, _sign_extend(raw, 8 * (len(data) - 2)),
                         len(data) == 6)


POSITION_BITS = 22
POSITION_MIN, POSITION_MAX = -(1 << 21), (1 << 21) - 1


def _pack22(value: int) -> bytes:
    if not POSITION_MIN <= value <= POSITION_MAX:
        raise ProtocolError(f"position {value} does not fit 22 bits")
    raw = value & 0x3FFFFF
    return bytes((0x80 | (raw >> 16), (raw >> 8) & 0xFF, raw & 0xFF))


def _unpack22(field: bytes) -> int:
    raw = ((field[0] & 0x3F) << 16) | (field[1] << 8) | field[2]
    return _sign_extend(raw, POSITION_BITS)


@dataclass(frozen=True)
class PackedPosition:
    """A group-3 position reply: the motor encoder, and the secondary encoder if fitted."""

    position: int
    secondary: int | None = None


def encode_packed_position(position: int, secondary: int | None = None) -> bytes:
    """3 bytes (one 22-bit field, MSB first, byte 0 = 0x80 | bits 21..16), or 6 with JP."""
    out = _pack22(position)
    return out if secondary is None else out + _pack22(secondary)


def decode_packed_position(data: bytes) -> PackedPosition:
    """Decode a 3- or 6-byte packed position (bit 6 of each byte 0 is masked out, as readers do)."""
    if len(data) == 3:
        return PackedPosition(_unpack22(data))
    if len(data) == 6:
        return PackedPosition(_unpack22(data[:3]), _unpack22(data[3:]))
    raise ProtocolError(f"packed position of length {len(data)} (expected 3 or 6)")


TORQUE_LIMIT = 8191
TORQUE_PROP_ID = 42


def encode_packed_torques(torques: Sequence[int], prop_id: int = TORQUE_PROP_ID) -> bytes:
    """8 bytes: ``0x80|T`` then four 14-bit signed torques, saturated to +-8191, MSB first."""
    if len(torques) != 4:
        raise ProtocolError(f"packed torques need 4 values, got {len(torques)}")
    packed = 0
    for t in torques:
        sat = max(-TORQUE_LIMIT, min(TORQUE_LIMIT, int(t)))
        packed = (packed << 14) | (sat & 0x3FFF)
    return bytes((SET_FLAG | prop_id,)) + packed.to_bytes(7, "big")


def decode_packed_torques(data: bytes) -> tuple[int, int, int, int]:
    """The four torques of an 8-byte packed-torque SET, slot order A, B, C, D (PIDX 1..4)."""
    if len(data) != 8 or not data[0] & SET_FLAG:
        raise ProtocolError(f"packed torques must be 8 bytes with the SET bit, got {data.hex()}")
    packed = int.from_bytes(data[1:], "big")
    a, b, c, d = (_sign_extend((packed >> shift) & 0x3FFF, 14) for shift in (42, 28, 14, 0))
    return a, b, c, d


TACTILE_CELLS = 24
TACTILE_FRAMES = 5
TACTILE_MAX = 4095


@dataclass(frozen=True)
class TactileFrame:
    """One full-format tactile frame: its number 0..4 and its 5 (frame 4: 4) cell values."""

    frame: int
    values: tuple[int, ...]

    @property
    def first_cell(self) -> int:
        return 5 * self.frame


def encode_tactile(cells: Sequence[int]) -> list[bytes]:
    """The 5 group-9 frames (8 bytes each) carrying 24 12-bit cells; frame number in byte 0's
    high nibble, the first cell of frame n is cell 5n."""
    if len(cells) != TACTILE_CELLS:
        raise ProtocolError(f"tactile data needs {TACTILE_CELLS} cells, got {len(cells)}")
    if any(not 0 <= c <= TACTILE_MAX for c in cells):
        raise ProtocolError("tactile cells must be 0..4095")
    frames = []
    for n in range(TACTILE_FRAMES):
        v = list(cells[5 * n:5 * n + 5]) + [0] * (5 - len(cells[5 * n:5 * n + 5]))
        frames.append(bytes((
            (n << 4) | (v[0] >> 8), v[0] & 0xFF,
            v[1] >> 4, ((v[1] & 0xF) << 4) | (v[2] >> 8), v[2] & 0xFF,
            v[3] >> 4, ((v[3] & 0xF) << 4) | (v[4] >> 8), v[4] & 0xFF,
        )))
    return frames


def decode_tactile_frame(data: bytes) -> TactileFrame:
    """Decode one 8-byte full-format tactile frame."""
    if len(data) != 8:
        raise ProtocolError(f"tactile frame of length {len(data)} (expected 8)")
    n = data[0] >> 4
    if n >= TACTILE_FRAMES:
        raise ProtocolError(f"tactile frame number {n} (expected 0..4)")
    values = (
        ((data[0] & 0xF) << 8) | data[1],
        (data[2] << 4) | (data[3] >> 4),
        ((data[3] & 0xF) << 8) | data[4],
        (data[5] << 4) | (data[6] >> 4),
        ((data[6] & 0xF) << 8) | data[7],
    )
    return TactileFrame(n, values[:4] if n == TACTILE_FRAMES - 1 else values)


def assemble_tactile(frames: Iterable[TactileFrame]) -> tuple[int, ...]:
    """Reassemble the 24 cells of one puck from its 5 frames, in any arrival order."""
    cells: list[int | None] = [None] * TACTILE_CELLS
    for f in frames:
        cells[f.first_cell:f.first_cell + len(f.values)] = f.values
    if any(c is None for c in cells):
        raise ProtocolError("incomplete tactile data (a frame is missing)")
    return tuple(c for c in cells if c is not None)


# -- CAN error frames ---------------------------------------------------------------------------

# SocketCAN error classes (linux/can/error.h), carried in an error frame's arbitration id.
ERR_TX_TIMEOUT = 0x001
ERR_LOSTARB = 0x002
ERR_CRTL = 0x004
ERR_PROT = 0x008
ERR_TRX = 0x010
ERR_ACK = 0x020
ERR_BUSOFF = 0x040
ERR_BUSERROR = 0x080
ERR_RESTARTED = 0x100

_FATAL_ERRORS = (
    (ERR_BUSOFF, "bus-off"), (ERR_ACK, "no ACK (nobody else on the bus?)"),
    (ERR_TX_TIMEOUT, "transmit timeout"), (ERR_BUSERROR, "bus error"),
    (ERR_TRX, "transceiver error"))


def fatal_error_frame(err_class: int) -> str | None:
    """What a SocketCAN error frame means, if it makes the link unusable; else None."""
    for bit, text in _FATAL_ERRORS:
        if err_class & bit:
            return text
    return None


# -- whole frames ------------------------------------------------------------------------------


@dataclass(frozen=True)
class GetRequest:
    """A 1-byte GET of property ``prop_id``."""

    prop_id: int


@dataclass(frozen=True)
class SetRequest:
    """A SET of ``prop_id`` to ``value`` (4 value bytes when ``wide``)."""

    prop_id: int
    value: int
    wide: bool


@dataclass(frozen=True)
class PackedTorques:
    """An 8-byte group SET of four 14-bit torques; a puck takes slot PIDX (1..4)."""

    prop_id: int
    torques: tuple[int, int, int, int]


HostPayload = GetRequest | SetRequest | PackedTorques


def decode_host_payload(data: bytes) -> HostPayload:
    """What a puck reads in a host frame: a 1-byte GET, a 4/6-byte SET, or 8-byte torques."""
    if len(data) == 1:
        if data[0] & SET_FLAG:
            raise ProtocolError(f"1-byte frame with the SET bit (0x{data[0]:02X})")
        return GetRequest(data[0])
    if len(data) == 8:
        return PackedTorques(data[0] & PROPERTY_MASK, decode_packed_torques(data))
    pv = decode_property(data)
    return SetRequest(pv.prop_id, pv.value, pv.wide)


@dataclass(frozen=True)
class HostFrame:
    """A frame from a host node, as a puck sees it."""

    host: int
    target: int  # puck id, or group number
    is_group: bool
    payload: HostPayload

    def addresses(self, puck: int) -> bool:
        """True when puck ``puck`` should act on this frame (direct, group 0 or group 5)."""
        if self.is_group:
            return self.target in (Group.BUS, Group.HAND)
        return self.target == puck


def decode_host_frame(can_id: int, data: bytes) -> HostFrame | None:
    """Decode a frame a hand puck may act on; None for frames not from a host node (0 or 6).

    Frames from other nodes (the pucks' own replies, WAM pucks, safety broadcasts) are not
    errors; they are simply not for a puck. A host frame with a bad payload raises ProtocolError.
    """
    addr = parse_id(can_id)
    if addr.from_node not in HOST_IDS:
        return None
    return HostFrame(addr.from_node, addr.to, addr.is_group, decode_host_payload(bytes(data)))


@dataclass(frozen=True)
class PropertyReply:
    """A group-6 GET reply."""

    puck: int
    prop_id: int
    value: int
    wide: bool


@dataclass(frozen=True)
class PositionReply:
    """A group-3 packed position (and the secondary encoder when 6 bytes long)."""

    puck: int
    position: int
    secondary: int | None


@dataclass(frozen=True)
class SecondaryReply:
    """A group-7 secondary-encoder position (3-byte packed field)."""

    puck: int
    position: int


@dataclass(frozen=True)
class TactileReply:
    """One group-9 full-format tactile frame."""

    puck: int
    frame: TactileFrame


@dataclass(frozen=True)
class Top10Reply:
    """Top-10 tactile data (group 8); its layout is open (reference section 5), kept raw."""

    puck: int
    data: bytes


HandReply = PropertyReply | PositionReply | SecondaryReply | TactileReply | Top10Reply


def is_hand_reply_id(can_id: int, pucks: Iterable[int] = HAND_PUCKS) -> bool:
    """Receive filter, as libbarrett's: a group frame FROM a hand puck to a reply group.

    This drops the host's own frames (FROM 0 or 6), WAM pucks 1..7, F/T frames 0x50A/0x50B and
    the safety broadcast 0x540 (FROM 10 to group 0) without looking at their payloads.
    """
    if not 0 <= can_id <= MAX_ID or not can_id & GROUP_FLAG:
        return False
    return ((can_id & FROM_MASK) >> 5) in set(pucks) and (can_id & TO_MASK) in REPLY_GROUPS


def decode_hand_reply(can_id: int, data: bytes) -> HandReply:
    """Decode a frame that passed ``is_hand_reply_id``; ProtocolError if it does not parse."""
    addr = parse_id(can_id)
    if not addr.is_group or addr.to not in REPLY_GROUPS:
        raise ProtocolError(f"CAN id 0x{can_id:03X} is not a puck reply")
    data = bytes(data)
    puck = addr.from_node
    if addr.to == Group.PROPERTY:
        pv = decode_property(data)
        return PropertyReply(puck, pv.prop_id, pv.value, pv.wide)
    if addr.to == Group.POSITION:
        pp = decode_packed_position(data)
        return PositionReply(puck, pp.position, pp.secondary)
    if addr.to == Group.SECONDARY:
        if len(data) != 3:
            raise ProtocolError(f"secondary position of length {len(data)} (expected 3)")
        return SecondaryReply(puck, _unpack22(data))
    if addr.to == Group.TACT_FULL:
        return TactileReply(puck, decode_tactile_frame(data))
    return Top10Reply(puck, data)
