"""Changing formation in flight: which slave takes which new slot, and a transition that keeps
every pair of vehicles at least a separation apart.

Offsets are the master's body frame (x right, y forward; m), as :mod:`.formations`; the master is
the fixed point (0, 0) of that frame, so the separation between the master and a slave is checked
like any other pair.  Altitudes are metres relative to the formation's flight altitude.

:func:`assign_slots` gives slave k the new slot ``assignment[k]`` that minimises the total
straight-line travel (:func:`scipy.optimize.linear_sum_assignment`).  :func:`plan_change` then
checks the simultaneous straight-line move (every slave from its slot to its new one over the
same interval, as the followers do when the Coordinates carry the new offsets): the closest
approach of two vehicles on straight lines is a quadratic in the common progress s ∈ [0, 1], so
the check is exact.  When some pair would come closer than ``min_separation_m``, those slaves
move on distinct altitude layers (``layer_step_m`` apart, at least the separation): climb or
descend over the old slot, cross at that layer, return over the new slot.  Vertical moves happen
above slots that are a formation distance apart; the crossing puts every conflicting pair on
different layers; so no pair ever comes closer than the separation (:func:`closest_approach_m`
samples a plan to confirm it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class FormationChange:
    """The plan of one formation change.

    ``assignment[k]``: the new slot of slave k; ``layers_m[k]``: slave k's crossing altitude
    (m relative to the flight altitude; all zero when the straight move is safe);
    ``total_travel_m``: the horizontal distance every slave flies, summed.
    """

    assignment: NDArray[np.int64]
    layers_m: NDArray[np.float64]
    total_travel_m: float
    straight_min_separation_m: float

    @property
    def layered(self) -> bool:
        return bool(np.any(self.layers_m != 0.0))


def assign_slots(old_offsets: ArrayLike, new_offsets: ArrayLike) -> NDArray[np.int64]:
    """New slot of each slave minimising the summed straight-line travel (m).  There may be more
    new slots than slaves (the rest stay free), never fewer."""
    # lazy: scipy.optimize costs every flight's start-up ~0.3 s, and only a formation change needs it
    from scipy.optimize import linear_sum_assignment

    old = np.asarray(old_offsets, float).reshape(-1, 2)
    new = np.asarray(new_offsets, float).reshape(-1, 2)
    if len(new) < len(old):
        raise ValueError(f"{len(old)} slaves but {len(new)} new slots")
    cost = np.linalg.norm(old[:, None, :] - new[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(len(old), np.int64)
    out[rows] = cols
    return out


def _pairwise(points: NDArray) -> NDArray:
    """Distances between every two points (inf on the diagonal)."""
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d


def _pair_min(a0: NDArray, a1: NDArray, b0: NDArray, b1: NDArray) -> NDArray:
    """Closest distance over s ∈ [0, 1] between points moving a0→a1 and b0→b1 (same s), pairwise."""
    d0 = a0[:, None, :] - b0[None, :, :]                  # relative position at s = 0
    dv = (a1 - a0)[:, None, :] - (b1 - b0)[None, :, :]    # its change over the move
    vv = np.einsum("ijk,ijk->ij", dv, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(vv > 0, -np.einsum("ijk,ijk->ij", d0, dv) / vv, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(d0 + s[..., None] * dv, axis=-1)


def straight_separations(old: NDArray, new: NDArray) -> NDArray:
    """Closest approach (m) of every pair of vehicles (master first, at the origin) in the straight move."""
    a0 = np.vstack([[0.0, 0.0], old])
    a1 = np.vstack([[0.0, 0.0], new])
    d = _pair_min(a0, a1, a0, a1)
    np.fill_diagonal(d, np.inf)
    return d


def _check_spacing(name: str, pts: NDArray, sep: float) -> None:
    full = np.vstack([[0.0, 0.0], pts])
    gaps = _pairwise(full)
    if len(full) > 1 and gaps.min() < sep - 1e-9:
        raise ValueError(f"the {name} slots are {gaps.min():.1f} m apart, less than the separation {sep:g} m")


def crossing_layers(old: NDArray, new: NDArray, sep: float, layer_step_m: float | None = None
                    ) -> tuple[NDArray[np.float64], float]:
    """Crossing layers (m above the flight altitude) for slaves moving ``old`` → ``new`` (n, 2)
    at once, and the closest approach of the straight move: all zero when it keeps ``sep``;
    otherwise every conflicting pair on different layers ``max(sep, layer_step_m)`` apart, and
    slaves whose path nears the master off its altitude (greedy colouring, busiest first)."""
    d = straight_separations(old, new)
    straight_min = float(d.min()) if d.size > 1 else float("inf")
    layers = np.zeros(len(old))
    if straight_min < sep - 1e-9:
        step = max(sep, float(layer_step_m or sep))
        conflict = d[1:, 1:] < sep - 1e-9  # slave pairs (the master stays on the flight altitude, over the origin)
        master_conflict = d[0, 1:] < sep - 1e-9
        colour = np.full(len(old), -1)
        for k in np.argsort(-conflict.sum(axis=1), kind="stable"):
            taken = set(colour[conflict[k]].tolist())
            c = 0 if not master_conflict[k] else 1
            while c in taken or (c == 0 and master_conflict[k]):
                c += 1
            colour[k] = c
        layers = colour.astype(float) * step
    return layers, straight_min


def plan_change(old_offsets: ArrayLike, new_offsets: ArrayLike, min_separation_m: float,
                layer_step_m: float | None = None) -> FormationChange:
    """Assignment and transition from ``old_offsets`` to ``new_offsets`` (n slaves, at least n
    slots; m) that never brings two vehicles closer than ``min_separation_m`` (m; a formation
    change to distance d uses d / 2).  The old and the new slots must each be that far apart already."""
    old = np.asarray(old_offsets, float).reshape(-1, 2)
    new_slots = np.asarray(new_offsets, float).reshape(-1, 2)
    sep = float(min_separation_m)
    _check_spacing("old", old, sep)
    _check_spacing("new", new_slots, sep)
    assignment = assign_slots(old, new_slots)
    new = new_slots[assignment]
    travel = float(np.linalg.norm(new - old, axis=1).sum())
    layers, straight_min = crossing_layers(old, new, sep, layer_step_m)
    return FormationChange(assignment=assignment, layers_m=layers, total_travel_m=travel,
                           straight_min_separation_m=straight_min)


def plan_join(old_offsets: ArrayLike, joiner_offset: ArrayLike, new_offsets: ArrayLike, min_separation_m: float,
              layer_step_m: float | None = None) -> FormationChange:
    """A slave joins from ``joiner_offset`` (x, y; m, where it is now, in the master's body frame):
    every slave (the joiner last) gets a slot of ``new_offsets`` (at least n + 1) minimising the
    summed travel; the others cross as :func:`plan_change` plans, and the joiner on a layer of its
    own above them all (it climbs there where it is, so it never crosses the formation's
    altitude in the formation's way)."""
    old = np.asarray(old_offsets, float).reshape(-1, 2)
    joiner = np.asarray(joiner_offset, float).reshape(1, 2)
    new_slots = np.asarray(new_offsets, float).reshape(-1, 2)
    sep = float(min_separation_m)
    _check_spacing("old", old, sep)
    _check_spacing("new", new_slots, sep)
    assignment = assign_slots(np.vstack([old, joiner]), new_slots)
    new = new_slots[assignment]
    layers, straight_min = crossing_layers(old, new[:-1], sep, layer_step_m)
    step = max(sep, float(layer_step_m or sep))
    top = float(layers.max()) if layers.size else 0.0
    travel = float(np.linalg.norm(new - np.vstack([old, joiner]), axis=1).sum())
    return FormationChange(assignment=assignment, layers_m=np.append(layers, top + step), total_travel_m=travel,
                           straight_min_separation_m=straight_min)


def waypoints(old_offsets: ArrayLike, new_offsets: ArrayLike, plan: FormationChange) -> NDArray:
    """The plan as 3-D waypoints per slave, (n, 4, 3): over the old slot, at its layer over the old
    slot, at its layer over the new slot, over the new slot (x, y body frame; z relative, m)."""
    old = np.asarray(old_offsets, float).reshape(-1, 2)
    new = np.asarray(new_offsets, float).reshape(-1, 2)[plan.assignment]
    z = plan.layers_m
    zero = np.zeros_like(z)
    return np.stack([np.column_stack([old, zero]), np.column_stack([old, z]), np.column_stack([new, z]),
                     np.column_stack([new, zero])], axis=1)


def closest_approach_m(old_offsets: ArrayLike, new_offsets: ArrayLike, plan: FormationChange,
                       samples: int = 200) -> float:
    """The smallest 3-D distance between two vehicles (master included) over the plan's three legs,
    every slave on the same leg at the same progress."""
    wp = waypoints(old_offsets, new_offsets, plan)
    best = float("inf")
    for leg in range(3):
        a, b = wp[:, leg], wp[:, leg + 1]
        for s in np.linspace(0.0, 1.0, samples):
            p = np.vstack([[0.0, 0.0, 0.0], a + s * (b - a)])
            best = min(best, float(_pairwise(p).min()))
    return best
