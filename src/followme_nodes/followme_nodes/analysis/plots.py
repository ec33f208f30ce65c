"""PNG figures of an analysed flight, after the paper's (matplotlib, Agg backend, no display).

* ``trajectories.png`` — every UAV's path seen from above, master in red (Fig. 7);
* ``sigma_time.png`` / ``epsilon_time.png`` — σ and ε of each slave over the Follow-me window
  (Figs. 10 and 13);
* ``sigma_box.png`` — box-and-whisker plot of σ per slave (Fig. 11);
* ``nearest_neighbour.png`` — the swarm's smallest nearest-neighbour distance over time, with
  the collision threshold.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .compute import Analysis

FIGURES = ("trajectories.png", "sigma_time.png", "epsilon_time.png", "sigma_box.png", "nearest_neighbour.png")
_MAX_LINES = 60  # beyond this many slaves, time plots show a band (min/median/max) instead of lines


def _plt():
    # lazy: matplotlib (and its Agg backend) only when plots are asked for
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _decimate(n: int, target: int = 4000) -> slice:
    return slice(None, None, max(1, n // target))


def _time_plot(plt, t: np.ndarray, y: np.ndarray, ids: list[int], title: str, ylabel: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 4.5))
    d = _decimate(len(t))
    if y.shape[1] <= _MAX_LINES:
        for k, uid in enumerate(ids):
            ax.plot(t[d], y[d, k], lw=0.8, label=f"UAV {uid}")
        if y.shape[1] <= 12:
            ax.legend(fontsize=7, ncol=2, loc="upper right")
    else:
        ax.fill_between(t[d], np.nanmin(y[d], axis=1), np.nanmax(y[d], axis=1), alpha=0.3, label="min-max")
        ax.plot(t[d], np.nanmedian(y[d], axis=1), lw=1.0, label="median")
        ax.legend(fontsize=7)
    mean = float(np.nanmean(y)) if y.size else float("nan")
    ax.axhline(mean, color="k", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title} (mean {mean:.2f} m)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def box_axis_top(samples: list[np.ndarray], whis: float = 1.5, margin: float = 0.15) -> tuple[float, int, float]:
    """Top of a box plot's value axis that shows every box and whisker (Tukey's ``whis`` × IQR, as
    matplotlib draws them) rather than being squashed by a few far outliers; the number of samples
    above it and the highest sample.  Metres in, metres out."""
    whisker_top, highest = 0.0, 0.0
    for x in samples:
        if x.size == 0:
            continue
        q1, q3 = np.percentile(x, [25.0, 75.0])
        inside = x[x <= q3 + whis * (q3 - q1)]
        whisker_top = max(whisker_top, float(inside.max()) if inside.size else float(q3))
        highest = max(highest, float(x.max()))
    top = whisker_top * (1.0 + margin) if whisker_top > 0 else max(highest, 1e-3)
    above = int(sum(np.count_nonzero(x > top) for x in samples))
    return (top, above, highest) if above else (max(top, highest * (1.0 + margin)), 0, highest)


def write_plots(a: Analysis, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write the figures of ``a`` into ``out_dir`` (created if needed); return their paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr, fe = a.tracks, a.errors
    slaves = tr.slave_ids
    paths = []

    # trajectories from above
    fig, ax = plt.subplots(figsize=(7, 7))
    d = _decimate(len(tr.t), 3000)
    for k in range(1, len(tr.ids)):
        ax.plot(tr.pos[d, k, 0], tr.pos[d, k, 1], lw=0.6, alpha=0.7)
    ax.plot(tr.pos[d, 0, 0], tr.pos[d, 0, 1], color="red", lw=1.6, label=f"master (UAV {tr.master_id})")
    ax.plot(tr.pos[0, :, 0], tr.pos[0, :, 1], "k.", ms=3, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"Trajectories: {len(tr.ids)} UAVs, {tr.formation}, d = {tr.distance_m:g} m")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / FIGURES[0])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    t = fe.t
    _time_plot(plt, t, fe.sigma, slaves, "Formation error \u03c3 per slave", "\u03c3 (m)", out / FIGURES[1])
    _time_plot(plt, t, fe.epsilon, slaves, "Global error \u03b5 per slave", "\u03b5 (m)", out / FIGURES[2])
    paths += [out / FIGURES[1], out / FIGURES[2]]

    # box plot of sigma per slave, the axis scaled to the whiskers (outliers above it are counted)
    fig, ax = plt.subplots(figsize=(max(6, 0.35 * len(slaves) + 2), 4.5))
    samples = [fe.sigma[:, k][np.isfinite(fe.sigma[:, k])] for k in range(len(slaves))]
    ax.boxplot(samples, showfliers=True, flierprops={"markersize": 2})
    top, above, highest = box_axis_top(samples)
    title = "Formation error \u03c3 per slave"
    if above:
        ax.set_ylim(bottom=0.0, top=top)
        title += f" ({above} outlier samples above the axis, up to {highest:.1f} m)"
    ax.set_xticks(range(1, len(slaves) + 1), [str(u) for u in slaves], fontsize=7 if len(slaves) > 20 else 9)
    ax.set_xlabel("UAV id")
    ax.set_ylabel("\u03c3 (m)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    paths.append(out / FIGURES[3])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # nearest neighbour over time
    fig, ax = plt.subplots(figsize=(9, 4.5))
    d = _decimate(len(a.nn_t))
    if a.nn.size:
        ax.plot(a.nn_t[d], np.nanmin(a.nn[d], axis=1), lw=1.0, label="swarm minimum")
        ax.plot(a.nn_t[d], np.nanmean(a.nn[d], axis=1), lw=0.8, label="mean over UAVs")
    thr = a.summary["collisions"]["horizontal_m"]
    ax.axhline(thr, color="red", ls="--", lw=0.8, label=f"collision threshold {thr:g} m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("nearest-neighbour distance (m)")
    ax.set_title(f"Nearest neighbour ({a.summary['collisions']['count']} collision events)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / FIGURES[4])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
