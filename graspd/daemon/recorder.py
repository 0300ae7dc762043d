"""Every grasp the daemon (or the demo) executes, written to the execution log.

The service tells the recorder which plan and configuration an action executes when it
starts it; the executor's events give the rest: the contacts the fake world resolved as the
grasp begins LIFTING (the fake world only), and the finished action (verdict, reason, step
timings, readings). One row per grasp, one transaction each (docs/history.md). A log that
cannot be opened or written is a warning, never a reason to stop grasping.
"""

from __future__ import annotations

import sqlite3
from typing import Any

from graspd import logs
from graspd.config import Config
from graspd.drivers.factory import FakeFacts
from graspd.errors import GraspdError
from graspd.history.log import ExecutionLog, log_path
from graspd.history.record import execution_row
from graspd.plan import Configuration, Plan

log = logs.get("history")


class Recorder:
    """Builds and writes the log row of each grasp action (see the module doc)."""

    def __init__(self, cfg: Config, source: str, facts: FakeFacts | None = None,
                 object_name: str | None = None) -> None:
        self.source = source
        self.facts = facts or FakeFacts()
        self.object_name = object_name
        self.log: ExecutionLog | None = None
        self.path = log_path(cfg.history.path)
        self._started: dict[int, tuple[Plan, Configuration, int | None]] = {}
        self._contacts: dict[int, list[dict[str, Any]]] = {}
        if cfg.history.enabled:
            try:
                self.log = ExecutionLog(self.path)
            except GraspdError as err:
                log.warning("history_disabled", reason=str(err))

    def started(self, action: int, plan: Plan, c: Configuration, frame_id: int | None) -> None:
        """``action`` executes configuration ``c`` of ``plan`` (made on ``frame_id``)."""
        self._started[action] = (plan, c, frame_id)

    def on_event(self, topic: str, params: Any) -> None:
        """The executor's listener events (call from the service's listener); a failure here
        is logged, never raised into the executor's reporting."""
        try:
            self._on_event(topic, params)
        except Exception as err:  # the log must never stop the daemon from reporting
            log.error("history_record_failed", reason=f"{type(err).__name__}: {err}")

    def _on_event(self, topic: str, params: Any) -> None:
        if topic != "action":
            return
        action = params.get("action")
        if action not in self._started:
            return
        contacts = self.facts.contacts
        if params.get("event") == "step" and params.get("state") == "LIFTING":
            if contacts is not None:
                self._contacts[action] = contacts()
            return
        if params.get("event") != "done":
            return
        plan, c, frame_id = self._started.pop(action)
        actual = self._contacts.pop(action, None)
        if actual is None and contacts is not None:
            actual = contacts()
        row = execution_row(self.source, plan, c, params, object_name=self._name(plan, c),
                            frame_id=frame_id, actual_contacts=actual, mu=self.facts.mu,
                            pose_error=self.facts.pose_error)
        self.write(row)

    def write(self, row: dict[str, Any]) -> None:
        if self.log is None:
            return
        try:
            self.log.record(row)
        except (sqlite3.Error, ValueError) as err:
            log.warning("history_write_failed", path=self.path, reason=str(err))

    def _name(self, plan: Plan, c: Configuration) -> str:
        if self.object_name and len(plan.objects) == 1:
            return self.object_name
        return f"object {c.object}"

    def close(self) -> None:
        if self.log is not None:
            self.log.close()
            self.log = None
