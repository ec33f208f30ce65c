"""The shape every physics backend has (after Crazyswarm2's sim backends)."""
from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Backend(Protocol):
    """A physics backend advanced by the simulator's clock."""

    def time(self) -> float:
        """Current simulated time, s."""
        ...

    def step(self, t: float) -> None:
        """Advance the simulation to simulated time ``t`` s (no-op if already there)."""
        ...

    def shutdown(self) -> None:
        """Release resources; the backend is unusable afterwards."""
        ...
