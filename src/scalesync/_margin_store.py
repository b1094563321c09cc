"""A margin search's runs kept on disk as each finishes, so that a search that dies resumes.

:func:`scalesync.margin` with ``store=path`` appends one JSON line per run: which search
(a digest of everything that decides a verdict: the design, the parameter, the seeds, the
horizon, the initial sizes, the options, the clocks, the families' parameters), which
network (family, its place in ``families``, size, seed index), the value and what the run
did. Each line is flushed to disk before the search goes on. A rerun of the same search
reads the verdicts back instead of simulating again, and the bisection, which depends on
them alone, takes the same path. Lines of other searches are kept and ignored; a line
cut short by a crash is ignored too. Lines that another process appends while a search
runs are read before a run the search does not hold.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from ._files import check_writable_folder
from ._records import design_record, plain

__all__ = ["RunStore", "identity"]


def identity(design: Any, **settings: Any) -> str:
    """The digest of one search: its design (:func:`._records.design_record`, what
    rebuilds it) and ``settings``."""
    what = {"design": design_record(design), "settings": plain(settings)}
    blob = json.dumps(what, sort_keys=True, default=repr).encode()
    return hashlib.sha256(blob).hexdigest()[:24]


class RunStore:
    """The verdicts of one search's runs, read from and appended to a JSON-lines file."""

    def __init__(self, path: str | os.PathLike[str], search: str) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"`store` {self.path} is a folder: pass a file's path")
        check_writable_folder(self.path.parent, what="the folder of `store`")
        self.path.parent.mkdir(parents=True, exist_ok=True)  # the probe leaves none
        self.search = search
        self.known: dict[tuple[int, str, int, int, str], str] = {}
        self._read = 0  # the bytes of whole lines read so far
        self._load()

    def _load(self) -> None:
        """Read the whole lines appended since the last read (by this search or another
        process's); a line still being written is read once it is whole."""
        if not self.path.exists():
            return
        with open(self.path, "rb") as fh:
            fh.seek(self._read)
            data = fh.read()
        whole = data[: data.rfind(b"\n") + 1]
        self._read += len(whole)
        for line in whole.splitlines():
            try:
                rec = json.loads(line)
                if rec["search"] == self.search:
                    key = self._key(rec["index"], rec["family"], rec["n_agents"], rec["seed"],
                                    float.fromhex(rec["value"]))  # fmt: skip
                    self.known[key] = rec["outcome"]
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by a crash, or not one of ours

    @staticmethod
    def _key(index: int, family: str, n_agents: int, seed: int, value: float) -> tuple:
        return (int(index), str(family), int(n_agents), int(seed), float(value).hex())

    def get(self, index: int, family: str, n_agents: int, seed: int, value: float) -> str | None:
        """What the run did, when it is stored (also by another process since this
        search began: the file is read again before a run it does not hold)."""
        key = self._key(index, family, n_agents, seed, value)
        if key not in self.known:
            self._load()
        return self.known.get(key)

    def put(
        self, index: int, family: str, n_agents: int, seed: int, value: float, outcome: str
    ) -> None:
        """Keep what the run did: one line, on disk before this returns."""
        key = self._key(index, family, n_agents, seed, value)
        self.known[key] = outcome
        rec = {"search": self.search, "index": key[0], "family": key[1], "n_agents": key[2],
               "seed": key[3], "value": key[4], "outcome": outcome}  # fmt: skip
        with open(self.path, "a+b") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell():  # a line cut short by a crash must not swallow this one
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":
                    fh.write(b"\n")
            fh.write(json.dumps(rec).encode() + b"\n")
            fh.flush()
            os.fsync(fh.fileno())
