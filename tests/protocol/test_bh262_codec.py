"""BH8-262 codec: golden bytes from the reference, the reply parser, RealTime blocks, fuzzing."""

import contextlib
import re
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspd.errors import ProtocolError
from graspd.protocol import bh262 as codec


@pytest.mark.parametrize(("encoded", "golden"), [
    (codec.encode_fget([1], "P"), b"1FGET P\r"),
    (codec.encode_command("M", [4], 1570), b"SM 1570\r"),
    (codec.encode_fset([1, 2, 3], {"MCV": 75, "MOV": 80}), b"123FSET MCV 75 MOV 80\r"),
    (codec.encode_fset([3], {"MCV": 75}), b"3FSET MCV 75\r"),
    (codec.encode_fset([4], {"DS": 630}), b"SFSET DS 630\r"),
    (codec.encode_command("M", [1, 2, 3], 2000), b"123M 2000\r"),
    (codec.encode_command("C", [1, 2, 3]), b"123C\r"),
    (codec.encode_command("HI"), b"HI\r"),
    (codec.encode_command("T", [1, 2, 3, 4]), b"T\r"),
    (codec.encode_fget(None, "P"), b"FGET P\r"),
    (codec.encode_pset({"BAUD": 384}), b"PSET BAUD 384\r"),
    (codec.encode_pget("TEMP"), b"PGET TEMP\r"),
    (codec.encode_command("LOOP", [1, 2, 3]), b"123LOOP\r"),
    # KH's RealTime set-up line (reference section 1.8)
    (codec.encode_fset([1, 2, 3], [("LCV", 1), ("LCVC", 1), ("LCPG", 1), ("LFV", 0),
                                   ("LFS", 1), ("LFAP", 1), ("LFDP", 0), ("LFDPC", 1)]),
     b"123FSET LCV 1 LCVC 1 LCPG 1 LFV 0 LFS 1 LFAP 1 LFDP 0 LFDPC 1\r"),
])
def test_golden_command_bytes(encoded: bytes, golden: bytes) -> None:
    assert encoded == golden


@pytest.mark.parametrize(("bad", "message"), [
    (lambda: codec.encode_command("FLY"), "unknown BH8-262 command 'FLY'"),
    (lambda: codec.encode_fget([5], "P"), "motor must be 1..4, not 5"),
    (lambda: codec.encode_fget([1], "p q"), "bad property name 'p q'"),
    (lambda: codec.encode_fset([1], {}), "needs at least one property"),
    (lambda: codec.encode_fset([1], {"MCV": 1.5}),  # type: ignore[dict-item]
     "integers, not 1.5"),
    (lambda: codec.motor_prefix([]), "no motor selected"),
])
def test_bad_commands_are_value_errors(bad: Callable[[], object], message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        bad()


def test_prefix_parsing_round_trips_and_understands_g_and_s() -> None:
    assert codec.parse_prefix("GC") == ((1, 2, 3), "C")
    assert codec.parse_prefix("SM 1570") == ((4,), "M 1570")
    assert codec.parse_prefix("14FGET P") == ((1, 4), "FGET P")
    assert codec.parse_prefix("FGET P") == ((1, 2, 3, 4), "FGET P")
    for sel in ([1], [4], [1, 2, 3], [2, 4], [1, 2, 3, 4]):
        prefix = codec.motor_prefix(sel)
        assert codec.parse_prefix(prefix + "HI")[0] == tuple(sel)


def parse_one(sent: bytes, received: bytes, chunk: int = 0) -> codec.Event:
    p = codec.ReplyParser()
    p.expect_reply(sent)
    events: list[codec.Event] = []
    pieces = [received[i:i + chunk] for i in range(0, len(received), chunk)] if chunk else [
        received]
    for piece in pieces:
        events += p.feed(piece)
    assert len(events) == 1
    return events[0]


@pytest.mark.parametrize("chunk", [0, 1, 3])
@pytest.mark.parametrize("cr_echo", [b"\r", b""])
def test_reply_with_and_without_the_cr_echo_in_any_chunking(chunk: int, cr_echo: bytes) -> None:
    wire = b"FGET P" + cr_echo + b"\n\r17800 17800 0 3150\n\r=> "
    reply = parse_one(b"FGET P\r", wire, chunk)
    assert isinstance(reply, codec.Reply)
    assert reply.values() == (17800, 17800, 0, 3150) and reply.error is None


def test_error_reply_and_no_data_reply() -> None:
    err = parse_one(b"123C\r", b"123C\r\n\rERR 16\n\r=> ")
    assert isinstance(err, codec.Reply) and err.error == 16
    ok = parse_one(b"HI\r", b"HI\r\n\r=> ")
    assert isinstance(ok, codec.Reply) and ok.error is None and ok.lines == ()


def test_leftover_bytes_after_the_prompt_are_kept() -> None:
    p = codec.ReplyParser()
    p.expect_reply(b"T\r")
    assert p.feed(b"T\r\n\r=> T\r") and p.leftover == b"T\r"


@pytest.mark.parametrize(("wire", "message"), [
    (b"1FGXT P", "echo mismatch after b'1FG'"),  # wrong echo
    (b"1FGET P\r\n\r\xff\n\r=> ", "unexpected byte"),  # non-ASCII
    (b"1FGET P\r\n\rERR x\n\r=> ", "malformed error"),
])
def test_protocol_errors(wire: bytes, message: str) -> None:
    p = codec.ReplyParser()
    p.expect_reply(b"1FGET P\r")
    with pytest.raises(ProtocolError, match=re.escape(message)):
        p.feed(wire)
    assert not p.busy


def test_values_that_are_not_integers() -> None:
    reply = parse_one(b"FGET P\r", b"FGET P\r\n\rhello\n\r=> ")
    assert isinstance(reply, codec.Reply)
    with pytest.raises(ProtocolError, match="not integers"):
        reply.values()


def test_unsolicited_bytes_and_overlong_replies() -> None:
    with pytest.raises(ProtocolError, match="unexpected"):
        codec.ReplyParser().feed(b"x")
    p = codec.ReplyParser(max_reply_bytes=16)
    p.expect_reply(b"T\r")
    with pytest.raises(ProtocolError, match="longer"):
        p.feed(b"T\r" + b"1" * 40)


def test_resync_accepts_a_banner_and_leftovers() -> None:
    p = codec.ReplyParser()
    p.expect_resync()
    events = p.feed(b"junk\xff\n\rBarrettHand Firmware 4.4\n\r=> ")
    assert events == [codec.Reply(b"", ())]


KH = codec.LoopConfig(motors=(1, 2, 3), lcv=True, lcpg=True, lfv=False, lfs=True, lfap=True)


def test_kh_realtime_blocks() -> None:
    controls = {1: codec.MotorControl(5, 1), 2: codec.MotorControl(-5, 2),
                3: codec.MotorControl(127, 255)}
    assert codec.encode_control(KH, "C", controls) == b"C\x05\x01\xfb\x02\x7f\xff"
    assert codec.decode_control(KH, b"\x05\x01\xfb\x02\x7f\xff") == controls
    assert codec.encode_control(KH, "a") == b"a"
    # feedback: (SG, P high, P low) x 3 = 9 bytes
    assert KH.feedback_len == 9 and KH.control_len == 6
    fb = codec.decode_feedback(KH, bytes([10, 0x45, 0x88, 20, 0, 1, 255, 0xFF, 0xFF]))
    assert fb.motors[1].strain == 10 and fb.motors[1].position == 17800
    assert fb.motors[2].position == 1 and fb.motors[3].position == 65535
    assert fb.motors[1].velocity is None and fb.temperature is None
    assert KH.fset_values()["LFV"] == 0 and KH.fset_values()["LCPG"] == 1


@pytest.mark.parametrize("width", [1, 2])
def test_feedback_round_trip_with_every_item(width: int) -> None:
    cfg = codec.LoopConfig((1, 4), lfdp=True, lfbp=True, lfain=True, lct=True, lft=True,
                           lft_width=width)
    motors = {1: codec.MotorFeedback(-3, 200, 17000, -128, 9000, 7),
              4: codec.MotorFeedback(127, 255, 3150, 127, 0, 0)}
    data = codec.encode_feedback(cfg, motors, -5)
    assert len(data) == cfg.feedback_len == 2 * 8 + width
    assert codec.decode_feedback(cfg, data) == codec.Feedback(motors, -5)
    ctl = {1: codec.MotorControl(-1, 0, -300), 4: codec.MotorControl(1, 2, 300)}
    assert codec.decode_control(cfg, codec.encode_control(cfg, "c", ctl)[1:]) == ctl


def test_realtime_parser_events() -> None:
    p = codec.ReplyParser()
    p.expect_loop(b"123LOOP\r")
    assert p.feed(b"123LOOP\r*") == [codec.LoopEntered(b"123LOOP")]
    p.expect_block(9)
    assert p.feed(b"*\x01\x02\x03") == []
    assert p.feed(b"\x04\x05\x06\x07\x08\x09") == [codec.LoopReply(bytes(range(1, 10)))]
    p.expect_block(0)
    assert p.feed(b"*") == [codec.LoopReply(b"")]
    p.expect_block(9)
    assert p.feed(b"\n\rERR 7\n\r=> ") == [codec.Reply(b"", (), 7)]
    p.expect_block(2)
    with pytest.raises(ProtocolError, match="expected '\\*'"):
        p.feed(b"?")


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200), st.sampled_from(["reply", "loop", "block", "resync", "none"]))
def test_fuzz_parser_raises_only_protocol_errors(data: bytes, mode: str) -> None:
    p = codec.ReplyParser(max_reply_bytes=64)
    if mode == "reply":
        p.expect_reply(b"1FGET P\r")
    elif mode == "loop":
        p.expect_loop(b"123LOOP\r")
    elif mode == "block":
        p.expect_block(4)
    elif mode == "resync":
        p.expect_resync()
    try:
        for ev in p.feed(data):
            if isinstance(ev, codec.Reply):
                with contextlib.suppress(ProtocolError):
                    ev.values()
    except ProtocolError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 30000), min_size=1, max_size=4), st.booleans())
def test_fuzz_well_formed_replies_round_trip(values: list[int], cr: bool) -> None:
    wire = b"FGET P" + (b"\r" if cr else b"") + b"\n\r" + " ".join(map(str, values)).encode() \
        + b"\n\r=> "
    reply = parse_one(b"FGET P\r", wire)
    assert isinstance(reply, codec.Reply) and reply.values() == tuple(values)
