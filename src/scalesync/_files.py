"""Files at the bottom of the package: atomic writes, writable folders, versions.

Writes go to a temporary file in the same folder that is renamed over the target only once
complete, so an interrupted write never leaves a corrupt file in place of a good one; the
file gets the permissions the process's umask gives a new file. Nothing here imports the
rest of scalesync but its errors.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from importlib import metadata
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["atomic_path", "check_writable_folder", "package_version", "versions", "write_text"]


def _umask() -> int:
    """The process's umask now. Linux reports it in /proc without changing it; elsewhere it
    is read by setting and restoring it (a moment in which another thread's new file would
    get the wrong mode)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o077)  # pragma: no cover - not Linux
    os.umask(mask)  # pragma: no cover
    return mask  # pragma: no cover


def check_writable_folder(
    folder: str | os.PathLike[str], *, what: str = "`--out`", files: tuple[str, ...] = ()
) -> Path:
    """Prove that files can be written in ``folder`` (and that none of ``files`` there is
    a folder), before any work. Folders made for the test are removed again.

    Raises
    ------
    ScalesyncError
        If ``folder`` is a file, cannot be created or is not writable; the message names it.
    """
    from ._errors import ScalesyncError

    if str(folder) == "":
        raise ScalesyncError(f"{what} is empty: pass a folder")
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise ScalesyncError(f"{what} {path} is a file, not a folder: pass a folder")
    for name in files:
        if (path / name).is_dir():
            raise ScalesyncError(
                f"{path / name} is a folder, where {what} {path} is to get the file {name}: "
                "move it away or pass another folder"
            )
    made = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".scalesync-probe.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ScalesyncError(
            f"{what} {path} cannot be written ({exc.strerror or exc}): pass a folder you "
            "can write to"
        ) from exc
    finally:
        for p in made:  # a probe leaves nothing behind: the writes create what they need
            with contextlib.suppress(OSError):
                p.rmdir()
    return path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success only.

    The file gets the permissions the umask gives (as ``open`` would), not the 0600 of a
    temporary file. A target that is a folder is refused before anything is written.
    """
    from ._errors import ScalesyncError

    target = Path(path)
    if target.is_dir():
        raise ScalesyncError(f"{target} is a folder: pass a file name inside it")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=target.parent
        )
    except OSError as exc:
        raise ScalesyncError(
            f"cannot write {target} ({exc.strerror or exc}): pass a path in a folder you can "
            "write to"
        ) from exc
    os.fchmod(fd, 0o666 & ~_umask())
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def package_version() -> str:
    """scalesync's version, from the installed package's metadata."""
    try:
        return metadata.version("scalesync")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare checkout
        return "unknown"


def versions() -> dict[str, str]:
    """Versions of scalesync and the libraries that shape its numbers."""
    import h5py
    import scipy

    return {
        "scalesync": package_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "h5py": h5py.__version__,
    }


def write_text(path: str | os.PathLike[str], write: Callable[[IO[str]], None]) -> Path:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        write(fh)
    return Path(path)
