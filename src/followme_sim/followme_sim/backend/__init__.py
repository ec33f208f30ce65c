"""Physics backends (Crazyswarm2-style): each has ``time()``, ``step(t)``, ``shutdown()``."""
from .arducopter_model import ArduCopterModelBackend
from .base import Backend

__all__ = ["Backend", "ArduCopterModelBackend"]
