"""Physics backends (Crazyswarm2-style): each has ``time()``, ``step(t)``, ``shutdown()``."""
from .base import Backend
from .arducopter_model import ArduCopterModelBackend

__all__ = ["Backend", "ArduCopterModelBackend"]
