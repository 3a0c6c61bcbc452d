"""ISO 8608 road profiles for two wheel tracks, generated in distance so one road serves any speed.

A :class:`TrackProfile` holds the left and right track elevations (m) on a uniform grid in
distance along the path (m, frame ``odom`` x). Wheel inputs for the full car come from
:func:`wheel_inputs`: the front wheels at the front axle's position, the rear wheels at the same
tracks one wheelbase behind (the exact rear delay ``(a + b) / u`` at any speed).

Two generators (docs/road.md sections 2 and 3):

* filtered white noise (paper eq. 10, completed), an exact AR(1) in distance with one-sided PSD
  ``Gq(n0) n0^2 / (n00^2 + n^2)``, ``n00 = 0.011`` 1/m; streaming in chunks
  (:class:`FilteredNoiseRoad`);
* harmonic superposition ``h(x) = sum sqrt(2 Gd(n_i) dn) cos(2 pi n_i x + phi_i)`` with random
  phases, evaluated by FFT (O(N log N)); one whole road at a time.

Left/right coherence: the paper's ``G_xy(s) = (a0 + a1 s + a2 s^2)/(b0 + b1 s + b2 s^2)``
filters the left track's white noise. ``s`` is read as the Laplace variable of time at the
paper's reference speed 80 km/h, so in distance ``s_t = u_ref s_x``; this fixes the coherence as
a function of wavelength, the same at every speed. Independent noise through a filter ``N`` with
``|G|^2 + |N|^2 = 1`` completes it, so each track is a true class road and the magnitude-squared
coherence between tracks is ``|G|^2``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy import signal

from road_id.model.iso8608 import N0_CYCLES_PER_M, displacement_psd

N00_CYCLES_PER_M = 0.011
COHERENCE_REFERENCE_SPEED_MPS = 80.0 / 3.6
# Paper section 3, eq. (3): numerator a0, a1, a2 and denominator b0, b1, b2 (s in 1/s).
COHERENCE_NUM = (3.1815, 0.2063, 0.0108)
COHERENCE_DEN = (3.223, 0.59, 0.0327)
DEFAULT_DX_M = 0.05


@dataclass(frozen=True)
class TrackProfile:
    """Left and right track elevations (m) at ``x0_m + i * dx_m`` (m along the path)."""

    x0_m: float
    dx_m: float
    left_m: np.ndarray
    right_m: np.ndarray

    def __post_init__(self) -> None:
        if self.left_m.shape != self.right_m.shape or self.left_m.ndim != 1:
            raise ValueError("left and right tracks must be 1-D arrays of equal length")
        if not self.dx_m > 0:
            raise ValueError(f"dx_m must be > 0, got {self.dx_m}")

    @property
    def distance_m(self) -> np.ndarray:
        """Distance (m) of every sample along the path."""
        return self.x0_m + self.dx_m * np.arange(self.left_m.size)

    @property
    def end_m(self) -> float:
        """Distance (m) of the last sample."""
        return self.x0_m + self.dx_m * (self.left_m.size - 1)

    def at(self, x_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return left and right elevation (m) at positions ``x_m`` (m), piecewise-linear.

        ValueError for positions outside the profile.
        """
        x = np.asarray(x_m, dtype=float)
        if x.size and (x.min() < self.x0_m - 1e-9 or x.max() > self.end_m + 1e-9):
            raise ValueError(
                f"positions {x.min():.2f}..{x.max():.2f} m fall outside the road "
                f"profile {self.x0_m:.2f}..{self.end_m:.2f} m"
            )
        grid = self.distance_m
        return np.interp(x, grid, self.left_m), np.interp(x, grid, self.right_m)


def wheel_inputs(
    profile: TrackProfile, front_axle_m: np.ndarray, wheelbase_m: float
) -> np.ndarray:
    """Return road heights (N, 4) under the FL, FR, RL, RR tyres at front-axle positions (m)."""
    fl, fr = profile.at(front_axle_m)
    rl, rr = profile.at(np.asarray(front_axle_m) - wheelbase_m)
    return np.column_stack([fl, fr, rl, rr])


# --------------------------------------------------------------------------- coherence
def coherence_tf_distance(
    u_ref_mps: float = COHERENCE_REFERENCE_SPEED_MPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Return G_xy in the distance Laplace variable: (num, den), highest power first."""
    a0, a1, a2 = COHERENCE_NUM
    b0, b1, b2 = COHERENCE_DEN
    return (
        np.array([a2 * u_ref_mps**2, a1 * u_ref_mps, a0]),
        np.array([b2 * u_ref_mps**2, b1 * u_ref_mps, b0]),
    )


def coherence_magnitude_squared(n_cycles_per_m: np.ndarray) -> np.ndarray:
    """Target magnitude-squared coherence ``|G_xy|^2`` of the tracks at spatial frequency n."""
    num, den = coherence_tf_distance()
    s = 2j * np.pi * np.asarray(n_cycles_per_m, dtype=float)
    return np.abs(np.polyval(num, s) / np.polyval(den, s)) ** 2


def _coherence_filters(
    dx_m: float,
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Return discrete (bilinear) G and its complement N, ``|G|^2 + |N|^2 = 1`` on the unit circle.

    N = D / B where D is the minimum-phase spectral factor of ``B B* - A A*``.
    """
    num, den = coherence_tf_distance()
    b_g, a_g = signal.bilinear(num, den, fs=1.0 / dx_m)
    # Laurent polynomial P(z) = A_den(z) A_den(1/z) - B_num(z) B_num(1/z) (coefficients in z^-k).
    laurent = np.convolve(a_g, a_g[::-1]) - np.convolve(b_g, b_g[::-1])
    roots = np.roots(laurent)
    inside = roots[np.abs(roots) < 1.0]
    if inside.size != (laurent.size - 1) // 2:
        raise RuntimeError("coherence filter has |G| >= 1 somewhere: cannot complete it")
    d = np.real(np.poly(inside))
    # Match |D(1)|^2 = P(1): both sides evaluated at z = 1.
    d *= np.sqrt(laurent.sum()) / abs(d.sum())
    return (b_g, a_g), (d, a_g)


# --------------------------------------------------------------------------- filtered white noise
def fwn_variance(gd_n0_m3: float) -> float:
    """Stationary variance (m^2) of the filtered-white-noise road: ``Gq n0^2 pi / (2 n00)``."""
    return gd_n0_m3 * N0_CYCLES_PER_M**2 * np.pi / (2.0 * N00_CYCLES_PER_M)


def fwn_psd(n_cycles_per_m: np.ndarray, gd_n0_m3: float) -> np.ndarray:
    """One-sided PSD (m^3) of the filtered-white-noise road model (before sampling)."""
    n = np.asarray(n_cycles_per_m, dtype=float)
    return gd_n0_m3 * N0_CYCLES_PER_M**2 / (N00_CYCLES_PER_M**2 + n**2)


class FilteredNoiseRoad:
    """Streaming two-track filtered-white-noise road; ``generate(n)`` continues where it left off.

    Each track is an exact AR(1) sampling of ``dq/dx = -2 pi n00 q + 2 pi n0 sqrt(Gq(n0)) w(x)``
    at spacing ``dx_m``, started in its stationary distribution. The right track's innovations are
    ``G e_left + N e_independent`` (see module docstring).
    """

    def __init__(self, gd_n0_m3: float, dx_m: float = DEFAULT_DX_M, seed: int | None = 0) -> None:
        if not gd_n0_m3 > 0:
            raise ValueError(f"Gd(n0) must be > 0 m^3, got {gd_n0_m3}")
        if not dx_m > 0:
            raise ValueError(f"dx must be > 0 m, got {dx_m}")
        self.gd_n0_m3 = float(gd_n0_m3)
        self.dx_m = float(dx_m)
        self._rng = np.random.default_rng(seed)
        self._rho = float(np.exp(-2.0 * np.pi * N00_CYCLES_PER_M * dx_m))
        var = fwn_variance(gd_n0_m3)
        self._innovation_std = float(np.sqrt(var * (1.0 - self._rho**2)))
        (self._bg, self._ag), (self._bn, self._an) = _coherence_filters(dx_m)
        self._zg = np.zeros(max(self._ag.size, self._bg.size) - 1)
        self._zn = np.zeros(max(self._an.size, self._bn.size) - 1)
        # Stationary start; the tracks' DC coherence G(0)^2 carried into the initial state.
        g0 = float(np.sum(self._bg) / np.sum(self._ag))
        e0 = self._rng.standard_normal(2)
        self._state = np.sqrt(var) * np.array(
            [e0[0], g0 * e0[0] + np.sqrt(max(0.0, 1 - g0**2)) * e0[1]]
        )

    def generate(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the next ``n`` samples of the left and right tracks (m)."""
        e_left = self._rng.standard_normal(n)
        e_other = self._rng.standard_normal(n)
        from_left, self._zg = signal.lfilter(self._bg, self._ag, e_left, zi=self._zg)
        independent, self._zn = signal.lfilter(self._bn, self._an, e_other, zi=self._zn)
        e_right = from_left + independent
        out = []
        for k, e in enumerate((e_left, e_right)):
            # q[i] = rho q[i-1] + std e[i], with q[-1] the carried state.
            y, _ = signal.lfilter(
                [self._innovation_std], [1.0, -self._rho], e, zi=[self._rho * self._state[k]]
            )
            self._state[k] = y[-1]
            out.append(y)
        return out[0], out[1]

    def chunks(self, chunk: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Endless chunks of ``chunk`` samples (a long drive without holding the whole road)."""
        while True:
            yield self.generate(chunk)


def filtered_noise_profile(
    gd_n0_m3: float,
    length_m: float,
    dx_m: float = DEFAULT_DX_M,
    seed: int | None = 0,
    x0_m: float = 0.0,
) -> TrackProfile:
    """Generate a filtered-white-noise road of ``length_m`` starting at ``x0_m``."""
    n = int(np.ceil(length_m / dx_m)) + 1
    left, right = FilteredNoiseRoad(gd_n0_m3, dx_m, seed).generate(n)
    return TrackProfile(x0_m=x0_m, dx_m=dx_m, left_m=left, right_m=right)


# ------------------------------------------------------------------------ harmonic superposition
def harmonic_profile(
    gd_n0_m3: float,
    length_m: float,
    dx_m: float = DEFAULT_DX_M,
    seed: int | None = 0,
    x0_m: float = 0.0,
    n_min_cycles_per_m: float = N00_CYCLES_PER_M,
) -> TrackProfile:
    """ISO road by harmonic superposition with random phases (the paper's ADAMS road), via FFT.

    Harmonics at ``n_i = i / (N dx)`` between ``n_min`` and the Nyquist frequency, each of
    amplitude ``sqrt(2 Gd(n_i) dn)``; the right track's harmonics are
    ``G(n) c_left + N(n) c_independent`` with ``|G|^2 + |N|^2 = 1`` so its expected PSD is the
    class's and its coherence ``|G_xy|^2``.
    The profile is periodic over its length (the FFT's period).
    """
    if not gd_n0_m3 > 0:
        raise ValueError(f"Gd(n0) must be > 0 m^3, got {gd_n0_m3}")
    rng = np.random.default_rng(seed)
    n_samples = int(np.ceil(length_m / dx_m)) + 1
    n = np.fft.rfftfreq(n_samples, d=dx_m)
    dn = 1.0 / (n_samples * dx_m)
    keep = n >= n_min_cycles_per_m
    amplitude = np.zeros_like(n)
    amplitude[keep] = np.sqrt(2.0 * displacement_psd(n[keep], gd_n0_m3) * dn)
    phase_left, phase_other = rng.uniform(0.0, 2.0 * np.pi, (2, n.size))
    c_left = amplitude * np.exp(1j * phase_left)
    c_other = amplitude * np.exp(1j * phase_other)
    num, den = coherence_tf_distance()
    g = np.polyval(num, 2j * np.pi * n) / np.polyval(den, 2j * np.pi * n)
    c_right = g * c_left + np.sqrt(np.clip(1.0 - np.abs(g) ** 2, 0.0, None)) * c_other
    # h_j = Re(sum_i c_i exp(2 pi i k j / N)); irfft returns (2 / N) of that for bins 0 < k < N/2
    # (the DC bin is never populated since n_min > 0).
    left = np.fft.irfft(c_left, n=n_samples) * (n_samples / 2.0)
    right = np.fft.irfft(c_right, n=n_samples) * (n_samples / 2.0)
    return TrackProfile(x0_m=x0_m, dx_m=dx_m, left_m=left, right_m=right)


# --------------------------------------------------------------------------- factory
def make_profile(
    gd_n0_m3: float,
    length_m: float,
    *,
    method: str = "fwn",
    dx_m: float = DEFAULT_DX_M,
    seed: int | None = 0,
    x0_m: float = 0.0,
) -> TrackProfile:
    """Generate a road by either method ('fwn' filtered white noise, 'harmonic' superposition)."""
    if method == "fwn":
        return filtered_noise_profile(gd_n0_m3, length_m, dx_m, seed, x0_m)
    if method == "harmonic":
        return harmonic_profile(gd_n0_m3, length_m, dx_m, seed, x0_m)
    raise ValueError(f"unknown road method {method!r}; use 'fwn' or 'harmonic'")


def profile_from_samples(
    distance_m: np.ndarray, left_m: np.ndarray, right_m: np.ndarray, dx_m: float = DEFAULT_DX_M
) -> TrackProfile:
    """Resample a measured two-track profile (any increasing spacing) onto a uniform grid."""
    d = np.asarray(distance_m, dtype=float)
    if d.size < 2 or np.any(np.diff(d) <= 0):
        raise ValueError("profile distance must increase strictly and hold at least two samples")
    for name, track in (("left", left_m), ("right", right_m)):
        if not np.all(np.isfinite(track)):
            raise ValueError(
                f"the {name} track has missing or non-finite elevations; fill or cut them first"
            )
    grid = d[0] + dx_m * np.arange(int(np.floor((d[-1] - d[0]) / dx_m)) + 1)
    return TrackProfile(
        x0_m=float(d[0]),
        dx_m=dx_m,
        left_m=np.interp(grid, d, left_m),
        right_m=np.interp(grid, d, right_m),
    )
