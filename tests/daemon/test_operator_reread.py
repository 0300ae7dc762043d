"""Operator membership is looked up on every operator request: a removal takes effect at once."""

from __future__ import annotations

import grp
import pwd
from types import SimpleNamespace

import pytest

from graspd.config import Config
from graspd.daemon import methods
from graspd.rpc.server import Peer


def test_removing_a_user_from_the_operator_group_takes_effect_without_a_restart(
        monkeypatch: pytest.MonkeyPatch) -> None:
    user = pwd.getpwuid(65534)  # nobody: neither root nor the daemon's own uid
    members = [user.pw_name]

    def getgrnam(name: str) -> grp.struct_group:
        assert name == "graspd-operator"
        return grp.struct_group(("graspd-operator", "x", 4242, list(members)))

    monkeypatch.setattr(methods.grp, "getgrnam", getgrnam)
    access = methods.SocketMethods(SimpleNamespace(cfg=Config()))  # type: ignore[arg-type]
    peer = Peer(client=1, pid=1, uid=user.pw_uid, gid=user.pw_gid)
    assert access.authorize(peer)
    members.clear()
    assert not access.authorize(peer)
    assert access.authorize(Peer(client=2, pid=1, uid=user.pw_uid, gid=4242))  # primary group
