"""Backend wrapping :class:`followme_sim.vehicle.SwarmModel` (ArduCopter-like dynamics)."""
from __future__ import annotations

import numpy as np

from ..vehicle import FirmwareProfile, SwarmModel, load_profile


class ArduCopterModelBackend:
    """Fixed-step ArduCopter-like model for ``n`` vehicles.

    ``step(t)`` runs as many ``dt`` steps as needed to reach ``t`` (s of sim
    time, rounded to the step grid).  Commands go straight to :attr:`model`
    (ENU metres, compass-radian yaw).
    """

    def __init__(self, n: int, profile: FirmwareProfile | None = None, dt: float = 0.02,
                 **model_kwargs) -> None:
        self.model = SwarmModel(n, profile=profile or load_profile(), dt=dt, **model_kwargs)
        self._closed = False

    def time(self) -> float:
        """Simulated time, s."""
        return self.model.time

    def step(self, t: float) -> None:
        """Advance to simulated time ``t`` s."""
        if self._closed:
            raise RuntimeError("backend shut down")
        k = int(np.floor((t - self.model.time) / self.model.dt + 1e-6))
        if k > 0:
            self.model.step(k)

    def shutdown(self) -> None:
        """Mark the backend closed."""
        self._closed = True
