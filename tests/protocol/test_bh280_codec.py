"""BH8-280 Puck codec: golden bytes from reference/barrett-protocol.md section 2.4, round trips,
and fuzzing (arbitrary frames raise only ProtocolError)."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from graspd.errors import ProtocolError
from graspd.protocol import bh280 as c

T = c.MOTOR_TABLE


def frame(can_id: int, data: bytes) -> tuple[int, str]:
    return can_id, data.hex(" ").upper()


# -- golden bytes (reference section 2.4 "Example frames", 2.3 identifier table) --------------


def test_set_tstop_to_f1_from_host_0() -> None:
    data = c.encode_set(T.id_of("TSTOP"), 50, T.is_wide("TSTOP"))
    assert frame(c.node_id(c.PUCK_F1), data) == (0x00B, "CE 00 32 00")


def test_group_set_tstop_to_hand() -> None:
    data = c.encode_set(T.id_of("TSTOP"), 50, False)
    assert frame(c.group_id(c.Group.HAND), data) == (0x405, "CE 00 32 00")


def test_wake_everything() -> None:
    data = c.encode_set(T.id_of("STAT"), c.Stat.READY, False)
    assert frame(c.group_id(c.Group.BUS), data) == (0x400, "85 00 02 00")


def test_f1_cmd_hi() -> None:
    data = c.encode_set(T.id_of("CMD"), c.Cmd.HI, T.is_wide("CMD"))
    assert frame(c.node_id(c.PUCK_F1), data) == (0x00B, "9D 00 0D 00")


def test_f1_get_mode() -> None:
    assert frame(c.node_id(c.PUCK_F1), c.encode_get(T.id_of("MODE"))) == (0x00B, "08")


def test_f1_reply_mode_5() -> None:
    data = c.encode_set(T.id_of("MODE"), c.Mode.TRAPEZOIDAL, False)
    assert frame(c.reply_id(c.PUCK_F1, c.Group.PROPERTY), data) == (0x566, "88 00 05 00")
    reply = c.decode_hand_reply(0x566, bytes.fromhex("88 00 05 00"))
    assert reply == c.PropertyReply(11, 8, 5, False)


def test_f2_set_m_45000_is_32_bit() -> None:
    assert T.is_wide("M")
    data = c.encode_set(T.id_of("M"), 45000, T.is_wide("M"))
    assert frame(c.node_id(c.PUCK_F2), data) == (0x00C, "BA 00 C8 AF 00 00")


@pytest.mark.parametrize(("value", "hexdata"), [
    (45000, "80 AF C8"), (195000, "82 F9 B8"), (-1, "BF FF FF")])
def test_packed_positions(value: int, hexdata: str) -> None:
    assert c.encode_packed_position(value).hex(" ").upper() == hexdata
    reply = c.decode_hand_reply(0x563, bytes.fromhex(hexdata))
    assert reply == c.PositionReply(11, value, None)


def test_packed_torques() -> None:
    data = c.encode_packed_torques([100, -100, 0, 8191])
    assert frame(c.group_id(c.Group.HAND), data) == (0x405, "AA 01 93 F9 C0 00 1F FF")
    assert c.decode_packed_torques(data) == (100, -100, 0, 8191)


def test_packed_torques_saturate() -> None:
    assert c.decode_packed_torques(c.encode_packed_torques([9000, -9000, 1, -1])) == (
        8191, -8191, 1, -1)


@pytest.mark.parametrize(("puck", "pos", "prop", "sec", "top", "tact"), [
    (11, 0x563, 0x566, 0x567, 0x568, 0x569), (12, 0x583, 0x586, 0x587, 0x588, 0x589),
    (13, 0x5A3, 0x5A6, 0x5A7, 0x5A8, 0x5A9), (14, 0x5C3, 0x5C6, 0x5C7, 0x5C8, 0x5C9)])
def test_reply_identifiers(puck: int, pos: int, prop: int, sec: int, top: int,
                           tact: int) -> None:
    assert [c.reply_id(puck, g) for g in (3, 6, 7, 8, 9)] == [pos, prop, sec, top, tact]
    assert c.node_id(puck) == puck
    assert all(c.is_hand_reply_id(i) for i in (pos, prop, sec, top, tact))


def test_host_6_identifiers() -> None:
    assert c.node_id(c.PUCK_F1, c.HOST_BHAND) == 0x0CB
    assert c.group_id(c.Group.HAND, c.HOST_BHAND) == 0x4C5
    hf = c.decode_host_frame(0x0CB, b"\x08")
    assert hf == c.HostFrame(6, 11, False, c.GetRequest(8))


def test_receive_filter_drops_foreign_traffic() -> None:
    # safety broadcast, WAM puck 3's property reply, F/T force/torque, own host frames
    for can_id in (0x540, 0x466, 0x50A, 0x50B, 0x00B, 0x405, 0x400, 0x4C5):
        assert not c.is_hand_reply_id(can_id)
    assert c.decode_host_frame(0x566, b"\x88\x00\x05\x00") is None  # a puck's reply
    assert c.decode_host_frame(0x540, b"\x00") is None


def test_property_table_vers_132_and_monitor() -> None:
    ids = {n: T.id_of(n) for n in ("VERS", "ROLE", "STAT", "MODE", "TEMP", "THERM", "SG", "CMD",
                                    "T", "MV", "P", "DP", "E", "OT", "CT", "M", "DS", "CTS",
                                    "PIDX", "HSG", "LSG", "HOLD", "TSTOP", "ACCEL", "IPNM",
                                    "HALLH", "JP", "TACT", "TACTID")}
    assert ids == {"VERS": 0, "ROLE": 1, "STAT": 5, "MODE": 8, "TEMP": 9, "THERM": 20, "SG": 25,
                   "CMD": 29, "T": 42, "MV": 45, "P": 48, "DP": 50, "E": 52, "OT": 54, "CT": 56,
                   "M": 58, "DS": 60, "CTS": 68, "PIDX": 70, "HSG": 71, "LSG": 72, "HOLD": 77,
                   "TSTOP": 78, "ACCEL": 82, "IPNM": 86, "HALLH": 88, "JP": 96, "TACT": 106,
                   "TACTID": 107}
    assert T.id_of("AP") == 48 and T.id_of("torq") == 42 and T.id_of("P2") == 49
    assert c.MONITOR_TABLE.id_of("LOCK") == 8 and not c.MONITOR_TABLE.has("MODE")
    assert c.motor_table(175) is c.MOTOR_TABLE
    assert c.motor_table(141) is c.MOTOR_TABLE_NO_TACT and not c.MOTOR_TABLE_NO_TACT.has("TACT")
    assert c.motor_table(131) is None
    with pytest.raises(ProtocolError, match="no property 'NOPE'"):
        T.id_of("NOPE")


def test_wide_property_list() -> None:
    assert {n for n in T.ids if T.is_wide(n)} == {
        "P", "DP", "E", "OT", "CT", "M", "MECH", "CTS", "IOFF", "HALLH", "EN", "JP", "JOFST"}


def test_reply_sign_extension_any_length() -> None:
    # a 16-bit property answered in 6 bytes, and a 32-bit one answered in 4: both accepted
    assert c.decode_property(bytes.fromhex("C9 00 B5 FF FF FF")).value == -75
    assert c.decode_property(bytes.fromhex("B0 00 FF FF")).value == -1
    assert c.decode_property(bytes.fromhex("B0 00 FF 7F")).value == 32767


def test_roles() -> None:
    role = c.Role.BHAND | c.RoleOption.STRAIN
    assert role == 0x0805 and c.role_kind(role) == c.Role.BHAND
    assert c.role_options(role) == c.RoleOption.STRAIN


def test_tactile_golden_layout() -> None:
    cells = list(range(0x100, 0x100 + 24))
    frames = c.encode_tactile(cells)
    assert len(frames) == 5 and all(len(f) == 8 for f in frames)
    # frame 1: cells 5..9 = 0x105..0x109, frame number 1 in the high nibble of byte 0
    assert frames[1].hex(" ").upper() == "11 05 10 61 07 10 81 09"
    decoded = [c.decode_tactile_frame(f) for f in reversed(frames)]
    assert decoded[0].values == (0x114, 0x115, 0x116, 0x117)
    assert c.assemble_tactile(decoded) == tuple(cells)
    with pytest.raises(ProtocolError, match="a frame is missing"):
        c.assemble_tactile(decoded[1:])


# -- round trips -------------------------------------------------------------------------------


@given(st.integers(0, 127), st.integers(-(1 << 15), (1 << 15) - 1))
def test_set_roundtrip_16(prop_id: int, value: int) -> None:
    pv = c.decode_property(c.encode_set(prop_id, value, False))
    assert (pv.prop_id, pv.value, pv.wide) == (prop_id, value, False)


@given(st.integers(0, 127), st.integers(-(1 << 31), (1 << 31) - 1))
def test_set_roundtrip_32(prop_id: int, value: int) -> None:
    pv = c.decode_property(c.encode_set(prop_id, value, True))
    assert (pv.prop_id, pv.value, pv.wide) == (prop_id, value, True)


@given(st.integers(c.POSITION_MIN, c.POSITION_MAX),
       st.none() | st.integers(c.POSITION_MIN, c.POSITION_MAX))
def test_packed_position_roundtrip(p: int, sec: int | None) -> None:
    assert c.decode_packed_position(c.encode_packed_position(p, sec)) == c.PackedPosition(p, sec)


@given(st.lists(st.integers(-8191, 8191), min_size=4, max_size=4))
def test_packed_torque_roundtrip(ts: list[int]) -> None:
    assert list(c.decode_packed_torques(c.encode_packed_torques(ts))) == ts


@given(st.lists(st.integers(0, 4095), min_size=24, max_size=24))
def test_tactile_roundtrip(cells: list[int]) -> None:
    frames = [c.decode_tactile_frame(f) for f in c.encode_tactile(cells)]
    assert c.assemble_tactile(frames) == tuple(cells)


@given(st.integers(0, 31), st.integers(0, 31), st.booleans())
def test_id_roundtrip(frm: int, to: int, grp: bool) -> None:
    can_id = c.group_id(to, frm) if grp else c.node_id(to, frm)
    assert c.parse_id(can_id) == c.CanAddress(frm, to, grp)


def test_encoders_reject_unrepresentable_values() -> None:
    for bad, message in ((lambda: c.encode_set(5, 70000, False), "70000 does not fit a 16-bit"),
                         (lambda: c.encode_set(128, 0, False), "id 128 is not 0..127"),
                         (lambda: c.encode_packed_position(1 << 21), "does not fit 22 bits"),
                         (lambda: c.encode_get(200), "id 200 is not 0..127"),
                         (lambda: c.encode_tactile([4096] * 24), "must be 0..4095")):
        with pytest.raises(ProtocolError, match=message):
            bad()


# -- fuzzing: arbitrary frames raise only ProtocolError ---------------------------------------

_any_id = st.integers(0, 0x7FF)
_any_data = st.binary(max_size=8)


@given(_any_id, _any_data)
def test_fuzz_hand_reply(can_id: int, data: bytes) -> None:
    with contextlib.suppress(ProtocolError):
        c.decode_hand_reply(can_id, data)


@given(_any_id, _any_data)
def test_fuzz_host_frame(can_id: int, data: bytes) -> None:
    with contextlib.suppress(ProtocolError):
        c.decode_host_frame(can_id, data)


@given(st.integers(-5000, 5000), st.binary(max_size=12))
def test_fuzz_pure_decoders(can_id: int, data: bytes) -> None:
    for fn in (c.decode_property, c.decode_packed_position, c.decode_packed_torques,
               c.decode_tactile_frame, c.decode_host_payload):
        with contextlib.suppress(ProtocolError):
            fn(data)
    with contextlib.suppress(ProtocolError):
        c.parse_id(can_id)
