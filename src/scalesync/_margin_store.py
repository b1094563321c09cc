"""A margin search's runs kept on disk as each finishes, so that a search that dies resumes.

:func:`scalesync.margin` with ``store=path`` appends one JSON line per run: which search
(a digest of everything that decides a verdict: the design, the parameter, the seeds, the
horizon, the initial sizes, the options, the clocks, the families' parameters), which
network (family, its place in ``families``, size, seed index), the value and what the run
did. Each line is flushed to disk before the search goes on. A rerun of the same search
reads the verdicts back instead of simulating again, and the bisection, which depends on
them alone, takes the same path. Lines of other searches are kept and ignored; a line
cut short by a crash is ignored too.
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
        if self.path.exists():
            for line in self.path.read_text().splitlines():
                try:
                    rec = json.loads(line)
                    if rec["search"] == search:
                        self.known[self._key(rec["index"], rec["family"], rec["n_agents"],
                                             rec["seed"], float.fromhex(rec["value"]))] = (
                            rec["outcome"])  # fmt: skip
                except (ValueError, KeyError, TypeError):
                    continue  # a line cut short by a crash, or not one of ours

    @staticmethod
    def _key(index: int, family: str, n_agents: int, seed: int, value: float) -> tuple:
        return (int(index), str(family), int(n_agents), int(seed), float(value).hex())

    def get(self, index: int, family: str, n_agents: int, seed: int, value: float) -> str | None:
        """What the run did, when it is stored."""
        return self.known.get(self._key(index, family, n_agents, seed, value))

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
