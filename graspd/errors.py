"""The graspd error tree.

Every error a user can cause or a device can raise is one of these, so the CLI and the
daemon turn them into a one-line message instead of a traceback (the daemon's socket codes
for them: :meth:`graspd.daemon.methods.SocketMethods.error_reply`, the table in
``docs/socket-protocol.md``)::

    GraspdError
     ├── ConfigError          bad config file, unknown key, value out of range
     ├── InputError           missing/unreadable/empty image, bad command-line value
     ├── HandError            anything from a hand driver
     │    ├── CommunicationError   the link is gone or unusable (port closed, bus-off)
     │    ├── HandTimeoutError     no (complete) answer within the deadline (+ TimeoutError)
     │    ├── ProtocolError        bytes or frames that do not parse as the protocol says
     │    └── HandFaultError       the hand answered, and what it said is a fault (ERR n,
     │                             over-temperature, puck not awake, wrong firmware ids)
     ├── ArmError             the arm failed, refused a move, or its controller is gone
     │    └── ArmTimeoutError      a move did not finish within its deadline (+ TimeoutError)
     ├── CameraError          the frame source cannot be opened or stopped delivering
     │    └── SourceEnded          a finite source (replay without looping) has no more frames
     └── Refused              the executor will not carry out a request; nothing moved
                              (``why``: a :class:`Refusal`)

Defined elsewhere, on purpose:

* ``graspd.rpc`` (``RpcError``, ``BadRequest``, ``BindError``, ``LinkLost``,
  ``DaemonUnavailable``, ``RemoteError``): the control-socket layer knows no graspd domain, so
  its errors derive from ``Exception`` only; the daemon turns ``BindError`` into a
  ``GraspdError``, and ``graspctl`` prints the client's errors as one line.
* ``graspd.daemon.executor.StepFailed``: private to the executor, never leaves it (a failed
  step becomes the FAULT state's reason).
* ``graspd.fake`` (``SimFault``, ``_Unplugged``): the fake hand's own signals inside its
  thread; what a client sees of them is the device's answer on the wire (ERR n, silence).
"""

from __future__ import annotations

import enum


class GraspdError(Exception):
    """Base of every graspd error; its message is one line meant for a user."""


class ConfigError(GraspdError):
    """A configuration file or value is invalid; the message names the key."""


class InputError(GraspdError):
    """An input (image, argument, request) is unusable; the message says why."""


class HandError(GraspdError):
    """Raised by a hand driver; subclasses say what went wrong."""


class CommunicationError(HandError):
    """The transport failed: port closed, device unplugged, CAN bus-off."""


class HandTimeoutError(HandError, TimeoutError):
    """The hand did not answer (completely) within the deadline."""


class ProtocolError(HandError):
    """Bytes or frames that do not follow the Barrett protocol."""


class HandFaultError(HandError):
    """The hand reported a fault, or failed a check the driver requires."""


class ArmError(GraspdError):
    """The arm failed, refused a move, or the link to its controller is gone."""


class ArmTimeoutError(ArmError, TimeoutError):
    """A move did not finish within its deadline."""


class CameraError(GraspdError):
    """The frame source cannot be opened or stopped delivering frames."""


class SourceEnded(CameraError):
    """A finite source (replay without looping) has no more frames."""


class Refusal(enum.StrEnum):
    """Why the executor refused a request without anything moving."""

    ESTOP = "estop"  # E-stop latched
    BUSY = "busy"  # something is moving
    STATE = "state"  # not in a state where this applies
    TARGET = "target"  # the configuration cannot be executed


class Refused(GraspdError):
    """A request the executor will not carry out; nothing was changed."""

    def __init__(self, why: Refusal, message: str) -> None:
        super().__init__(message)
        self.why = why
