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


#: The loops that need a method of their own: the keyword that asks for one, and the
#: option that gives it.
_SPECIAL = {"sampling": "sampling=ss.Sampling(period=...)", "delay": "delay=ss.Delay(...)"}
#: What a method with these capabilities runs.
_RUNS = {
    (): "loops without sampling or delays",
    ("sampling",): "sampled-data loops",
    ("delay",): "loops with delays",
    ("sampling", "delay"): "sampled-data loops with delays",
}
#: Why such a method is chosen, by the loop's features.
_WHY = {
    ("sampling",): "a sampled-data loop: the exact zero-order-hold method",
    ("delay",): "a loop with delays: the method of steps on a history buffer",
    ("sampling", "delay"): "a sampled-data loop with delays: the exact zero-order-hold "
    "method with each agent's samples kept over the largest delay",
}


def special_method(
    engine: str, method: str, *, sampling: Any = None, delay: Any = None
) -> tuple[str, str, str]:
    """The engine and method of a sampled-data or delayed run (from the registry's
    capabilities), and why; any other run's are returned as they are, with no reason.

    A method runs exactly the loops of its capabilities (``sampling``, ``delay``, or
    both): a sampled loop with delays needs a method with both, and such a method runs
    nothing else.
    """
    given = {"sampling": sampling is not None, "delay": delay is not None}
    if all(given.values()) and callable(delay.history):
        raise ValueError(
            "a sampled loop with delays starts from history='constant' or 'zero': a "
            "callable `delay.history` is read by the continuous loop (drop `sampling`)"
        )
    wanted = tuple(k for k, v in given.items() if v)

    def features(info: Any) -> tuple[str, ...]:
        return tuple(k for k in _SPECIAL if getattr(info, k))

    owners = [engine] if engine != "auto" else list(ENGINES)
    if method != "auto":
        for e in owners:
            info = ENGINES[e].methods.get(method)
            if info is None or features(info) == wanted:
                continue
            runs = _RUNS[features(info)]
            needs = [_SPECIAL[k] for k in features(info) if not given[k]]
            extra = [f"`{k}`" for k in wanted if k not in features(info)]
            fix = " and ".join(([f"pass {' and '.join(needs)}"] if needs else [])
                               + ([f"drop {' and '.join(extra)}"] if extra else []))  # fmt: skip
            raise ValueError(
                f"method {method!r} runs {runs}: {fix}, or pick another method (or 'auto')"
            )
    if not wanted:
        return engine, method, ""
    capable = [(e, m) for e, info in ENGINES.items() for m, i in info.methods.items()
               if features(i) == wanted]  # fmt: skip
    fits = [(e, m) for e, m in capable if engine in ("auto", e) and method in ("auto", m)]
    if not fits:
        what = _RUNS[wanted]
        names = ", ".join(f"engine={e!r}, method={m!r}" for e, m in capable)
        raise ValueError(
            f"engine={engine!r}, method={method!r} does not run {what}; they need a method "
            f"that does: {names} (or 'auto')"
        )
    return fits[0][0], fits[0][1], _WHY[wanted]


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
