"""The Whittle likelihood of measured spectra under the 7-DOF car on a random two-track road.

Model of segment k at speed ``u_k`` (the road model of ``road_id.model.response``): the four wheel
inputs have the cross-spectrum ``S_L (v1 v1^H + v2 v2^H)`` with ``S_L`` the filtered-white-noise
ISO 8608 PSD in time at level ``Gd(n0)``, ``v1 = [1, G, d, G d]`` and
``v2 = sqrt(1 - |G|^2) [0, 1, 0, d]`` (completed left/right coherence ``G``, exact rear delay
``d = exp(-j w (a + b) / u)``); the measured channels add white noise of one level per channel:

    S_k(f) = Gd * S_L1(f / u_k) / u_k * (Y v1 v1^H Y^H + Y v2 v2^H Y^H) + diag(sigma^2)

with ``Y`` the channel FRF of the car. The negative log-likelihood of the periodograms ``P_k(f)``
(complex Wishart, one degree of freedom each) is ``sum_k,f log det S + tr(S^-1 P)``; its gradient
and Fisher information follow from ``dS`` (central differences in the log parameters).

The parameter vector is ``[log vehicle scales..., log Gd(n0), log sigma^2 per channel]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.calibration.parameters import Parameter, log_scales, scaled_vehicle
from road_id.calibration.spectra import SpectralData, channel_frf
from road_id.model.road import coherence_tf_distance, fwn_psd
from road_id.model.vehicle import BOUNCE, Vehicle, matrices

FD_STEP = 1e-4


def body_frf(vehicle: Vehicle, freq_hz: np.ndarray) -> np.ndarray:
    """Body FRF (F, 3, 4) from wheel displacements to [z5'', z6'', z7''] (batched solve)."""
    m = matrices(vehicle)
    w = 2 * np.pi * np.asarray(freq_hz, dtype=float)[:, None, None]
    dyn = -(w**2) * m.M + 1j * w * m.C + m.K
    Z = np.linalg.solve(dyn, m.Kt + 1j * w * m.Ct)
    return -(w**2) * Z[:, BOUNCE:]


@dataclass(frozen=True)
class Evaluation:
    """NLL, gradient (P,) and Fisher information (P, P) at one parameter vector."""

    nll: float
    gradient: np.ndarray
    fisher: np.ndarray
    fisher_squared_weights: np.ndarray  # the information with squared segment weights (sandwich)


class WhittleModel:
    """Model spectra and likelihood of ``data`` for a book car and the parameters to estimate."""

    def __init__(self, book: Vehicle, params: tuple[Parameter, ...], data: SpectralData) -> None:
        self.book, self.params, self.data = book, params, data
        # Model frequencies: each kept bin smoothed by the taper's spectral window.
        # A real process's spectrum is even: the window's reach below 0 Hz folds back (|f|).
        f = np.abs(data.freq_hz[:, None] + data.kernel_offsets_hz[None, :])
        f = np.maximum(f, 1e-3).ravel()
        self._model_freq = f
        self._shape = (data.freq_hz.size, data.kernel_offsets_hz.size)
        # Each segment at the speeds of its parts (K, Q), unless the speed is steady throughout.
        nodes = data.speed_mps[:, None] if data.speed_nodes_mps is None else data.speed_nodes_mps
        if np.all(np.abs(nodes / data.speed_mps[:, None] - 1.0) < 0.005):
            nodes = data.speed_mps[:, None]
        self._node_weights = (
            np.ones(1) if nodes.shape[1] == 1 else np.asarray(data.node_weights, dtype=float)
        )
        u = nodes[..., None]  # (K, Q, 1)
        n = f[None, None, :] / u  # (K, Q, F) cycles/m
        self._road_unit = fwn_psd(n, 1.0) / u  # m^2/Hz at Gd = 1
        num, den = coherence_tf_distance()
        g = np.polyval(num, 2j * np.pi * n) / np.polyval(den, 2j * np.pi * n)
        d = np.exp(-2j * np.pi * f[None, None, :] * book.wheelbase_m / u)
        one, zero = np.ones_like(g), np.zeros_like(g)
        self._v1 = np.stack([one, g, d, g * d], axis=-1)  # (K, Q, F, 4)
        comp = np.sqrt(np.clip(1 - np.abs(g) ** 2, 0, None))
        self._v2 = np.stack([zero, comp, zero, comp * d], axis=-1)
        self.n_vehicle = len(params)
        self.n_channels = data.periodogram.shape[-1]
        self.n_theta = self.n_vehicle + 1 + self.n_channels
        self._w = data.segment_weights

    # ------------------------------------------------------------------ model
    def vehicle(self, theta: np.ndarray) -> Vehicle:
        """Return the book car scaled by the vehicle part of ``theta`` (log scales)."""
        return scaled_vehicle(self.book, log_scales(theta[: self.n_vehicle], self.params))

    def road_spectra(self, vehicle: Vehicle, gd_n0_m3: float = 1.0) -> np.ndarray:
        """Road-induced channel spectra (K, F, p, p) of ``vehicle`` at level ``gd_n0_m3``."""
        f = self._model_freq
        Y = channel_frf(self.data.layout, body_frf(vehicle, f), f)
        r1 = np.einsum("fpj,kqfj->kqfp", Y, self._v1)
        r2 = np.einsum("fpj,kqfj->kqfp", Y, self._v2)
        outer = r1[..., :, None] * np.conj(r1[..., None, :]) + r2[..., :, None] * np.conj(
            r2[..., None, :]
        )
        fine = (
            np.einsum(
                "kqfab,q->kfab", self._road_unit[..., None, None] * outer, self._node_weights
            )
            * gd_n0_m3
        )
        fine = fine.reshape(fine.shape[0], *self._shape, *fine.shape[-2:])
        return np.einsum("kfjab,j->kfab", fine, self.data.kernel_weights)

    def spectra(self, theta: np.ndarray) -> np.ndarray:
        """Model channel spectra (K, F, p, p) including the measurement noise."""
        nv = self.n_vehicle
        S = self.road_spectra(self.vehicle(theta), float(np.exp(theta[nv])))
        noise = np.exp(theta[nv + 1 :])
        idx = np.arange(self.n_channels)
        S[..., idx, idx] += noise
        return S

    # ------------------------------------------------------------------ likelihood
    def nll(self, theta: np.ndarray) -> float:
        """Return the Whittle negative log-likelihood of the data at ``theta``."""
        S = self.spectra(theta)
        return self._nll(S)

    def _nll(self, S: np.ndarray) -> float:
        sign, logdet = np.linalg.slogdet(S)
        if np.any(sign.real <= 0):
            return float("inf")
        Sinv = np.linalg.inv(S)
        per_segment = np.sum(
            logdet + np.einsum("...ij,...ji->...", Sinv, self.data.periodogram).real, axis=1
        )
        return float(self._w @ per_segment)

    def evaluate(self, theta: np.ndarray) -> Evaluation:
        """NLL, gradient and expected (Fisher) information at ``theta``."""
        theta = np.asarray(theta, dtype=float)
        S = self.spectra(theta)
        Sinv = np.linalg.inv(S)
        nv = self.n_vehicle
        dS = []
        for i in range(self.n_theta):
            if i < nv:
                step = np.zeros_like(theta)
                step[i] = FD_STEP
                dS.append(
                    (self.spectra(theta + step) - self.spectra(theta - step)) / (2 * FD_STEP)
                )
            elif i == nv:  # d S / d log Gd is the road part itself
                road = S.copy()
                idx = np.arange(self.n_channels)
                road[..., idx, idx] -= np.exp(theta[nv + 1 :])
                dS.append(road)
            else:
                c = i - nv - 1
                d = np.zeros_like(S)
                d[..., c, c] = np.exp(theta[i])
                dS.append(d)
        A = np.stack([Sinv @ d for d in dS])  # (P, K, F, p, p)
        B = Sinv @ self.data.periodogram  # S^-1 P
        w = self._w
        grad = np.array(
            [
                w
                @ np.sum(
                    np.einsum("...ii->...", a) - np.einsum("...ij,...ji->...", a, B), axis=1
                ).real
                for a in A
            ]
        )
        per_segment = np.einsum("akfij,bkfji->kab", A, A).real
        fisher = np.einsum("k,kab->ab", w, per_segment)
        fisher2 = np.einsum("k,kab->ab", w**2, per_segment)
        return Evaluation(
            self._nll(S), grad, 0.5 * (fisher + fisher.T), 0.5 * (fisher2 + fisher2.T)
        )
