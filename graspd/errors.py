"""The graspd error tree.

Every error a user can cause or a device can raise is one of these, so the CLI and the
daemon turn them into a one-line message instead of a traceback::

    GraspdError
     ├── ConfigError          bad config file, unknown key, value out of range
     ├── InputError           missing/unreadable/empty image, bad command-line value
     └── HandError            anything from a hand driver
          ├── CommunicationError   the link is gone or unusable (port closed, bus-off)
          ├── HandTimeoutError     no (complete) answer within the deadline (+ TimeoutError)
          ├── ProtocolError        bytes or frames that do not parse as the protocol says
          └── HandFaultError       the hand answered, and what it said is a fault (ERR n,
                                   over-temperature, puck not awake, wrong firmware ids)
"""

from __future__ import annotations

from collections.abc import Iterable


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


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest known name, or ``""`` when none is close."""
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
