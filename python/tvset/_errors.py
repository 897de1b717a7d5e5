"""The exceptions of :mod:`tvset`.

Every error the library raises on purpose derives from :class:`TvsetError`; each also derives
from the built-in exception a Python user would expect, so ``except ValueError`` keeps working.

Wrong argument *shapes* raise a plain :class:`ValueError` and wrong *dtypes* (strings, objects,
complex numbers) a plain :class:`TypeError`, both naming the argument and the expected shape.
"""

from __future__ import annotations

__all__ = [
    "TvsetError",
    "InvalidParameterError",
    "ScenarioError",
    "SimulationError",
    "TvsetIOError",
]


class TvsetError(Exception):
    """Base class of every error raised by :mod:`tvset` itself."""

    __module__ = "tvset"


class InvalidParameterError(TvsetError, ValueError):
    """A parameter is outside its domain or not finite.

    Raised for ``a <= 0``, ``gamma`` outside ``(0, 1]``, a zero ``omega``, ``t1 <= t0``, and
    for NaN or infinite input (the message names the argument and the index).

    Examples
    --------
    >>> import tvset
    >>> try:
    ...     tvset.Ellipse([0.0, 0.0], -1.0, 2.0)
    ... except ValueError as err:
    ...     print(type(err).__name__)
    InvalidParameterError
    """

    __module__ = "tvset"


class ScenarioError(TvsetError, ValueError):
    """A scenario is malformed or inconsistent (bad file, overlapping obstacles, a vehicle
    starting inside an avoidance ellipse)."""

    __module__ = "tvset"


class SimulationError(TvsetError, RuntimeError):
    """A simulation diverged (a non-finite or exploding state or control)."""

    __module__ = "tvset"


class TvsetIOError(TvsetError, OSError):
    """Reading or writing a file failed."""

    __module__ = "tvset"
