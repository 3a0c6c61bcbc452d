"""Road generation speed and level: ours (filtered noise, harmonics) against `roadprofile`.

5 km at 0.1 m spacing, class C. Prints the time of each, the ratio against roadprofile measured in
this run, and each road's PSD level at n0 = 0.1 cycles/m (Welch) next to the class's geometric
mean 256e-6 m^3 (roadprofile uses the class's upper bound 512e-6 m^3; see docs/road.md section 1).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from benchmarks._timing import best_time
from road_id.model.road import make_profile

LENGTH_M, DX_M = 5000.0, 0.1


def _gd_n0(profile: np.ndarray) -> float:
    f, p = signal.welch(profile, fs=1 / DX_M, nperseg=4096)
    band = (f >= 0.07) & (f <= 0.14)
    return float(np.mean(p[band] * (f[band] / 0.1) ** 2))  # waviness 2: Gd(n0) = Gd(n) (n/n0)^2


def main() -> None:
    """Time both generators on one 5 km class C road and print times, ratios and PSD levels."""
    import roadprofile

    peer = roadprofile.RoadProfile()
    peer.set_profile_class("C")
    np.random.seed(0)
    peer_road = {}
    t_peer = best_time(
        lambda: peer_road.setdefault("p", peer.generate(L=LENGTH_M, dx=DX_M)),
        repeat=1,
        warmup=False,
    )
    t_fwn = best_time(lambda: make_profile(256e-6, LENGTH_M, method="fwn", dx_m=DX_M, seed=1))
    t_harm = best_time(
        lambda: make_profile(256e-6, LENGTH_M, method="harmonic", dx_m=DX_M, seed=1)
    )
    ours_fwn = make_profile(256e-6, LENGTH_M, method="fwn", dx_m=DX_M, seed=1).left_m
    ours_harm = make_profile(256e-6, LENGTH_M, method="harmonic", dx_m=DX_M, seed=1).left_m
    print(
        f"   roadprofile (baseline)        {t_peer * 1e3:10.1f} ms   "
        f"Gd(n0) {_gd_n0(peer_road['p'].profile):.3e} m^3"
    )
    print(
        f"   road_id filtered white noise  {t_fwn * 1e3:10.1f} ms   {t_peer / t_fwn:10.0f}x   "
        f"Gd(n0) {_gd_n0(ours_fwn):.3e} m^3 (two tracks)"
    )
    print(
        f"   road_id harmonic (FFT)        {t_harm * 1e3:10.1f} ms   {t_peer / t_harm:10.0f}x   "
        f"Gd(n0) {_gd_n0(ours_harm):.3e} m^3 (two tracks)   target >= 100x"
    )
    print("   class C geometric mean 2.560e-04 m^3; roadprofile's 'C' is the upper bound 5.12e-04")
