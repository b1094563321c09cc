"""Progress bars, shown only where a person is watching.

A bar is drawn on a terminal only: piped into a file or a log, ``tqdm`` with
``disable=None`` stays silent instead of writing a line several times a second.
"""

from __future__ import annotations

from typing import Any

__all__ = ["progress_bar", "time_bar"]


def progress_bar(
    *, total: float, desc: str, unit: str, enabled: bool = True, **kwargs: Any
) -> Any:
    """A ``tqdm`` bar that is drawn only when ``enabled`` and standard error is a terminal."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=None if enabled else True, **kwargs)


def time_bar(t_final: float) -> Any:
    """The bar of a simulation over ``[0, t_final]``, shown for runs longer than two seconds."""
    return progress_bar(
        total=t_final, desc="simulate", unit="t", unit_scale=True, leave=False, delay=2.0
    )
