"""A kernel run as plain Python, from the package's own modules: for debugging and coverage.

:func:`python_kernel` builds what :func:`._cache.kernel_for` returns, without Numba: the
generated part is executed as Python, and every function of the fixed kernel code (the
kernel sections of :mod:`._loop`, :mod:`._dopri5` and the method's module, and the event
locator) is the package's own function rebound to one shared namespace, so a debugger
steps through the real files and coverage counts their lines. It is hundreds of times
slower than the compiled kernel: for a few agents and short horizons
(``NumbaEngine(jit=False)``).
"""

from __future__ import annotations

import ast
import importlib
import math
import types
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...._design import Design
from ..._outcome import EVENT_ITERATIONS, EVENT_SCAN, EVENT_TOL, KERNEL_FUNCTIONS
from ._cache import Kernel, _fixed, method_source
from ._method import CompiledMethod

__all__ = ["python_kernel"]


def _no_jit(*args: Any, **kwargs: Any) -> Any:
    """``njit`` that compiles nothing: ``@_no_jit`` and ``@_no_jit(...)`` return the
    function itself."""
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]
    return lambda f: f


def _plain(value: Any) -> Any:
    """The Python function behind a Numba dispatcher (anything else as it is)."""
    return getattr(value, "py_func", value)


def _kernel_names(name: str) -> list[str]:
    """The names the kernel section of module ``name`` defines at its top level."""
    names = []
    for node in ast.parse(_fixed(name)).body:
        if isinstance(node, ast.FunctionDef):
            names.append(node.name)
        elif isinstance(node, ast.Assign):
            names += [t.id for t in node.targets if isinstance(t, ast.Name)]
    return names


def python_kernel(
    design: Design, saturation: NDArray[np.float64], method: CompiledMethod, *, values: str
) -> Kernel:
    """The kernel of ``design`` and ``method`` as Python (see the module's docstring)."""
    source, params = method_source(design, saturation, method, values, False)
    ns: dict[str, Any] = {"__name__": "scalesync_python_kernel", "math": math, "np": np}
    ns |= {"njit": _no_jit, "prange": range}
    exec(compile(source, "<generated kernel>", "exec"), ns)  # the generated part
    ns |= {"EVENT_TOL": EVENT_TOL, "EVENT_ITERATIONS": EVENT_ITERATIONS, "EVENT_SCAN": EVENT_SCAN}
    fixed = [(f.__module__, f.__name__) for f in KERNEL_FUNCTIONS]
    for module_name in ("_loop", *method.kernels):
        fixed += [(f"{__package__}.{module_name}", n) for n in _kernel_names(module_name)]
    for module_name, name in fixed:
        value = _plain(getattr(importlib.import_module(module_name), name))
        if isinstance(value, types.FunctionType):  # rebound to the shared namespace
            value = types.FunctionType(
                value.__code__, ns, value.__name__, value.__defaults__, value.__closure__
            )
        ns[name] = value
    module = types.ModuleType("scalesync_python_kernel", f"kernel of {method.name}, in Python")
    module.__dict__.update(ns)
    return Kernel(module=module, params=params if params.size else np.zeros(1), path=None)
