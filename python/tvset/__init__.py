"""tvset: formation control with obstacle avoidance via stabilization of time-varying sets."""
from ._tvset import __version__

__all__ = ["__version__"]
