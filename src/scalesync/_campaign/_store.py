"""The campaign store: SQLite in WAL mode, written by the driver only.

One row per run, keyed on (run key, config hash), committed in its own transaction as
soon as the result arrives: a driver killed at any moment loses at most the runs in
flight. The ``meta`` table records the campaign file, its name, and the versions of
scalesync and its dependencies.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .._errors import ScalesyncError
from ._run import RECORD_FIELDS

__all__ = ["Store"]

_TYPES = {
    "n_agents": "INTEGER",
    "n_edges": "INTEGER",
    "rep": "INTEGER",
    "converged": "INTEGER",
    "n_steps": "INTEGER",
    "nfev": "INTEGER",
    "njev": "INTEGER",
    "ic_magnitude": "REAL",
    "rho": "REAL",
    "sampling_period": "REAL",
    "input_delay": "REAL",
    "communication_delay": "REAL",
    "link_failure": "REAL",
    "final_error": "REAL",
    "peak_error": "REAL",
    "settling_time": "REAL",
    "floor": "REAL",
    "input_floor": "REAL",
    "saturated_fraction": "REAL",
    "sim_time": "REAL",
    "wall_time": "REAL",
    "accuracy": "REAL",
}


class Store:
    """A campaign's results on disk (``<folder>/campaign.sqlite``)."""

    FILENAME = "campaign.sqlite"

    def __init__(self, folder: str | Path, *, create: bool = True) -> None:
        self.folder = Path(folder)
        self.path = self.folder / self.FILENAME
        if self.folder.exists() and not self.folder.is_dir():
            raise ScalesyncError(f"{self.folder} is a file, not a results folder")
        if not create and not self.path.is_file():
            # reading never creates a store
            raise FileNotFoundError(
                f"{self.folder} holds no campaign store ({self.FILENAME}): pass the --out "
                "folder of a `scalesync sweep`"
            )
        if create:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, timeout=30.0)
        else:  # read only: a file that is not a store is left exactly as it was
            self._db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = {
                r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise ScalesyncError(
                f"{self.path} is not a campaign store ({exc}): move it away, or pass another "
                "folder"
            ) from exc
        if tables - {"runs", "meta"} or (tables and "runs" not in tables):
            self._db.close()
            raise ScalesyncError(
                f"{self.path} is an SQLite file of something else (tables "
                f"{sorted(tables)}), not a campaign store: move it away, or pass another folder"
            )
        if not create:
            if "runs" not in tables:
                self._db.close()
                raise FileNotFoundError(
                    f"{self.folder} holds no campaign store ({self.path.name} is empty)"
                )
            return
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        cols = ", ".join(f"{f} {_TYPES.get(f, 'TEXT')}" for f in RECORD_FIELDS)
        with self._db:
            self._db.execute(
                f"CREATE TABLE IF NOT EXISTS runs ({cols}, finished_at REAL, "
                "PRIMARY KEY (key, config_hash))"
            )
            self._db.execute("CREATE TABLE IF NOT EXISTS meta (k TEXT PRIMARY KEY, v TEXT)")
            # a store written by an older version lacks the newer fields: add them (NULL)
            have = self._columns()
            for f in RECORD_FIELDS:
                if f not in have:
                    self._db.execute(f"ALTER TABLE runs ADD COLUMN {f} {_TYPES.get(f, 'TEXT')}")

    def _columns(self) -> set[str]:
        return {row[1] for row in self._db.execute("PRAGMA table_info(runs)")}

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_meta(self, values: dict[str, Any]) -> None:
        with self._db:
            self._db.executemany(
                "INSERT OR REPLACE INTO meta (k, v) VALUES (?, ?)",
                [(k, v if isinstance(v, str) else json.dumps(v)) for k, v in values.items()],
            )

    def meta(self) -> dict[str, str]:
        try:
            return dict(self._db.execute("SELECT k, v FROM meta").fetchall())
        except sqlite3.OperationalError:  # a read-only store of an older version: no meta
            return {}

    def claim(self, name: str) -> None:
        """Make sure this store belongs to campaign ``name`` (or to none yet).

        Raises
        ------
        ScalesyncError
            If it holds another campaign's runs: one store, one campaign.
        """
        held = self.meta().get("name")
        if held is not None and held != name:
            stored = self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            raise ScalesyncError(
                f"{self.folder} holds the store of campaign {held!r} ({stored} runs); a store "
                f"belongs to one campaign: write {name!r} into another --out folder, or "
                f"delete {self.path} to start over"
            )

    def done(self) -> set[tuple[str, str]]:
        """(key, config_hash) of every stored run."""
        return set(self._db.execute("SELECT key, config_hash FROM runs").fetchall())

    def put(self, record: dict[str, Any]) -> None:
        """Store one run's record in its own transaction (replacing an older one)."""
        row = [record.get(f) for f in RECORD_FIELDS]
        marks = ", ".join("?" for _ in range(len(RECORD_FIELDS) + 1))
        with self._db:
            self._db.execute(
                f"INSERT OR REPLACE INTO runs ({', '.join(RECORD_FIELDS)}, finished_at) "
                f"VALUES ({marks})",
                [*row, time.time()],
            )

    def records(self, *, keys: Iterable[tuple[str, str]] | None = None) -> list[dict[str, Any]]:
        """Every stored record (as dicts), ordered by key."""
        have = self._columns()  # a read-only store of an older version lacks newer fields
        fields = [f for f in RECORD_FIELDS if f in have]
        cur = self._db.execute(f"SELECT {', '.join(fields)} FROM runs ORDER BY key")
        wanted = set(keys) if keys is not None else None
        out = []
        for row in cur.fetchall():
            rec = dict.fromkeys(RECORD_FIELDS) | dict(zip(fields, row, strict=True))
            if wanted is not None and (rec["key"], rec["config_hash"]) not in wanted:
                continue
            rec["converged"] = bool(rec["converged"])
            out.append(rec)
        return out
