"""The execution log database: open (WAL), record one execution per transaction, query.

A kill -9 at any moment loses at most the row being written: each execution is one
``INSERT`` in its own transaction, the journal is the write-ahead log (``journal_mode=WAL``).
With ``durable`` (the default: the daemon's and the demo's log) ``synchronous=FULL`` syncs the
WAL at every commit, so a recorded execution also survives a power cut; trials, whose log can be
made again, pass ``durable=False`` (``synchronous=NORMAL``: a committed row survives the process
dying, a power cut may lose the last few, never the file's integrity).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import sqlite3
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from graspd.errors import InputError
from graspd.history.schema import COLUMN_NAMES, DDL, SCHEMA_VERSION, VERDICTS, Row, json_key


def default_path() -> Path:
    """``$STATE_DIRECTORY/history.sqlite3`` under systemd (``StateDirectory=graspd``), else
    ``$XDG_STATE_HOME/graspd/`` or ``~/.local/state/graspd/``."""
    state = os.environ.get("STATE_DIRECTORY")
    if state:
        return Path(state.split(":")[0]) / "history.sqlite3"
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "graspd" / "history.sqlite3"


def log_path(configured: str) -> str:
    """The log file: ``[history] path`` when set, else :func:`default_path`."""
    return configured or str(default_path())


def now_utc() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


class ExecutionLog:
    """One open log database (one connection; use from one thread)."""

    def __init__(self, path: str | Path, *, create: bool = True, durable: bool = True) -> None:
        self.path = Path(path)
        if not create and not self.path.exists():
            raise InputError(f"history: no log at {self.path}")
        try:
            if create:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, isolation_level=None, timeout=10.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
            self._migrate()
        except sqlite3.DatabaseError as err:
            raise InputError(f"history: {self.path} is not a graspd log: {err}") from None
        except OSError as err:
            raise InputError(f"history: cannot open {self.path}: {err.strerror or err}"
                             ) from None

    def _migrate(self) -> None:
        with self._transaction():
            for statement in DDL:
                self._db.execute(statement)
            got = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'"
                                   ).fetchone()
            if got is None:
                self._db.execute("INSERT INTO meta VALUES ('schema_version', ?)",
                                 (str(SCHEMA_VERSION),))
            elif int(got[0]) > SCHEMA_VERSION:
                raise InputError(f"history: {self.path} has schema version {got[0]}; this "
                                 f"graspd reads up to {SCHEMA_VERSION}")

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[None]:
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ExecutionLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- writing -------------------------------------------------------------------------

    def record(self, row: Row) -> int:
        """Insert one execution in its own transaction; returns its id."""
        values = encode(row)
        with self._transaction():
            cur = self._db.execute(
                f"INSERT INTO executions ({', '.join(COLUMN_NAMES)}) VALUES "
                f"({', '.join('?' for _ in COLUMN_NAMES)})", values)
        return int(cur.lastrowid or 0)

    # ---- reading -------------------------------------------------------------------------

    def count(self) -> int:
        return int(self._db.execute("SELECT count(*) FROM executions").fetchone()[0])

    def rows(self, last: int | None = None, source: str | None = None) -> list[Row]:
        """Executions oldest first (the ``last`` N when given), decoded."""
        where, args = ("WHERE source = ?", [source]) if source else ("", [])
        params: list[Any] = list(args)
        sql = f"SELECT id, {', '.join(COLUMN_NAMES)} FROM executions {where} ORDER BY id"
        if last is not None:
            sql = f"SELECT * FROM ({sql} DESC LIMIT ?) ORDER BY id"
            params.append(last)
        return [decode(r) for r in self._db.execute(sql, params)]

    def summary(self) -> dict[str, Any]:
        """Counts and success rates by object, by source and by verdict."""
        out: dict[str, Any] = {"executions": self.count(), "by_verdict": {}}
        for verdict, n in self._db.execute(
                "SELECT verdict, count(*) FROM executions GROUP BY verdict"):
            out["by_verdict"][verdict] = n
        for key in ("object", "source"):
            groups: dict[str, Any] = {}
            for name, n, held in self._db.execute(
                    f"SELECT {key}, count(*), sum(verdict = 'held') FROM executions "
                    f"GROUP BY {key} ORDER BY {key}"):
                groups[name] = {"executions": n, "held": held,
                                "success": round(held / n, 4) if n else 0.0}
            out[f"by_{key}"] = groups
        return out

    def integrity(self) -> str:
        """``PRAGMA integrity_check``: "ok" for a sound file."""
        return str(self._db.execute("PRAGMA integrity_check").fetchone()[0])


def encode(row: Row) -> list[Any]:
    """Column values of ``row`` in COLUMN_NAMES order (JSON columns serialised)."""
    verdict = row.get("verdict")
    if verdict not in VERDICTS:
        raise ValueError(f"history: verdict must be one of {', '.join(VERDICTS)}, not "
                         f"{verdict!r}")
    values: list[Any] = []
    for column in COLUMN_NAMES:
        v = row.get(json_key(column))
        if column == "time_utc" and v is None:
            v = now_utc()
        if column.endswith("_json") and v is not None:
            v = json.dumps(v, separators=(",", ":"))
        values.append(v)
    return values


def decode(record: Sequence[Any]) -> Row:
    row: Row = {"id": record[0]}
    for column, v in zip(COLUMN_NAMES, record[1:], strict=True):
        row[json_key(column)] = json.loads(v) if column.endswith("_json") and v else v
    return row
