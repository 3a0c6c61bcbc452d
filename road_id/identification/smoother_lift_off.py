"""The lift-off stage of ``grnn-smoother``: what the linear smoother gets wrong on rough roads.

Where the road is rough enough for the tyres to leave it routinely (the lift-off regime of
:mod:`road_id.identification.smoother_features`), the smoother's linear car misreads the road:
under an airborne tyre it follows the tyre, not the road that fell away beneath it, and the
body motion of each landing spills into the road around it. This stage is a second GRNN,
trained on drives of the MuJoCo car with push-only tyres only, over all eight features (the
profile's shape, the speed and the tyre loads the linear car would need) plus the road's
roughness level (log10 of the trailing RMS elevation). It gives the correction and the spread
of the residuals there; :class:`~road_id.identification.smoother_grnn.SmootherGRNN` blends it
with the linear stage by the regime weight.

Why a separate stage and a regime gate rather than one GRNN over every drive: on class D the
body's motion does not tell a linear car whose tyre pulls from a real one whose tyre briefly
lifts (a classifier on these features gives both the same odds), and the smoother on the
linear car is so accurate there (0.017 at 100 km/h) that any lift-off correction leaking onto
it costs several times its error. See docs/identifiers/grnn-smoother.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.identification.grnn import GRNN

SHRINKS = (0.0, 0.5, 1.0)
PROFILE_SPREADS = (1.0, 2.0)  # of the first three features (as the linear stage's)
LOAD_SPREADS = (0.15, 0.3)  # of the four tyre-load ratios (load / static load)
SPEED_SPREAD = 1.0  # in SPEED_UNIT_MPS
LEVEL_SPREAD = 0.1  # of log10(trailing RMS elevation / m): a factor 1.26
MIN_PAIRS = 200  # in the regime, below which no stage is fitted


def lift_off_inputs(z: np.ndarray, scale_m: np.ndarray) -> np.ndarray:
    """Return the stage's inputs (n, 9): the eight features and log10 of the scale (m)."""
    return np.column_stack([z, np.log10(scale_m)])


def _spread(profile: float, load: float) -> np.ndarray:
    return np.array([profile] * 3 + [SPEED_SPREAD] + [load] * 4 + [LEVEL_SPREAD])


def _relative_error(estimate: np.ndarray, truth: np.ndarray, correction: np.ndarray) -> float:
    return float(np.sqrt(np.sum((estimate + correction - truth) ** 2) / np.sum(truth**2)))


@dataclass
class LiftOffStage:
    """GRNN of the smoother's residual / scale in the lift-off regime, and its shrink."""

    grnn: GRNN
    shrink: float

    @classmethod
    def fit(
        cls,
        train: tuple[np.ndarray, np.ndarray],
        valid: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        n_centres: int | None,
    ) -> "LiftOffStage | None":
        """Fit on ``train`` (inputs, residual / scale) of the regime's points.

        Spread and shrink are chosen on ``valid`` (inputs, scale, estimate, truth); None when
        either holds fewer than :data:`MIN_PAIRS` points (no lift-off drives, or no regime).
        """
        x, r = train
        vx, vscale, vest, vtruth = valid
        if len(x) < MIN_PAIRS or len(vx) < MIN_PAIRS:
            return None
        best: tuple[float, np.ndarray, float] | None = None
        for profile in PROFILE_SPREADS:
            for load in LOAD_SPREADS:
                spread = _spread(profile, load)
                pred = np.asarray(GRNN(spread).fit(x, r).predict(vx))
                corr = pred.ravel() * vscale
                for shrink in SHRINKS:
                    err = _relative_error(vest, vtruth, shrink * corr)
                    if best is None or err < best[0] - 1e-6:
                        best = (err, spread, shrink)
        assert best is not None
        _, spread, shrink = best
        return cls(grnn=GRNN(spread, n_centres=n_centres).fit(x, r), shrink=shrink)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean and spread of residual / scale, and out-of-distribution flags, at inputs x."""
        full = self.grnn.predict_full(x)
        return (
            np.asarray(full.mean).ravel(),
            np.asarray(full.std).ravel(),
            np.asarray(full.out_of_distribution, dtype=bool),
        )
