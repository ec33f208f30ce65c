"""Swarm formations (paper section 4.4, Figure 6), with the master at the centre.

A formation gives, for N slaves and a distance d (metres), the offset of slave k (its index in
the TakeOff message's ordered ID list) from the master, in the master's **body frame**
(x right, y forward; metres).  :func:`followme_core.headings.body_to_map` rotates offsets by
the master's compass heading (equation 1).

Formulas (k = 0 .. N-1):

* ``linear``: a line through the master, perpendicular to its heading, neighbours d apart.
  Slots alternate right and left, nearest first::

      x_k = d·⌈(k+1)/2⌉·(+1 if k is even else −1),   y_k = 0

* ``matrix``: a square grid of side s, the smallest odd s with s² ≥ N+1, spacing d, the master
  in the central cell.  Cells are filled nearest to the master first (Chebyshev ring, then
  Euclidean distance, then clockwise angle from forward), so a partial grid stays compact::

      (x, y) = d·(i − c, j − c),  c = (s−1)/2

* ``circle``: slaves equally spaced on a radius r, slave k at the clockwise angle θ_k = 2πk/N
  from forward; r is the smallest radius at which neighbours are at least d apart and every
  slave at least d from the master::

      r = max(d, d / (2·sin(π/N)))   (r = d for N ≤ 2)
      x_k = r·sin θ_k,   y_k = r·cos θ_k

* ``custom``: offsets read from a YAML or CSV file (see :func:`load_custom_offsets`).
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from .headings import body_to_map


class FormationError(ValueError):
    """An unknown formation, impossible parameters, or a malformed custom file."""


class FormationKind(IntEnum):
    """Wire values of the formation types (TakeOff message)."""

    LINEAR = 0
    MATRIX = 1
    CIRCLE = 2
    CUSTOM = 255

    @classmethod
    def parse(cls, name: str | int | FormationKind) -> FormationKind:
        """Accept an enum, its wire value or its name (case-insensitive; 'circular' too)."""
        if isinstance(name, FormationKind):
            return name
        if isinstance(name, (int, np.integer)):
            try:
                return cls(int(name))
            except ValueError:
                raise FormationError(f"unknown formation type {name}") from None
        key = str(name).strip().upper()
        key = {"CIRCULAR": "CIRCLE", "LINE": "LINEAR", "GRID": "MATRIX"}.get(key, key)
        try:
            return cls[key]
        except KeyError:
            raise FormationError(f"unknown formation '{name}' (choose linear, matrix, circle or custom)") from None


def _check(n_slaves: int, distance_m: float) -> None:
    if int(n_slaves) != n_slaves or n_slaves < 0:
        raise FormationError(f"number of slaves must be a non-negative integer, got {n_slaves}")
    if n_slaves > 65534:
        raise FormationError(f"{n_slaves} slaves is more than the protocol's 16-bit IDs allow")
    if not (math.isfinite(distance_m) and distance_m > 0.0):
        raise FormationError(f"formation distance must be a positive number of metres, got {distance_m}")


def linear_offsets(n_slaves: int, distance_m: float) -> NDArray[np.float64]:
    """Linear formation offsets (N, 2), body frame, metres."""
    _check(n_slaves, distance_m)
    k = np.arange(n_slaves)
    x = distance_m * np.ceil((k + 1) / 2.0) * np.where(k % 2 == 0, 1.0, -1.0)
    return np.stack([x, np.zeros(n_slaves)], axis=-1)


def matrix_side(n_slaves: int) -> int:
    """Side of the smallest odd square grid holding the master and N slaves."""
    s = max(1, math.ceil(math.sqrt(n_slaves + 1)))
    return s if s % 2 == 1 else s + 1


def matrix_offsets(n_slaves: int, distance_m: float) -> NDArray[np.float64]:
    """Matrix formation offsets (N, 2), body frame, metres; the master holds the central cell."""
    _check(n_slaves, distance_m)
    s = matrix_side(n_slaves)
    c = (s - 1) // 2
    i, j = np.meshgrid(np.arange(s) - c, np.arange(s) - c, indexing="ij")
    cells = np.stack([i.ravel(), j.ravel()], axis=-1)
    cells = cells[np.any(cells != 0, axis=1)]
    ring = np.max(np.abs(cells), axis=1)
    dist = np.hypot(cells[:, 0], cells[:, 1])
    angle = np.mod(np.arctan2(cells[:, 0], cells[:, 1]), 2 * math.pi)  # clockwise from forward
    order = np.lexsort((angle, dist, ring))
    return cells[order[:n_slaves]].astype(float) * distance_m


def circle_radius(n_slaves: int, distance_m: float) -> float:
    """Radius (m) at which N equally spaced slaves are ≥ d apart and ≥ d from the master."""
    _check(n_slaves, distance_m)
    if n_slaves <= 2:
        return float(distance_m)
    return float(max(distance_m, distance_m / (2.0 * math.sin(math.pi / n_slaves))))


def circle_offsets(n_slaves: int, distance_m: float) -> NDArray[np.float64]:
    """Circle formation offsets (N, 2), body frame, metres; slave 0 straight ahead."""
    r = circle_radius(n_slaves, distance_m)
    theta = 2.0 * math.pi * np.arange(n_slaves) / max(n_slaves, 1)
    return np.stack([r * np.sin(theta), r * np.cos(theta)], axis=-1)


def load_custom_offsets(path: str | Path) -> NDArray[np.float64]:
    """Read body-frame offsets (x right, y forward; metres) from YAML or CSV.

    YAML: a list of ``[x, y]`` pairs or ``{x: .., y: ..}`` maps, or a map with key ``offsets``
    holding such a list.  CSV: one ``x,y`` pair a row; a header row ``x,y`` is allowed.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise FormationError(f"cannot read custom formation file {p}: {exc.strerror or exc}") from None
    rows: list[tuple[float, float]] = []
    try:
        if p.suffix.lower() in (".yaml", ".yml"):
            data = yaml.safe_load(text)
            if isinstance(data, dict):
                data = data.get("offsets")
            if not isinstance(data, list):
                raise FormationError(f"{p}: expected a list of offsets (or a map with 'offsets')")
            for item in data:
                if isinstance(item, dict):
                    rows.append((float(item["x"]), float(item["y"])))
                else:
                    x, y = item
                    rows.append((float(x), float(y)))
        else:
            for rec in csv.reader(io.StringIO(text)):
                rec = [f.strip() for f in rec if f.strip()]
                if not rec or rec[0].startswith("#"):
                    continue
                if rec[:2] == ["x", "y"]:
                    continue
                if len(rec) != 2:
                    raise FormationError(f"{p}: each CSV row must be 'x,y', got {rec}")
                rows.append((float(rec[0]), float(rec[1])))
    except FormationError:
        raise
    except Exception as exc:  # yaml errors, KeyError, ValueError, TypeError: all mean a bad file
        raise FormationError(f"{p}: malformed custom formation ({exc})") from None
    arr = np.asarray(rows, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(arr)):
        raise FormationError(f"{p}: offsets must be finite numbers")
    return arr


@dataclass(frozen=True)
class Formation:
    """A formation instance: kind, distance d (m) and the body-frame offsets (N, 2) of its slaves."""

    kind: FormationKind
    distance_m: float
    offsets: NDArray[np.float64]

    @property
    def n_slaves(self) -> int:
        return int(self.offsets.shape[0])

    def offset(self, k: int) -> NDArray[np.float64]:
        """Body-frame offset (x right, y forward; m) of slave index k."""
        if not 0 <= k < self.n_slaves:
            raise FormationError(f"slave index {k} is outside 0..{self.n_slaves - 1}")
        return self.offsets[k].copy()

    def slots(self, master_xy: NDArray, compass_heading: float) -> NDArray[np.float64]:
        """ENU (east, north) slot positions (N, 2) for a master at ``master_xy`` with ``compass_heading``."""
        return np.asarray(master_xy, float)[:2] + body_to_map(self.offsets, compass_heading)

    def min_separation(self) -> float:
        """Smallest distance (m) between any two UAVs of the formation, master included."""
        pts = np.vstack([np.zeros((1, 2)), self.offsets])
        if len(pts) < 2:
            return math.inf
        diff = pts[:, None, :] - pts[None, :, :]
        d = np.hypot(diff[..., 0], diff[..., 1])
        d[np.diag_indices(len(pts))] = np.inf
        return float(d.min())


def make_formation(kind: str | int | FormationKind, n_slaves: int, distance_m: float,
                   custom_path: str | Path | None = None,
                   custom_offsets: NDArray | None = None) -> Formation:
    """Build a formation by name.  ``custom`` takes its offsets from ``custom_offsets`` or a file
    and must hold at least ``n_slaves`` of them (extra rows are ignored)."""
    k = FormationKind.parse(kind)
    _check(n_slaves, distance_m)
    if k is FormationKind.LINEAR:
        offsets = linear_offsets(n_slaves, distance_m)
    elif k is FormationKind.MATRIX:
        offsets = matrix_offsets(n_slaves, distance_m)
    elif k is FormationKind.CIRCLE:
        offsets = circle_offsets(n_slaves, distance_m)
    else:
        if custom_offsets is None:
            if custom_path is None:
                raise FormationError("a custom formation needs a YAML or CSV file of offsets")
            custom_offsets = load_custom_offsets(custom_path)
        custom_offsets = np.asarray(custom_offsets, float).reshape(-1, 2)
        if len(custom_offsets) < n_slaves:
            raise FormationError(f"custom formation has {len(custom_offsets)} offsets for {n_slaves} slaves")
        offsets = custom_offsets[:n_slaves].copy()
        if n_slaves and np.any(np.hypot(offsets[:, 0], offsets[:, 1]) == 0.0):
            raise FormationError("a custom offset of (0, 0) would put a slave on the master")
    offsets.setflags(write=False)
    return Formation(kind=k, distance_m=float(distance_m), offsets=offsets)
