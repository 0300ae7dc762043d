"""A check that the tests which open a pty or start a process carry the marker that says so;
the skip of the ``ros`` tests where rclpy is not installed; and a private state directory
(where the execution log goes by default) for the whole run; the planner's numba kernels
compiled before the first test; hypothesis's profiles.

The property tests draw the same examples on every run (profile ``deterministic``, the
default), so a run's result does not depend on its seed: a rare counterexample fails every
run or none. ``pytest --hypothesis-profile=explore`` draws new ones each run (to hunt; a
counterexample found becomes a regression test with its example written out).

The markers ``pty``, ``subprocess`` and ``slow`` are registered (with ``--strict-markers``)
in pyproject.toml's ``[tool.pytest.ini_options]``. So ``pytest -m "not pty and not
subprocess"`` runs where neither exists, and ``-m "not slow"`` gives a quick loop. A test
that opens a pty or starts a process without its marker fails, so the selections stay true.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
from collections.abc import Callable, Generator
from typing import Any

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")

_used: set[str] = set()


@pytest.fixture(autouse=True, scope="session")
def _private_state_directory(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The execution log's default place is the user's state directory: during the tests
    (and in the processes they start) it is a temporary one."""
    os.environ.pop("STATE_DIRECTORY", None)
    os.environ["XDG_STATE_HOME"] = str(tmp_path_factory.mktemp("state"))


@pytest.fixture(autouse=True)
def _kernels_as_the_test_found_them(monkeypatch: pytest.MonkeyPatch) -> None:
    """A test that plans with planner.kernels = "numba" loads the kernels for the process;
    put the status back after it, so that "auto" keeps meaning numpy in the tests that follow
    (the order of the tests does not choose their code path)."""
    from graspd.planner import kernels

    monkeypatch.setattr(kernels, "_status", kernels._status)
    monkeypatch.setattr(kernels, "_loader", kernels._loader)


def pytest_configure(config: pytest.Config) -> None:
    """Note each pty opened and each process started, for the running test."""
    _record(os, "openpty", "pty")
    _record(subprocess.Popen, "__init__", "subprocess")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the planner's numba kernels (when installed) into numba's disk cache before any
    test starts a daemon, whose planner worker loads them at start ("auto") and would
    otherwise compile them (~50 s) while the test waits for its first plan. This process
    does not load them for itself, so "auto" keeps the numpy path in the tests' own plans."""
    if importlib.util.find_spec("numba") is not None:
        from graspd.planner import kernels

        kernels.compile_all()


def _record(owner: Any, name: str, marker: str) -> None:
    """Wrap ``owner.name`` so that a call notes ``marker`` as used by the running test."""
    original: Callable[..., Any] = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        _used.add(marker)
        return original(*args, **kwargs)

    setattr(owner, name, wrapper)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the ``ros`` tests, saying why, when this Python has no rclpy."""
    if importlib.util.find_spec("rclpy") is not None:
        return
    skip = pytest.mark.skip(reason="rclpy is not installed: pip install 'graspd[ros]' "
                                   "(.ci/run runs these in its ROS venv)")
    for item in items:
        if item.get_closest_marker("ros") is not None:
            item.add_marker(skip)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Generator[None, None, None]:
    # Fixtures run in setup: a pty opened by a fixture counts for the tests that use it.
    yield
    missing = sorted(m for m in _used if item.get_closest_marker(m) is None)
    _used.clear()
    if missing:
        pytest.fail(f"{item.nodeid} uses {', '.join(missing)} but is not marked "
                    f"{' / '.join(f'@pytest.mark.{m}' for m in missing)}", pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Generator[None, None, None]:
    _used.clear()
    yield
