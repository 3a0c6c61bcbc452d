"""How differently two cars respond: bounce and pitch acceleration per wheel input (magnitude)."""

from __future__ import annotations

import numpy as np

from road_id.calibration.whittle import body_frf
from road_id.model.vehicle import Vehicle

RESPONSE_BAND_HZ = (0.5, 20.0)


def response_error(
    car: Vehicle,
    reference: Vehicle,
    band_hz: tuple[float, float] = RESPONSE_BAND_HZ,
    n_freq: int = 400,
) -> float:
    """Largest relative magnitude difference of ``car``'s bounce and pitch FRF from the reference.

    Over ``band_hz`` (log-spaced frequencies) and each of the four wheel inputs:
    ``max | |H_car| / |H_ref| - 1 |`` for ``z5''`` and ``z7''`` (m/s^2 and rad/s^2 per m of road).
    """
    f = np.geomspace(band_hz[0], band_hz[1], n_freq)
    rows = [0, 2]
    h_car = np.abs(body_frf(car, f)[:, rows, :])
    h_ref = np.abs(body_frf(reference, f)[:, rows, :])
    return float(np.max(np.abs(h_car / h_ref - 1.0)))
