"""The sweep's results: one SQLite row per finished case, committed as soon as the case ends.

SQLite (the standard library's ``sqlite3``) rather than Parquet: a finished case is one ``INSERT`` in its own
transaction, atomic and durable on its own, so an interrupted sweep loses at most the cases still running and
resumes from the rows present; Parquet files are immutable and would need one file per case or a rewrite per case.
The journal is WAL, so a report can read the table while the sweep writes it. Only the process that runs the sweep
writes (the workers return their rows to it).

Table ``cases``: ``key`` (sha256 of the case's canonical JSON, primary key), ``study``, ``params`` (the case, JSON),
``status``, ``error``, ``metrics`` (JSON; NaN kept as ``NaN``), ``elapsed`` [s], ``worker`` (host:pid),
``attempts`` (how many times it was submitted), ``warnings`` (JSON list), ``finished`` (UTC, ISO 8601).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path

_SCHEMA = """
CREATE TABLE IF NOT EXISTS cases (
    key TEXT PRIMARY KEY,
    study TEXT NOT NULL,
    params TEXT NOT NULL,
    status TEXT NOT NULL,
    error TEXT NOT NULL,
    metrics TEXT NOT NULL,
    elapsed REAL NOT NULL,
    worker TEXT NOT NULL,
    attempts INTEGER NOT NULL,
    warnings TEXT NOT NULL,
    finished TEXT NOT NULL
)
"""


class Store:
    """The SQLite table of a sweep's rows (created if missing).

    Args:
        path: the database file (its folder is created).

    Raises:
        ValueError: ``path`` is a folder or not a SQLite database.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"store: {self.path} is a folder, expected a database file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, timeout=30.0)
        try:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute(_SCHEMA)
            self._db.commit()
        except sqlite3.DatabaseError as err:
            self._db.close()
            raise ValueError(f"store: {self.path} is not a sweep database ({err})") from None

    def close(self) -> None:
        """Close the connection."""
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def put(self, key: str, study: str, case: dict, row: dict, attempts: int) -> None:
        """Store one finished case (replacing an earlier row of the same key), committed at once."""
        finished = datetime.now(UTC).isoformat(timespec="seconds")
        with self._db:
            self._db.execute(
                "INSERT OR REPLACE INTO cases VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    key,
                    study,
                    json.dumps(case, sort_keys=True),
                    row["status"],
                    row.get("error", ""),
                    json.dumps(row.get("metrics", {}), sort_keys=True),
                    float(row.get("elapsed", 0.0)),
                    str(row.get("worker", "")),
                    attempts,
                    json.dumps(row.get("warnings", [])),
                    finished,
                ),
            )

    def rows(self, keys: Iterable[str] | None = None) -> list[dict]:
        """Rows as dicts (``params``, ``metrics`` and ``warnings`` decoded), sorted by key.

        Args:
            keys: only these keys (all rows by default).
        """
        cursor = self._db.execute("SELECT * FROM cases ORDER BY key")
        names = [d[0] for d in cursor.description]
        wanted = None if keys is None else set(keys)
        out = []
        for values in cursor:
            row = dict(zip(names, values, strict=True))
            if wanted is not None and row["key"] not in wanted:
                continue
            for name in ("params", "metrics", "warnings"):
                row[name] = json.loads(row[name])
            out.append(row)
        return out
