"""ISO 8608 road roughness classes (displacement PSD with waviness w = 2).

``Gd(n) = Gd(n0) (n / n0) ** -2`` with ``n0 = 0.1`` cycles/m; Gd in m^3
(m^2 per cycle/m). A class name means its geometric-mean level unless the user
gives Gd(n0) directly.
"""

from __future__ import annotations

import math

import numpy as np

from road_id.errors import UserError

N0_CYCLES_PER_M = 0.1
WAVINESS = 2.0

# Class: (lower bound, geometric mean, upper bound) of Gd(n0) in m^3. Class A has no
# lower bound and class H no upper bound.
CLASSES: dict[str, tuple[float, float, float]] = {
    "A": (0.0, 16e-6, 32e-6),
    "B": (32e-6, 64e-6, 128e-6),
    "C": (128e-6, 256e-6, 512e-6),
    "D": (512e-6, 1024e-6, 2048e-6),
    "E": (2048e-6, 4096e-6, 8192e-6),
    "F": (8192e-6, 16384e-6, 32768e-6),
    "G": (32768e-6, 65536e-6, 131072e-6),
    "H": (131072e-6, 262144e-6, math.inf),
}


# One colour per class, smooth (green) to rough (red): the report's plots and the fleet map.
CLASS_COLOURS: dict[str, str] = {
    "A": "#1a9850",
    "B": "#66bd63",
    "C": "#a6d96a",
    "D": "#fee08b",
    "E": "#fdae61",
    "F": "#f46d43",
    "G": "#d73027",
    "H": "#a50026",
}


def class_gd_n0(name: str) -> float:
    """Geometric-mean Gd(n0) (m^3) of a class name such as ``"C"`` (case-insensitive)."""
    key = str(name).strip().upper()
    if key not in CLASSES:
        raise UserError(
            f"unknown ISO 8608 road class {name!r}; valid classes: {', '.join(CLASSES)}"
        )
    return CLASSES[key][1]


def classify_gd_n0(gd_n0_m3: float) -> str:
    """Return the ISO 8608 class whose band holds ``gd_n0_m3``; bounds go to the smoother class."""
    if not np.isfinite(gd_n0_m3) or gd_n0_m3 < 0:
        raise ValueError(f"Gd(n0) must be a finite, non-negative number, got {gd_n0_m3!r}")
    for name, (_, _, upper) in CLASSES.items():
        if gd_n0_m3 <= upper:
            return name
    return "H"


def displacement_psd(n_cycles_per_m: np.ndarray, gd_n0_m3: float) -> np.ndarray:
    """One-sided displacement PSD Gd(n) (m^3) of an ISO road at spatial frequency n (cycles/m)."""
    n = np.asarray(n_cycles_per_m, dtype=float)
    return gd_n0_m3 * (n / N0_CYCLES_PER_M) ** (-WAVINESS)
