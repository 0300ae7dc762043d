"""Logging setup with structlog.

On a terminal the events are rendered for people (key=value lines, coloured unless
``NO_COLOR`` is set). Under systemd
(``JOURNAL_STREAM`` or ``INVOCATION_ID`` set) each event is one JSON line behind a syslog
priority prefix ``<N>``, which journald turns into the entry's priority (sd-daemon(3)), so
``journalctl -p warning`` and ``journalctl -o cat | jq`` both work. Events go to stderr,
unbuffered, so stdout stays free for command output.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from collections.abc import MutableMapping
from typing import Any, TextIO

import structlog

# syslog priorities of sd-daemon(3): <2> crit, <3> err, <4> warning, <6> info, <7> debug.
PRIORITY = {"critical": 2, "exception": 3, "error": 3, "warning": 4, "info": 6, "debug": 7}


def under_systemd(env: MutableMapping[str, str] | None = None) -> bool:
    """True when the process was started by systemd (its journal is our stderr)."""
    env = os.environ if env is None else env
    return bool(env.get("JOURNAL_STREAM") or env.get("INVOCATION_ID"))


def use_colour(stream: TextIO, env: MutableMapping[str, str] | None = None) -> bool:
    """Colours only on a terminal, and never when ``NO_COLOR`` is set (no-color.org)."""
    env = os.environ if env is None else env
    return bool(stream.isatty()) and not env.get("NO_COLOR")


def journald_json(_logger: Any, _name: str, event: MutableMapping[str, Any]) -> str:
    """Final renderer: ``<prio>{json}`` with the priority taken from the event's level."""
    prio = PRIORITY.get(str(event.get("level", "info")), 6)
    return f"<{prio}>{json.dumps(event, default=str, separators=(',', ':'))}"


def setup(level: str = "info", *, json_lines: bool | None = None,
          stream: TextIO | None = None) -> None:
    """Configure structlog once for the process.

    ``json_lines`` None means: JSON when under systemd or when the stream is not a terminal,
    the console renderer otherwise.
    """
    out = stream if stream is not None else sys.stderr
    if json_lines is None:
        json_lines = under_systemd() or not out.isatty()
    numeric = logging.getLevelNamesMapping().get(level.upper(), logging.INFO)
    processors: list[Any] = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
    ]
    if json_lines:
        processors += [structlog.processors.dict_tracebacks, journald_json]
    else:
        processors += [structlog.dev.ConsoleRenderer(colors=use_colour(out))]
    structlog.configure(
        processors=processors,
        wrapper_class=structlog.make_filtering_bound_logger(numeric),
        logger_factory=structlog.PrintLoggerFactory(file=out),
        cache_logger_on_first_use=False,
    )


def get(name: str) -> Any:
    """A lazy logger carrying ``component=name``: it follows ``setup`` even when made earlier."""
    return structlog.get_logger(component=name)
