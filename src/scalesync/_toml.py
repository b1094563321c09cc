"""Reading TOML files whose errors name the file, the line, the table and the key."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from ._errors import ScalesyncError

__all__ = ["ScenarioError", "Source", "call", "parse_toml", "read_toml"]


class ScenarioError(ScalesyncError, ValueError):
    """A scenario, model or campaign file is malformed; the message gives file, line and key."""


class Source:
    """The file's text, to name the line of a table or key in error messages."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.text = text
        self.lines = text.splitlines()

    def line_of(self, table: str, key: str | None = None) -> int | None:
        """Line number (from 1) of ``[table]`` or of ``key = ...`` inside it."""
        current = None
        header = re.compile(r"^\s*\[\s*([A-Za-z0-9_.-]+)\s*\]")
        for number, line in enumerate(self.lines, start=1):
            match = header.match(line)
            if match:
                current = match.group(1)
                if key is None and current == table:
                    return number
                continue
            if (
                key is not None
                and current == table
                and re.match(rf"^\s*{re.escape(key)}\s*=", line)
            ):
                return number
        return None

    def error(self, table: str, key: str | None, problem: str) -> ScenarioError:
        """An error that names the place: ``file:line: [table] key: problem``."""
        line = self.line_of(table, key)
        where = f"{self.path}:{line}" if line else str(self.path)
        name = f"[{table}] {key}" if key else f"[{table}]"
        return ScenarioError(f"{where}: {name}: {problem}")


def read_toml(path: str | Path, keys: dict[str, tuple[str, ...]]) -> tuple[dict[str, Any], Source]:
    """Read and parse ``path`` with :func:`parse_toml`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read {p}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p} is not a text file (not UTF-8: {exc.reason})") from exc
    return parse_toml(text, p, keys)


def parse_toml(
    text: str, p: Path, keys: dict[str, tuple[str, ...]]
) -> tuple[dict[str, Any], Source]:
    """Parse ``text`` (from ``p``); refuse tables and keys not in ``keys`` (table -> keys).

    A table listed with the key ``"*"`` accepts any key; nested tables ``[a.b]`` are checked
    under ``a``.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from exc
    src = Source(p, text)
    for table, value in data.items():
        if table not in keys:
            raise src.error(table, None, f"unknown table; expected one of {sorted(keys)}")
        if not isinstance(value, dict):
            raise src.error(table, None, "must be a table ([name] followed by keys)")
        if "*" in keys[table]:
            continue
        for key in value:
            if key not in keys[table]:
                raise src.error(table, key, f"unknown key; valid keys: {', '.join(keys[table])}")
    return data, src


def call(src: Source, table: str, key: str | None, fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Run ``fn`` and turn a library error into one that names the place in the file."""
    try:
        return fn(*args, **kwargs)
    except ScenarioError:
        raise
    except (ValueError, TypeError, MemoryError) as exc:
        raise src.error(table, key, str(exc)) from exc
