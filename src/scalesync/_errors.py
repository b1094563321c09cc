"""The exceptions scalesync raises.

Every error derives from :class:`ScalesyncError`; most also derive from the standard
exception a user would expect (``ValueError``), so ``except ValueError`` keeps working.
Messages name the argument, what was found and how to fix it.
"""

from __future__ import annotations

__all__ = [
    "AssumptionError",
    "DimensionError",
    "GainError",
    "MemoryLimitError",
    "NetworkError",
    "ScalesyncError",
]


class ScalesyncError(Exception):
    """Base class of every error raised by scalesync."""


class DimensionError(ScalesyncError, ValueError):
    """An array has the wrong number of dimensions or an incompatible shape."""


class AssumptionError(ScalesyncError, ValueError):
    """An agent model satisfies none of the paper's assumptions (or a rank is ambiguous).

    Attributes
    ----------
    report : ClassificationReport or None
        The full classification report, when one was computed.
    """

    def __init__(self, message: str, *, report: object | None = None) -> None:
        super().__init__(message)
        self.report = report


class NetworkError(ScalesyncError, ValueError):
    """A communication network is malformed or not in the class of Definition 1.

    Attributes
    ----------
    unreachable : tuple of int
        Nodes not reachable from the root set (empty for other failures).
    """

    def __init__(self, message: str, *, unreachable: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.unreachable = unreachable


class GainError(ScalesyncError, ValueError):
    """A protocol gain violates a condition of the paper, or a design option is invalid."""


class MemoryLimitError(ScalesyncError, MemoryError):
    """A piece of work would need more memory than the machine has; refused up front.

    Attributes
    ----------
    needed, available : int
        The estimate and the memory available, in bytes.
    """

    def __init__(self, message: str, *, needed: int, available: int) -> None:
        super().__init__(message)
        self.needed = needed
        self.available = available
