"""IRI of a longitudinal profile: the ASTM E1926 golden quarter car (HRI on a track average).

IRI follows ASTM E1926 (Sayers' golden quarter car, World Bank technical paper 46): the
profile is smoothed by a 250 mm moving average, its slope drives the quarter car
``k1 = 653, k2 = 63.3, c = 6.0, mu = 0.15`` (per unit sprung mass) at 80 km/h, both slopes
start at the 11 m slope ``(z(11 m) - z(0)) / 11``, and the IRI is the mean of the rectified
slope difference ``|z_s' - z_u'|`` in m/km. The quarter car is discretised exactly for the
profile's own spacing (matrix exponential; slope held constant over a step, as in ASTM
E1926). HRI is the same quarter car run on the average of the left and right tracks.

The quarter car restarts after every stretch of missing data (its own 11 m start-up); a
stretch shorter than the start-up is excluded with a warning.

Sample spacing: E1926 is meant for profiles sampled every 0.3 m or finer (its 250 mm moving
average is less than one sample at coarser spacing). Coarser profiles lose the short
wavelengths the golden car responds to (wheel hop near 10 Hz is a 2.2 m wavelength at
80 km/h). Measured on four 4 km class C roads sampled every 0.05 m and decimated
(``test/roughness/test_faults.py`` checks 0.3, 0.5 and 2 m), IRI comes out -1 % at 0.3 m,
-4 % at 0.4 m, -6 % at 0.5 m, -8 to -11 % from 0.6 to 1.1 m, then falls off: -18 % at
1.2 m, -44 % at 1.5 m, -69 % at 2 m. So :func:`check_iri_spacing` accepts up to
``MAX_SPACING_M`` (0.3 m) silently, warns (:class:`RoughnessWarning`, with the expected
bias) up to ``MAX_WARN_SPACING_M`` (1.0 m), and refuses coarser profiles with a
:class:`~road_id.errors.UserError`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from road_id.errors import UserError
from road_id.roughness.profile import (
    RoughnessWarning,
    describe_ranges,
    finite_runs,
    uniform_profile,
    warn_missing,
)

# Golden quarter car of ASTM E1926, parameters per unit sprung mass.
GOLDEN_K1 = 653.0  # tyre stiffness, 1/s^2
GOLDEN_K2 = 63.3  # suspension stiffness, 1/s^2
GOLDEN_C = 6.0  # suspension damping, 1/s
GOLDEN_MU = 0.15  # unsprung / sprung mass
IRI_SPEED_M_PER_S = 80.0 / 3.6
STARTUP_LENGTH_M = 11.0
SMOOTHING_BASE_M = 0.25
#: Coarsest spacing (m) E1926 IRI is computed at without a warning.
MAX_SPACING_M = 0.3
#: Coarsest spacing (m) computed at all (with a warning: about 10 % low there).
MAX_WARN_SPACING_M = 1.0


@dataclass(frozen=True)
class IriSteps:
    """The golden quarter car's rectified slope difference at each step of a uniform profile.

    Step ``j`` is driven by the smoothed slope between distances ``centre_m[j] -+ base/2``;
    ``end_m`` is where that slope interval ends. ``rectified_m_per_km`` is ``1000 |z_s' - z_u'|``
    (0 where ``valid`` is false: missing data or a stretch shorter than the start-up).
    """

    centre_m: np.ndarray
    end_m: np.ndarray
    rectified_m_per_km: np.ndarray
    valid: np.ndarray
    dx_m: float
    smoothing_samples: int


# --------------------------------------------------------------------------- quarter car
def quarter_car_matrices() -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time golden quarter car ``dz/dt = A z + B u``.

    State ``z = [z_s, dz_s/dt, z_u, dz_u/dt]`` (sprung and unsprung mass), input ``u`` the
    road. Fed with the profile slope instead of its elevation, the states are slopes (the
    system is linear), which is how ASTM E1926 runs it.
    """
    k1, k2, c, mu = GOLDEN_K1, GOLDEN_K2, GOLDEN_C, GOLDEN_MU
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k2, -c, k2, c],
            [0.0, 0.0, 0.0, 1.0],
            [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu],
        ]
    )
    b = np.array([0.0, 0.0, 0.0, k1 / mu])
    return a, b


def quarter_car_transition(dx_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``z[i+1] = ST z[i] + PR u[i]`` of the golden car for ``dx_m`` steps.

    ``ST = expm(A dt)`` and ``PR = A^-1 (ST - I) B`` with ``dt = dx / (80 km/h)``: the input
    slope is held constant over the step.
    """
    dx = float(dx_m)
    if not math.isfinite(dx) or dx <= 0.0:
        raise UserError(f"sample spacing must be a positive number of metres, got {dx_m!r}")
    a, b = quarter_car_matrices()
    st = scipy.linalg.expm(a * (dx / IRI_SPEED_M_PER_S))
    pr = np.linalg.solve(a, (st - np.eye(4)) @ b)
    return st, pr


def run_quarter_car(
    st: np.ndarray, pr: np.ndarray, slopes: np.ndarray, z0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Slope difference ``z_s' - z_u'`` after each step, and the state after the last step.

    Runs ``z[i+1] = ST z[i] + PR u[i]`` by modal decomposition of ST: four decoupled
    first-order recursions in scipy's ``lfilter`` (C speed). ST has two distinct
    complex-conjugate pole pairs (body and wheel hop), so it is diagonalisable.
    """
    lam, vec = np.linalg.eig(st)
    vinv = np.linalg.inv(vec)
    gain = vinv @ pr
    w0 = vinv @ z0
    out_row = vec[0] - vec[2]
    u = slopes.astype(complex)
    out = np.zeros(slopes.size)
    w_last = w0.astype(complex)
    for i in range(4):
        # y[n] = lam y[n-1] + gain u[n] with zi = lam w0 gives y[n] = w[n+1].
        w, _ = scipy.signal.lfilter([gain[i]], [1.0, -lam[i]], u, zi=[lam[i] * w0[i]])
        out += (out_row[i] * w).real
        if w.size:
            w_last[i] = w[-1]
    return out, (vec @ w_last).real


def check_iri_spacing(dx: float) -> None:
    """Refuse (UserError) or warn on a sample spacing ``dx`` (m) too coarse for E1926 IRI."""
    if dx > MAX_WARN_SPACING_M * (1.0 + 1e-6):
        raise UserError(
            f"the profile is sampled every {dx:.4g} m: too coarse for ASTM E1926 "
            f"IRI (needs {MAX_SPACING_M:g} m or finer; at 2 m it comes out about "
            f"70 % low); resample it finer (road-id identify --dx-m 0.1)"
        )
    if dx > MAX_SPACING_M * (1.0 + 1e-6):
        warnings.warn(
            f"the profile is sampled every {dx:.4g} m, coarser than the "
            f"{MAX_SPACING_M:g} m ASTM E1926 expects: IRI comes out low (on ISO "
            f"8608 roads -4 % at 0.4 m, -6 % at 0.5 m, about -10 % at 0.6-1 m)",
            RoughnessWarning,
            stacklevel=3,
        )


def smoothing_samples(dx: float) -> int:
    """ASTM E1926 moving-average base: nint(0.25 m / dx) samples, at least one."""
    return max(1, int(math.floor(SMOOTHING_BASE_M / dx + 0.5)))


def iri_steps_uniform(x: np.ndarray, y: np.ndarray, dx: float, label: str) -> IriSteps:
    """Step the golden car on a uniform profile (x, y at spacing dx m), restarted per run.

    Runs of finite elevations shorter than the 11 m start-up are excluded with a warning
    that names them (``label`` names the track).
    """
    k = smoothing_samples(dx)
    n_steps = x.size - k
    j = np.arange(max(n_steps, 0))
    centre = x[0] + (j + 0.5 * k) * dx
    end = x[0] + (j + 0.5 * (k + 1)) * dx
    rect = np.zeros(j.size)
    valid = np.zeros(j.size, dtype=bool)
    st, pr = quarter_car_transition(dx)
    i11 = int(round(STARTUP_LENGTH_M / dx))
    short: list[tuple[int, int]] = []
    for a, b in finite_runs(y):
        if b - a < i11:
            short.append((a, b))
            continue
        seg = y[a : b + 1]
        slopes = (seg[k:] - seg[:-k]) / (k * dx)
        s0 = (seg[i11] - seg[0]) / (i11 * dx)
        diff, _ = run_quarter_car(st, pr, slopes, np.array([s0, 0.0, s0, 0.0]))
        rect[a : a + slopes.size] = 1000.0 * np.abs(diff)
        valid[a : a + slopes.size] = True
    if short:
        warnings.warn(
            f"{label}: stretches between missing data shorter than the "
            f"{STARTUP_LENGTH_M:g} m IRI start-up are excluded: "
            f"{describe_ranges(x, short)}",
            RoughnessWarning,
            stacklevel=3,
        )
    return IriSteps(
        centre_m=centre,
        end_m=end,
        rectified_m_per_km=rect,
        valid=valid,
        dx_m=dx,
        smoothing_samples=k,
    )


def iri_steps(distance_m: np.ndarray, elevation_m: np.ndarray) -> IriSteps:
    """Rectified slope difference of the golden car at each step (see :class:`IriSteps`).

    The profile is resampled first if its spacing is irregular (with a warning).
    """
    prof = uniform_profile(distance_m, {"profile": elevation_m}, STARTUP_LENGTH_M)
    check_iri_spacing(prof.dx)
    y = prof.tracks["profile"]
    warn_missing(prof.x, y, "profile", prof.hole)
    return iri_steps_uniform(prof.x, y, prof.dx, "profile")


def require_valid(steps: IriSteps) -> None:
    """UserError when no step is valid (no stretch as long as the start-up)."""
    if not steps.valid.any():
        raise UserError(
            "no stretch of the profile without missing data is as long as the "
            f"{STARTUP_LENGTH_M:g} m IRI start-up; IRI cannot be computed"
        )


def iri_cumulative(distance_m: np.ndarray, elevation_m: np.ndarray) -> np.ndarray:
    """Cumulative IRI (m/km) at each input sample: the mean rectified slope from the start to it.

    Steps whose slope interval ends after a sample do not count for it; samples before the
    first complete step get 0. Missing data is left out of the mean (with a warning).
    """
    steps = iri_steps(distance_m, elevation_m)
    require_valid(steps)
    x_in = np.asarray(distance_m, dtype=float)
    total = np.cumsum(steps.rectified_m_per_km)
    count = np.cumsum(steps.valid)
    # Number of steps complete at each input sample (end_m is increasing).
    done = np.searchsorted(steps.end_m, x_in + 1e-9 * steps.dx_m, side="right")
    out = np.zeros(x_in.size)
    has = done > 0
    idx = done[has] - 1
    with np.errstate(invalid="ignore", divide="ignore"):
        out[has] = np.where(count[idx] > 0, total[idx] / np.maximum(count[idx], 1), 0.0)
    return out


def iri(distance_m: np.ndarray, elevation_m: np.ndarray) -> float:
    """IRI (m/km) of the whole profile: the mean rectified slope over all valid steps."""
    steps = iri_steps(distance_m, elevation_m)
    require_valid(steps)
    return float(steps.rectified_m_per_km[steps.valid].mean())
