"""Plots of an estimate against the truth (matplotlib, Agg backend)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from road_id.identification.profile import ProfileEstimate


def plot_estimate(path: str | Path, est: ProfileEstimate, truth: np.ndarray | None, title: str,
                  window_m: float = 150.0) -> Path:
    """Estimate against truth (band-limited) over the middle ``window_m`` metres, and the error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mid = 0.5 * (est.distance_m[0] + est.distance_m[-1])
    sel = np.abs(est.distance_m - mid) <= window_m / 2
    tracks = [("avg", est.avg_m, 2)] + ([("left", est.left_m, 0)] if est.tracks_separable else [])
    fig, axes = plt.subplots(len(tracks) + 1, 1, figsize=(10, 2.6 * (len(tracks) + 1)), sharex=True)
    for ax, (name, values, j) in zip(axes, tracks):
        if truth is not None:
            ax.plot(est.distance_m[sel], 1e3 * truth[sel, j], color="k", lw=1.2, label="truth")
        ax.plot(est.distance_m[sel], 1e3 * values[sel], color="tab:red", lw=1.0, label=f"{est.method} estimate")
        ax.set_ylabel(f"{name} [mm]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    if truth is not None:
        axes[-1].plot(est.distance_m[sel], 1e3 * (est.avg_m[sel] - truth[sel, 2]), color="tab:blue", lw=0.8)
    axes[-1].set_ylabel("avg error [mm]")
    axes[-1].set_xlabel("distance of the front axle [m]")
    axes[-1].grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
