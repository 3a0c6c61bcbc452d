"""Offline calibration: maximum-likelihood car parameters from a drive's spectra, with uncertainty.

:func:`calibrate` fits the log scale factors of :mod:`road_id.calibration.parameters`, the road
level Gd(n0) and one noise level per channel by Fisher scoring (Levenberg-Marquardt damped) on the
Whittle likelihood of :mod:`road_id.calibration.whittle`, starting from the book car. The
covariance of the estimate is the inverse Fisher information at the optimum; 95 % intervals are
``exp(theta +- 1.96 sd)`` on each scale. The eigenvectors of the vehicle block of that covariance
whose 95 % half-width exceeds ``UNIDENTIFIED_HALF_WIDTH`` (in log scale) are reported as
combinations the drive cannot separate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from road_id.calibration.errors import CalibrationError, NotConverged
from road_id.calibration.parameters import DEFAULT_GROUPS, Parameter, parameters_for
from road_id.calibration.spectra import SpectralData, measured_spectra
from road_id.calibration.whittle import Evaluation, WhittleModel
from road_id.model.vehicle import Vehicle
from road_id.signals import Measurements

Z95 = 1.959964
MAX_ITERATIONS = 60
LOG_SCALE_LIMIT = 1.2  # a scale beyond exp(+-1.2) = 0.30..3.3 x book is not a calibration
UNIDENTIFIED_HALF_WIDTH = 0.25  # 95 % half-width (log) beyond which a direction is not identified
MIN_SIGNAL_TO_NOISE = 3.0  # median road-to-noise PSD ratio needed on the first channel


@dataclass(frozen=True)
class Estimate:
    """One scale factor: estimate and 95 % interval (multiplicative, 1 = book)."""

    parameter: Parameter
    scale: float
    low: float
    high: float

    @property
    def change_pct(self) -> float:
        """Change from the book (%)."""
        return 100.0 * (self.scale - 1.0)


@dataclass(frozen=True)
class Combination:
    """A direction in log-parameter space the drive does not identify: weights, 95 % half-width."""

    weights: dict[str, float]
    half_width_95: float

    def describe(self) -> str:
        """Return the combination as text: its weighted log scales and 95 % half-width."""
        terms = " ".join(
            f"{w:+.2f} log {name}" for name, w in self.weights.items() if abs(w) >= 0.1
        )
        return f"{terms} (95 % half-width {self.half_width_95:.2f} in log scale)"


@dataclass
class Calibration:
    """The outcome of a fit: the fitted car, estimates, road level, and what was not identified."""

    book: Vehicle
    fitted: Vehicle
    estimates: list[Estimate]
    gd_n0_m3: float
    gd_interval_95: tuple[float, float]
    noise_psd: np.ndarray
    covariance: np.ndarray  # (P, P) of the log vehicle scales
    unidentified: list[Combination] = field(default_factory=list)
    iterations: int = 0
    distance_m: float = 0.0
    n_segments: int = 0
    channels: tuple[str, ...] = ()
    theta: np.ndarray | None = None

    def estimate(self, name: str) -> Estimate:
        """Return the estimate of the parameter called ``name``."""
        return next(e for e in self.estimates if e.parameter.name == name)

    @property
    def book_consistent(self) -> bool:
        """Whether the book car (every scale 1) lies inside every 95 % interval."""
        return all(e.low <= 1.0 <= e.high for e in self.estimates)

    @property
    def car_to_use(self) -> Vehicle:
        """The car to identify on: the book car unless the drive shows it is not that car.

        A fit consistent with the book changes nothing beyond its uncertainty; identifying on
        its values anyway would only add their scatter (on the book car: 0.013 -> 0.016).
        """
        return self.book if self.book_consistent else self.fitted


def _initial_theta(model: WhittleModel) -> np.ndarray:
    """Book car; the road level matched to the measured power; noise 1e-3 of each channel's PSD."""
    theta = np.zeros(model.n_theta)
    road = model.road_spectra(model.book, 1.0)
    P = model.data.periodogram
    diag_p = np.einsum("...ii->...i", P).real
    diag_r = np.einsum("...ii->...i", road).real
    theta[model.n_vehicle] = np.log(np.sum(diag_p[..., 0]) / np.sum(diag_r[..., 0]))
    theta[model.n_vehicle + 1 :] = np.log(1e-3 * np.median(diag_p, axis=(0, 1)))
    return theta


def _updated_damping(lam: float, gain_ratio: float) -> float:
    """Levenberg-Marquardt damping after a downhill step, from its gain ratio.

    ``gain_ratio`` is the actual decrease of the NLL over the one the Fisher model predicted.
    The expected information is not the Hessian where the model misfits (the book car on another
    car's drive, early in a fit): a full scoring step can then overshoot, the NLL still falling
    a little, and the iterates zig-zag across the optimum for ever. A poor ratio damps more.
    """
    if gain_ratio < 0.25:
        return lam * 4.0
    if gain_ratio > 0.75:
        return max(lam / 5.0, 1e-9)
    return lam


def _newton_decrement(ev, free: np.ndarray) -> float:
    g = ev.gradient[free]
    return float(g @ np.linalg.lstsq(ev.fisher[np.ix_(free, free)], g, rcond=1e-12)[0])


def maximise(
    model: WhittleModel, theta0: np.ndarray, max_iterations: int = MAX_ITERATIONS
) -> tuple[np.ndarray, Evaluation, int]:
    """:func:`_maximise`, with numerical failure reported as :class:`NotConverged`."""
    try:
        with np.errstate(all="ignore"):
            return _maximise(model, theta0, max_iterations)
    except np.linalg.LinAlgError:
        raise NotConverged("the fit failed numerically; the book values are kept") from None


def _maximise(
    model: WhittleModel, theta0: np.ndarray, max_iterations: int = MAX_ITERATIONS
) -> tuple[np.ndarray, Evaluation, int]:
    """Levenberg-Marquardt damped Fisher scoring; returns (theta, its evaluation, iterations).

    Noise levels have a floor far below the signal (a noise-free record must not drive them to
    zero); one held at its floor is left out of the step. Raises :class:`NotConverged` when the
    fit does not converge or leaves the plausible range.
    """
    theta = np.asarray(theta0, dtype=float).copy()
    nv = model.n_vehicle
    power = np.einsum("...ii->...i", model.data.periodogram).real
    floor = np.full(theta.size, -np.inf)
    floor[nv + 1 :] = np.log(1e-9 * np.median(power, axis=(0, 1)))
    ceiling = np.full(theta.size, np.inf)
    ceiling[nv + 1 :] = np.log(1e3 * np.max(power, axis=(0, 1)))
    theta = np.clip(theta, floor, ceiling)
    ev = model.evaluate(theta)
    lam = 1e-3
    for it in range(1, max_iterations + 1):
        free = ~((theta <= floor + 1e-9) & (ev.gradient > 0))
        F = ev.fisher[np.ix_(free, free)]
        scale = np.sqrt(np.maximum(np.diag(F), 1e-300))
        Fn = F / np.outer(scale, scale)
        gn = ev.gradient[free] / scale
        decrement = None
        for _ in range(30):
            step = np.zeros_like(theta)
            step[free] = -np.linalg.solve(Fn + lam * np.eye(gn.size), gn) / scale
            step[:nv] = np.clip(step[:nv], -0.3, 0.3)
            trial = np.clip(theta + step, floor, ceiling)
            nll = model.nll(trial)
            if nll < ev.nll:
                decrement = ev.nll - nll
                taken = (trial - theta)[free]
                predicted = -(ev.gradient[free] @ taken) - 0.5 * taken @ F @ taken
                lam = _updated_damping(lam, decrement / predicted if predicted > 0 else 0.0)
                theta = trial
                break
            lam *= 5
        if decrement is None:
            break  # no downhill step: at the optimum to numerical precision
        ev = model.evaluate(theta)
        if np.any(np.abs(theta[:nv]) > LOG_SCALE_LIMIT):
            raise NotConverged(
                "the fit did not converge to a plausible car (a parameter left 0.3-3.3 x its book "
                "value); the book values are kept"
            )
        free = ~((theta <= floor + 1e-9) & (ev.gradient > 0))
        if _newton_decrement(ev, free) < 1e-6 and decrement < 1e-4:
            return theta, ev, it
    free = ~((theta <= floor + 1e-9) & (ev.gradient > 0))
    if _newton_decrement(ev, free) < 1e-3:
        return theta, ev, it
    raise NotConverged(
        f"the fit did not converge in {max_iterations} iterations; the book values are kept"
    )


def _covariance(ev: Evaluation) -> np.ndarray:
    """Covariance of all parameters, the sandwich ``F^-1 F2 F^-1``.

    ``F2`` is the information with squared segment weights, so with unit weights this is
    ``F^-1``; a tiny ridge covers noise levels the data do not resolve.
    """
    fisher = ev.fisher
    ridge = 1e-9 * np.max(np.diag(fisher)) * np.eye(fisher.shape[0])
    inverse = np.linalg.inv(fisher + ridge)
    return inverse @ ev.fisher_squared_weights @ inverse


def _unidentified(cov: np.ndarray, params: tuple[Parameter, ...]) -> list[Combination]:
    w, V = np.linalg.eigh(cov)
    out = []
    for k in np.argsort(w)[::-1]:
        half = Z95 * float(np.sqrt(max(w[k], 0.0)))
        if half <= UNIDENTIFIED_HALF_WIDTH:
            break
        v = V[:, k] * np.sign(V[np.argmax(np.abs(V[:, k])), k])
        out.append(Combination({p.name: float(x) for p, x in zip(params, v)}, half))
    return out


def road_to_noise(book: Vehicle, data: SpectralData) -> tuple[float, np.ndarray]:
    """Median road-to-noise PSD ratio of the first channel with the book car, and that fit's theta.

    Only the road level and the noise levels are fitted (the car is the book's), so a drive with
    no road in it is recognised before the car parameters can wander off on noise.
    """
    model = WhittleModel(book, (), data)
    theta, _, _ = maximise(model, _initial_theta(model))
    road = model.road_spectra(book, float(np.exp(theta[0])))
    return float(np.median(np.einsum("...ii->...i", road).real[..., 0]) / np.exp(theta[1])), theta


def fit_spectra(
    book: Vehicle,
    data: SpectralData,
    params: tuple[Parameter, ...],
    theta0: np.ndarray | None = None,
) -> Calibration:
    """Fit the car to measured spectra (see module docstring).

    Raises :class:`CalibrationError` when the drive shows no road (too smooth for the sensor
    noise) and :class:`NotConverged` when the fit fails.
    """
    diag_p = np.einsum("...ii->...i", data.periodogram).real
    if not np.all(np.isfinite(diag_p)) or np.median(diag_p[..., 0]) <= 0:
        raise CalibrationError(
            "the drive shows no body motion to calibrate from (a smooth road or a car at rest)"
        )
    model = WhittleModel(book, params, data)
    if theta0 is None:
        snr, base = road_to_noise(book, data)
        if snr < MIN_SIGNAL_TO_NOISE:
            raise CalibrationError(
                f"the road is too smooth to calibrate on (or the signals are not this car's, or "
                f"not from where the vehicle file puts the IMU): the road explains only "
                f"{snr:.1f} x the rest of the measured power (at least {MIN_SIGNAL_TO_NOISE:g} x "
                f"needed)"
            )
        # The road level from the pre-fit; the noise levels afresh (with the book car's misfit
        # they may sit at their floor, from where they climb out slowly).
        start = _initial_theta(model)
        start[model.n_vehicle] = base[0]
    else:
        start = np.asarray(theta0, dtype=float)
    theta, ev, iterations = maximise(model, start)
    nv = model.n_vehicle
    full_cov = _covariance(ev)
    cov = full_cov[:nv, :nv]
    unidentified = _unidentified(cov, params)
    for c in unidentified:  # not guessed: the book value stands along what the drive cannot see
        v = np.array([c.weights[p.name] for p in params])
        theta[:nv] -= (v @ theta[:nv]) * v
    sd = np.sqrt(np.maximum(np.diag(full_cov), 0.0))
    estimates = [
        Estimate(
            p,
            float(np.exp(theta[i])),
            float(np.exp(theta[i] - Z95 * sd[i])),
            float(np.exp(theta[i] + Z95 * sd[i])),
        )
        for i, p in enumerate(params)
    ]
    return Calibration(
        book=book,
        fitted=model.vehicle(theta),
        estimates=estimates,
        gd_n0_m3=float(np.exp(theta[nv])),
        gd_interval_95=(
            float(np.exp(theta[nv] - Z95 * sd[nv])),
            float(np.exp(theta[nv] + Z95 * sd[nv])),
        ),
        noise_psd=np.exp(theta[nv + 1 :]),
        covariance=cov,
        unidentified=unidentified,
        iterations=iterations,
        distance_m=data.distance_m,
        n_segments=data.n_segments,
        channels=data.layout.names,
        theta=theta,
    )


def calibrate(
    book: Vehicle, m: Measurements, groups: tuple[str, ...] = DEFAULT_GROUPS
) -> Calibration:
    """Calibrate ``book`` on a drive's measurements (body or IMU signals and speed)."""
    return fit_spectra(book, measured_spectra(m), parameters_for(groups))
