"""The run's choices checked against the registry: engine, method, threads, sampling.

Each check names the argument and the fix, and runs before any work; the registry
(:mod:`._engines._registry`) says what exists and what each method can do.
"""

from __future__ import annotations

from typing import Any

from .._validation import as_count
from ._engines._base import Engine
from ._engines._registry import ENGINES, method_names

__all__ = ["check_method", "check_threads", "resolve_engine", "special_method"]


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


#: The loops that need a method of their own: the keyword that asks for one, the
#: registry's capability, what it is and why such a method is chosen.
_SPECIAL = {
    "sampling": ("sampling", "sampled-data loops", "sampling=ss.Sampling(period=...)",
                 "a sampled-data loop: the exact zero-order-hold method"),
    "delay": ("delay", "loops with delays", "delay=ss.Delay(...)",
              "a loop with delays: the method of steps on a history buffer"),
}  # fmt: skip


def special_method(
    engine: str, method: str, *, sampling: Any = None, delay: Any = None
) -> tuple[str, str, str]:
    """The engine and method of a sampled-data or delayed run (from the registry's
    capabilities), and why; any other run's are returned as they are, with no reason.

    A method with one of these capabilities runs only such loops, and such a loop needs
    one of them.
    """
    given = {"sampling": sampling is not None, "delay": delay is not None}
    if all(given.values()):
        raise ValueError(
            "`sampling` and `delay` together are not simulated yet: a sampled loop's delays "
            "would be its clocks' (pass one of them)"
        )
    owners = [engine] if engine != "auto" else list(ENGINES)
    for key, (flag, what, fix, why) in _SPECIAL.items():
        capable = [
            (e, m)
            for e, info in ENGINES.items()
            for m, i in info.methods.items()
            if getattr(i, flag)
        ]
        if not given[key]:
            if any(getattr(ENGINES[e].methods[method], flag) for e in owners
                   if method in ENGINES[e].methods):  # fmt: skip
                raise ValueError(f"method {method!r} runs {what}: pass {fix}, or another method")
            continue
        fits = [(e, m) for e, m in capable if engine in ("auto", e) and method in ("auto", m)]
        if not fits:
            names = ", ".join(f"engine={e!r}, method={m!r}" for e, m in capable)
            raise ValueError(
                f"engine={engine!r}, method={method!r} does not run {what}; `{key}` needs a "
                f"method that does: {names} (or 'auto')"
            )
        return fits[0][0], fits[0][1], why
    return engine, method, ""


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
