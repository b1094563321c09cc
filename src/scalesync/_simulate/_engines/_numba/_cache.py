"""Kernel modules: assembled per system and method, compiled by Numba, cached on disk.

A kernel module is the generated part for one system (:mod:`._codegen`) followed by the
fixed kernel code a method needs, read from this package's modules (the text after each
one's ``# --- kernel ---`` line) and the event locator's functions
(:data:`scalesync._simulate._outcome.KERNEL_FUNCTIONS`). Only that method's code is in it,
and Numba compiles only the functions a run calls. The module is written to the kernel
cache, ``$SCALESYNC_CACHE_DIR/kernels`` (default ``~/.cache/scalesync/kernels``; a folder in
the system's temporary folder when that cannot be written), named by a hash of its text;
Numba keeps the compiled code beside it, so another process loads it in milliseconds.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import threading
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...._design import Design
from ..._outcome import EVENT_ITERATIONS, EVENT_SCAN, EVENT_TOL, KERNEL_FUNCTIONS
from ._codegen import IMPORTS, generated_source
from ._method import CompiledMethod

Array = NDArray[np.float64]

__all__ = [
    "Kernel",
    "cache_dir",
    "compiled_method",
    "is_cached",
    "kernel_for",
    "kernel_is_cached",
    "kernel_source",
]

_MARKER = "# --- kernel ---\n"
#: The kernel function a run calls first: compiled (and cached) with everything it calls.
_ENTRY = "run"

_lock = threading.Lock()
_loaded: dict[str, ModuleType] = {}


@dataclass(frozen=True, eq=False)
class Kernel:
    """A kernel module and the parameter vector its functions take last (``PR``; one
    unused entry when the numbers are literals)."""

    module: ModuleType
    params: NDArray[np.float64]
    path: Path | None  # None: not a file (the kernel run as Python)


def cache_dir() -> Path:
    """The kernel cache (created if missing)."""
    root = os.environ.get("SCALESYNC_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "scalesync"
    path = base / "kernels"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / "scalesync-kernels"
        path.mkdir(parents=True, exist_ok=True)
    return path


@cache
def _fixed(name: str) -> str:
    """The kernel code of this package's module ``name``."""
    text = resources.files(__package__).joinpath(f"{name}.py").read_text(encoding="utf-8")
    _, marker, body = text.partition(_MARKER)
    if not marker:
        raise RuntimeError(f"{name}.py has no kernel section (a line {_MARKER.strip()!r})")
    return body


@cache
def _locator() -> str:
    head = f"\nEVENT_TOL = {EVENT_TOL!r}\nEVENT_ITERATIONS = {EVENT_ITERATIONS!r}\n"
    head += f"EVENT_SCAN = {EVENT_SCAN!r}\n"
    return head + "".join(
        "\n\n@njit(cache=True)\n" + inspect.getsource(f) for f in KERNEL_FUNCTIONS
    )


def method_source(
    design: Design, saturation: Array, method: CompiledMethod, values: str, parallel: bool
) -> tuple[str, NDArray[np.float64]]:
    """The generated part ``method`` needs for ``design``, and its parameters."""
    return generated_source(
        design,
        np.asarray(saturation, dtype=np.float64),
        part=method.part,
        pieces=method.generated,
        values=values,
        parallel=parallel,
    )


def kernel_source(
    design: Design,
    saturation: NDArray[np.float64],
    method: CompiledMethod,
    *,
    values: str = "runtime",
    parallel: bool = False,
) -> tuple[str, NDArray[np.float64]]:
    """The text of the kernel module of ``design`` and ``method``, and its parameters."""
    generated, params = method_source(design, saturation, method, values, parallel)
    parts = [IMPORTS, generated, _locator(), _fixed("_loop")]
    parts += [_fixed(k) for k in method.kernels]
    return "".join(parts), params


def _path(source: str) -> Path:
    key = hashlib.sha256(source.encode()).hexdigest()[:20]
    return cache_dir() / f"scalesync_kernel_{key}.py"


def compiled_method(name: str) -> CompiledMethod:
    """The host side of the compiled method ``name`` (from the registry)."""
    from .._registry import ENGINES

    return ENGINES["numba"].methods[name].compiled()


def is_cached(design: Design, saturation: NDArray[np.float64], method: CompiledMethod) -> bool:
    """Whether the default kernel of ``design`` and ``method`` has been compiled before (its
    compiled entry point is in the cache, or the kernel is loaded in this process): a run
    then starts without compiling."""
    source, _ = kernel_source(design, saturation, method)
    path = _path(source)
    if path.stem in _loaded:
        return True
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return any((path.parent / "__pycache__").glob(f"{path.stem}.{_ENTRY}-*.{tag}.nbi"))


def kernel_is_cached(design: Design, saturation: NDArray[np.float64], method: str) -> bool:
    """Whether a run of ``design`` with the compiled method ``method`` starts without
    compiling (see :func:`is_cached`)."""
    return is_cached(design, saturation, compiled_method(method))


def kernel_for(
    design: Design, saturation: Array, method: CompiledMethod, **options: Any
) -> Kernel:
    """The kernel module of ``design`` with saturation levels ``saturation`` for
    ``method`` (loaded once per process; compiled by Numba on first use, then cached).

    ``options`` are :func:`kernel_source`'s: ``values="literal"`` compiles the numbers into
    the code (one compilation per system); ``values="runtime"`` passes them in
    ``Kernel.params``: one compilation serves every design with the same dimensions and
    pattern of nonzero entries, as when a tuner or a campaign tries many gains of one
    agent. ``parallel=True``: the passes over the agents run on Numba's threads (a
    separate module; on one thread it is slower than the serial one).
    """
    source, params = kernel_source(design, saturation, method, **options)
    path = _path(source)
    with _lock:
        if path.stem not in _loaded:
            if not path.exists() or path.read_text() != source:
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(source)
                os.replace(tmp, path)
            spec = importlib.util.spec_from_file_location(path.stem, path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            sys.modules[path.stem] = module
            spec.loader.exec_module(module)
            _loaded[path.stem] = module
    # an empty parameter vector still needs its type: one float64 entry
    return Kernel(
        module=_loaded[path.stem], params=params if params.size else np.zeros(1), path=path
    )
