"""``python -m graspd.daemon.safe_stop --config F``: stop the hand's motors from a fresh process.

systemd runs it as ``ExecStopPost=`` after every stop of the service, clean or not (crash,
OOM kill, watchdog abort), so the fingers are left stopped even when the daemon could not say
so itself (``systemd/graspd.service``). It opens the configured port or bus, sends the stop and
exits; it never initialises, moves or waits for the hand:

* BH8-262: Ctrl-C (leaves RealTime mode if the hand was in it), then ``T`` (all motors off).
* BH8-280: ``MODE = 0`` (idle) to the hand group, which every puck obeys.

With ``hand.fake = true`` there is nothing to stop (the fake lived inside the daemon). Exit
status 0 when the stop was sent, 1 with a one-line error when the port or bus cannot be
opened (systemd logs it; the hardware E-stop is the safety-rated path, not this).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from graspd.config import Config, HandConfig, load_config
from graspd.errors import CommunicationError, GraspdError
from graspd.kinematics import HandModel
from graspd.protocol import bh262 as bh262_codec
from graspd.protocol import bh280 as bh280_codec

MODE_PROPERTY = "MODE"


def bh262_stop_bytes() -> bytes:
    """What stops a BH8-262 from any mode: leave RealTime, then terminate every motor."""
    return bh262_codec.CTRL_C + bh262_codec.STOP


def bh280_stop_frame(host_id: int) -> tuple[int, bytes]:
    """CAN id and payload of ``SET MODE = 0`` to the hand group."""
    prop = bh280_codec.MOTOR_TABLE.id_of(MODE_PROPERTY)
    return (bh280_codec.group_id(bh280_codec.Group.HAND, host_id),
            bh280_codec.encode_set(prop, bh280_codec.Mode.IDLE, wide=False))


def stop_serial(hand: HandConfig, settle_s: float = 0.2) -> None:
    import serial

    try:
        port = serial.serial_for_url(hand.serial.port, baudrate=hand.serial.baud, timeout=settle_s,
                                     write_timeout=1.0)
    except (serial.SerialException, OSError, ValueError) as err:
        raise CommunicationError(f"safe stop: cannot open {hand.serial.port}: {err}") from err
    try:
        port.write(bh262_codec.CTRL_C)
        port.flush()
        time.sleep(settle_s)  # let the hand leave RealTime before the supervisory T
        port.reset_input_buffer()
        port.write(bh262_codec.STOP)
        port.flush()
        port.read(64)  # the echo and prompt, if the hand is there; not waited for beyond this
    except (serial.SerialException, OSError) as err:
        raise CommunicationError(f"safe stop: writing to {hand.serial.port} failed: {err}") \
            from err
    finally:
        port.close()


def stop_can(hand: HandConfig) -> None:
    import can

    can_id, data = bh280_stop_frame(hand.can.host_id)
    try:
        bus = can.Bus(interface=hand.can.interface, channel=hand.can.channel,
                      bitrate=hand.can.bitrate)
    except (can.CanError, OSError, ValueError) as err:
        raise CommunicationError(
            f"safe stop: cannot open CAN {hand.can.interface}:{hand.can.channel}: {err}") \
            from err
    try:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False),
                 timeout=1.0)
    except (can.CanError, OSError) as err:
        raise CommunicationError(f"safe stop: sending on {hand.can.channel} failed: {err}") \
            from err
    finally:
        bus.shutdown()


def safe_stop(cfg: Config) -> str:
    """Send the stop the config's hand understands; returns what was done."""
    hand = cfg.hand
    if hand.fake:
        return "fake hand: nothing to stop outside the daemon"
    if hand.model is HandModel.BH8_262:
        stop_serial(hand)
        return f"sent Ctrl-C, T to {hand.serial.port}"
    stop_can(hand)
    return f"sent MODE=0 to the hand group on {hand.can.interface}:{hand.can.channel}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspd.daemon.safe_stop",
                                     description="Stop the hand's motors (systemd ExecStopPost).")
    parser.add_argument("--config", help="graspd TOML config (default: built-in defaults)")
    args = parser.parse_args(argv)
    try:
        print(f"graspd safe stop: {safe_stop(load_config(args.config))}")
    except GraspdError as err:
        print(f"graspd safe stop: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
