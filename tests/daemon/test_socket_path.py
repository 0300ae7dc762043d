"""A socket path no Unix socket can have is a one-line error before anything starts."""

from __future__ import annotations

import pytest

from graspd.config import Config
from graspd.daemon.service import socket_path
from graspd.errors import InputError


@pytest.mark.parametrize(("path", "message"), [
    ("/tmp/a\0b", "must not contain a NUL"),
    ("/tmp/" + "a" * 103, "is 108 bytes; a Unix socket path has at most 107"),
])
def test_impossible_socket_paths_are_refused(path: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        socket_path(Config(), path)


def test_the_longest_possible_path_is_accepted() -> None:
    assert len(str(socket_path(Config(), "/tmp/" + "a" * 102))) == 107
