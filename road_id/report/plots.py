"""The report's plots (matplotlib on the Agg backend): profiles, errors, PSDs, IRI per segment.

Every plot is written to a PNG file and its path returned. ``plot_estimate`` is the
evaluation's view of one identified profile against its band-limited truth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

from road_id.identification.identify import ProfileEstimate  # noqa: E402
from road_id.model.iso8608 import CLASS_COLOURS, CLASSES, displacement_psd  # noqa: E402
from road_id.roughness import SegmentRoughness  # noqa: E402
from road_id.roughness.profile import finite_runs  # noqa: E402

TRACK_LABELS = {
    "left": "left track",
    "right": "right track",
    "avg": "track average",
    "single": "profile",
    "hri": "HRI (track average)",
}
ZOOM_LENGTH_M = 100.0
_DPI = 100


def _save(fig: plt.Figure, path: Path, dpi: int = _DPI) -> Path:
    """Write the figure to ``path`` as PNG and close it."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_profiles(
    path: Path,
    x: np.ndarray,
    estimate: Mapping[str, np.ndarray],
    truth: Mapping[str, np.ndarray] | None,
) -> Path:
    """Each track's elevation (mm) along x (m) against the truth: all of it and the first 100 m."""
    names = list(estimate)
    fig, axes = plt.subplots(
        len(names),
        2,
        figsize=(12, 2.6 * len(names) + 0.6),
        squeeze=False,
        gridspec_kw={"width_ratios": [3, 1]},
    )
    zoom = x <= x[0] + ZOOM_LENGTH_M
    for row, name in enumerate(names):
        for col, sel in enumerate((slice(None), zoom)):
            ax = axes[row, col]
            if truth and name in truth:
                ax.plot(x[sel], 1000 * truth[name][sel], color="0.3", lw=0.9, label="truth")
            ax.plot(x[sel], 1000 * estimate[name][sel], color="tab:blue", lw=0.8, label="estimate")
            ax.set_ylabel("elevation (mm)")
            ax.grid(alpha=0.3)
            ax.set_title(
                f"{TRACK_LABELS.get(name, name)}" + (" (first 100 m)" if col else ""), fontsize=10
            )
        axes[row, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("distance (m)")
    fig.tight_layout()
    return _save(fig, path)


def plot_error(
    path: Path, x: np.ndarray, estimate: Mapping[str, np.ndarray], truth: Mapping[str, np.ndarray]
) -> Path | None:
    """Estimate minus truth (mm) per track with a truth; None when no track has one."""
    names = [n for n in estimate if n in truth]
    if not names:
        return None
    fig, axes = plt.subplots(len(names), 1, figsize=(12, 2.2 * len(names) + 0.6), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        err = estimate[name] - truth[name]
        ok = np.isfinite(err)
        rms_err = math.sqrt(np.mean(err[ok] ** 2)) if ok.any() else math.nan
        rms_true = math.sqrt(np.mean(truth[name][ok] ** 2)) if ok.any() else math.nan
        ax.plot(x, 1000 * err, color="tab:red", lw=0.7)
        ax.set_title(
            f"{TRACK_LABELS.get(name, name)}: error RMS {1000 * rms_err:.2f} mm "
            f"(truth RMS {1000 * rms_true:.2f} mm)",
            fontsize=10,
        )
        ax.set_ylabel("error (mm)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("distance (m)")
    fig.tight_layout()
    return _save(fig, path)


def profile_psd(y: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Welch displacement PSD (cycles/m, m^3) of the longest gap-free stretch; None if short."""
    stretches = finite_runs(y)
    if not stretches:
        return None
    first, last = max(stretches, key=lambda r: r[1] - r[0])  # the longest stretch without gaps
    y = y[first : last + 1]
    if y.size < 16:
        return None
    nperseg = min(y.size, max(16, int(round(200.0 / dx))))
    n, p = scipy.signal.welch(y, fs=1.0 / dx, nperseg=nperseg, detrend="linear")
    return n[1:], p[1:]


def plot_psd(
    path: Path,
    x: np.ndarray,
    estimate: Mapping[str, np.ndarray],
    truth: Mapping[str, np.ndarray] | None,
    band: tuple[float, float],
) -> Path:
    """Each track's PSD against the ISO 8608 class bands, the fitting band dotted."""
    dx = float((x[-1] - x[0]) / (x.size - 1))
    fig, ax = plt.subplots(figsize=(9, 6))
    n_grid = np.array([1.0 / 200.0, 0.5 / dx])
    names = list(CLASSES)
    for name in names:
        lower, _, upper = CLASSES[name]
        lo = displacement_psd(n_grid, max(lower, CLASSES["A"][2] / 4))
        hi = displacement_psd(n_grid, upper if math.isfinite(upper) else 4 * lower)
        ax.fill_between(n_grid, lo, hi, color=CLASS_COLOURS[name], alpha=0.25, lw=0)
        label_n = n_grid[1] / 1.6
        ax.text(
            label_n,
            displacement_psd(np.array([label_n]), CLASSES[name][1])[0],
            name,
            fontsize=9,
            va="center",
            ha="center",
        )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, y) in enumerate(estimate.items()):
        col = colours[i % len(colours)]
        est = profile_psd(y, dx)
        if est is not None:
            ax.loglog(*est, color=col, lw=1.0, label=f"{TRACK_LABELS.get(name, name)} estimate")
        if truth and name in truth:
            tr = profile_psd(truth[name], dx)
            if tr is not None:
                ax.loglog(
                    *tr, color=col, lw=1.0, ls="--", label=f"{TRACK_LABELS.get(name, name)} truth"
                )
    for wavelength in band:
        ax.axvline(1.0 / wavelength, color="0.4", ls=":", lw=1)
    ax.set_xlim(n_grid)
    ax.set_ylim(1e-9, 1e1)
    ax.set_xlabel("spatial frequency n (cycles/m)")
    ax.set_ylabel("displacement PSD Gd(n) (m$^3$)")
    ax.set_title(
        f"PSD against ISO 8608 classes (dotted: {band[0]:g}-{band[1]:g} m band)", fontsize=10
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def plot_iri(
    path: Path,
    segments: Sequence[SegmentRoughness],
    truth_segments: Sequence[SegmentRoughness] | None,
) -> Path:
    """IRI (HRI) per segment and track, bars coloured by ISO class, the truth as markers."""
    tracks = list(dict.fromkeys(s.track for s in segments))
    fig, axes = plt.subplots(
        max(1, len(tracks)), 1, figsize=(12, 2.4 * max(1, len(tracks)) + 0.8), squeeze=False
    )
    for ax, track in zip(axes[:, 0], tracks):
        rows = [s for s in segments if s.track == track]
        ax.bar(
            [s.start_m for s in rows],
            [s.iri_m_per_km for s in rows],
            width=[s.end_m - s.start_m for s in rows],
            align="edge",
            color=[CLASS_COLOURS[s.iso_class] for s in rows],
            edgecolor="0.3",
            lw=0.5,
        )
        if truth_segments:
            tr = [s for s in truth_segments if s.track == track]
            if tr:
                ax.plot(
                    [0.5 * (s.start_m + s.end_m) for s in tr],
                    [s.iri_m_per_km for s in tr],
                    "k_",
                    ms=14,
                    mew=2,
                    label="truth",
                )
                ax.legend(fontsize=8, loc="upper right")
        ax.set_ylabel("IRI (m/km)")
        ax.set_title(TRACK_LABELS.get(track, track), fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    present = sorted({s.iso_class for s in segments})
    handles = [plt.Rectangle((0, 0), 1, 1, color=CLASS_COLOURS[c]) for c in present]
    if handles:
        axes[0, 0].figure.legend(
            handles,
            [f"class {c}" for c in present],
            loc="upper center",
            ncol=len(present),
            fontsize=8,
        )
    axes[-1, 0].set_xlabel("distance (m)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, path)


def plot_estimate(
    path: str | Path,
    est: ProfileEstimate,
    truth: np.ndarray | None,
    title: str,
    window_m: float = 150.0,
) -> Path:
    """Estimate against truth (band-limited) over the middle ``window_m`` metres, and the error."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mid = 0.5 * (est.distance_m[0] + est.distance_m[-1])
    sel = np.abs(est.distance_m - mid) <= window_m / 2
    tracks = [("avg", est.avg_m, 2)] + ([("left", est.left_m, 0)] if est.tracks_separable else [])
    fig, axes = plt.subplots(
        len(tracks) + 1, 1, figsize=(10, 2.6 * (len(tracks) + 1)), sharex=True
    )
    for ax, (name, values, j) in zip(axes, tracks):
        if truth is not None:
            ax.plot(est.distance_m[sel], 1e3 * truth[sel, j], color="k", lw=1.2, label="truth")
        ax.plot(
            est.distance_m[sel],
            1e3 * values[sel],
            color="tab:red",
            lw=1.0,
            label=f"{est.method} estimate",
        )
        ax.set_ylabel(f"{name} [mm]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    if truth is not None:
        axes[-1].plot(
            est.distance_m[sel], 1e3 * (est.avg_m[sel] - truth[sel, 2]), color="tab:blue", lw=0.8
        )
    axes[-1].set_ylabel("avg error [mm]")
    axes[-1].set_xlabel("distance of the front axle [m]")
    axes[-1].grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path, dpi=110)
