"""Output into a closed pipe (``graspd plan --json | head``) ends quietly, as in C tools."""

from __future__ import annotations

import os
import sys

EXIT_SIGPIPE = 128 + 13  # what a shell reports for a process killed by SIGPIPE


def stdout_closed() -> int:
    """Point stdout at /dev/null (so the interpreter's final flush does not raise again) and
    return the exit status of a process the pipe's reader left."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)
    return EXIT_SIGPIPE
