"""Seeded GPS-position noise and wind (constant plus Gauss-Markov gusts), ENU m, m/s."""
from __future__ import annotations

import numpy as np


class GaussMarkov:
    """First-order Gauss-Markov process per vehicle: stationary std ``std``, correlation time ``tau`` s.

    ``step(dt)`` returns the ``(n, dim)`` state; exact discretisation, so any dt is fine.
    """

    def __init__(self, n: int, dim: int, std: float, tau: float, rng: np.random.Generator) -> None:
        self.std = float(std)
        self.tau = float(tau)
        self.rng = rng
        self.x = rng.standard_normal((n, dim)) * self.std if self.std > 0 else np.zeros((n, dim))

    def step(self, dt: float) -> np.ndarray:
        if self.std <= 0.0:
            return self.x
        phi = np.exp(-dt / self.tau)
        self.x *= phi
        self.x += self.rng.standard_normal(self.x.shape) * (self.std * np.sqrt(1.0 - phi * phi))
        return self.x


class GpsNoise:
    """GPS/EKF horizontal+vertical position error, ENU metres.

    Modelled as a Gauss-Markov process (``tau_s`` ~ a few seconds, as GPS error
    is strongly correlated); vertical std is 1.5x horizontal.
    """

    def __init__(self, n: int, std_m: float, rng: np.random.Generator, tau_s: float = 5.0) -> None:
        self.proc = GaussMarkov(n, 3, std_m, tau_s, rng)
        self.scale = np.array([1.0, 1.0, 1.5])

    def step(self, dt: float) -> np.ndarray:
        return self.proc.step(dt) * self.scale


class Wind:
    """Wind velocity ENU m/s: constant ``mean`` ((3,) or (n, 3)) plus horizontal gusts of std ``gust_std``."""

    def __init__(self, n: int, mean: np.ndarray | None, gust_std: float, gust_tau_s: float,
                 rng: np.random.Generator) -> None:
        m = np.zeros(3) if mean is None else np.asarray(mean, dtype=float)
        self.mean = np.broadcast_to(m, (n, 3)).copy()
        self.gust = GaussMarkov(n, 2, gust_std, gust_tau_s, rng)
        self.active = bool(np.any(self.mean != 0.0) or gust_std > 0.0)

    def step(self, dt: float) -> np.ndarray:
        w = self.mean.copy()
        if self.gust.std > 0:
            w[:, :2] += self.gust.step(dt)
        return w
