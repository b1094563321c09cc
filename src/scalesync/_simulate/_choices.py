"""The run's choices checked against the registry: engine, method, threads, sampling.

Each check names the argument and the fix, and runs before any work; the registry
(:mod:`._engines._registry`) says what exists and what each method can do.
"""

from __future__ import annotations

from typing import Any

from .._validation import as_count
from ._engines._base import Engine
from ._engines._registry import ENGINES, method_names
from ._sampling import Sampling

__all__ = ["check_method", "check_threads", "resolve_engine", "sampled_method"]


def resolve_engine(engine: Any) -> tuple[str, Engine | None]:
    """``engine``, checked: its name (or ``"auto"``) and the instance when one was given."""
    if isinstance(engine, Engine):
        name = getattr(engine, "name", None)
        if not isinstance(name, str) or name not in ENGINES:
            raise ValueError(
                f"engine {type(engine).__name__} has name {name!r}, which is not registered: "
                "set its class's `name` and add it with "
                "scalesync.engines.register(EngineInfo(...))"
            )
        if not isinstance(engine, type(ENGINES[name].engine())):
            raise ValueError(
                f"engine {type(engine).__name__} calls itself {name!r}, but that name is "
                f"registered for {ENGINES[name].target}: give your engine a name of its own"
            )
        return name, engine
    if isinstance(engine, type) and issubclass(engine, Engine):
        raise TypeError(
            f"`engine` is the class {engine.__name__}; pass an instance: {engine.__name__}()"
        )
    if not isinstance(engine, str):
        raise TypeError(
            f"`engine` must be a registered engine's name ({['auto', *ENGINES]}) or an "
            f"instance of a scalesync.engines.Engine; got {type(engine).__name__}"
        )
    if engine != "auto" and engine not in ENGINES:
        close = [e for e in ENGINES if e.lower() == engine.lower()]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(
            f"unknown engine {engine!r}{hint}; choose 'auto' or a registered engine: "
            f"{list(ENGINES)}"
        )
    return engine, None


def check_method(engine: str, method: Any) -> None:
    """``method``, checked against the registry: ``"auto"`` or one of ``engine``'s."""
    known = method_names()
    if not isinstance(method, str) or (method != "auto" and method not in known):
        close = [m for m in known if isinstance(method, str) and m.lower() == method.lower()]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown method {method!r}{hint}; choose 'auto' or one of {known}")
    if engine == "auto" or method == "auto" or method in ENGINES[engine].methods:
        return
    owners = [e for e, info in ENGINES.items() if method in info.methods]
    raise ValueError(
        f"engine {engine!r} has methods {list(ENGINES[engine].methods)}; got "
        f"method={method!r}: pass engine={owners[0]!r} (or 'auto') for it"
    )


def sampled_method(engine: str, method: str, sampling: Sampling | None) -> tuple[str, str, str]:
    """The engine and method of a sampled-data run (from the registry's ``sampling``
    capability), and why; a continuous run's are returned as they are, with no reason."""
    capable = [
        (e, m) for e, info in ENGINES.items() for m, i in info.methods.items() if i.sampling
    ]
    if sampling is None:
        owners = [engine] if engine != "auto" else list(ENGINES)
        if any(
            ENGINES[e].methods[method].sampling for e in owners if method in ENGINES[e].methods
        ):
            raise ValueError(
                f"method {method!r} runs sampled-data controllers: pass "
                "sampling=ss.Sampling(period=...), or another method for continuous ones"
            )
        return engine, method, ""
    fits = [(e, m) for e, m in capable if engine in ("auto", e) and method in ("auto", m)]
    if not fits:
        names = ", ".join(f"engine={e!r}, method={m!r}" for e, m in capable)
        raise ValueError(
            f"engine={engine!r}, method={method!r} runs continuous-time controllers only; "
            f"`sampling` needs a method that runs sampled-data loops: {names} (or 'auto')"
        )
    e, m = fits[0]
    return e, m, "a sampled-data loop: the exact zero-order-hold method"


def check_threads(value: Any) -> int:
    """``threads``, checked: an int from 1 to the number of threads Numba can run."""
    value = as_count(value, "threads")
    if value > 1:
        import numba

        most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        if value > most:
            raise ValueError(
                f"`threads={value}` is more than the {most} threads Numba can run on this "
                f"machine: pass at most {most} (or set NUMBA_NUM_THREADS before the import)"
            )
    return int(value)
