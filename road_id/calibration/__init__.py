"""Self-calibration: the car's payload, dampers, springs and tyres from ordinary driving.

Offline (:func:`calibrate`): the Whittle likelihood of a drive's body-response spectra under the
7-DOF model on an ISO 8608 road of unknown level (docs/calibration.md). Online
(:class:`road_id.calibration.online.OnlineCalibrator`): the same fit on spectra accumulated over
a sliding stretch of road.
"""

from road_id.calibration.errors import CalibrationError, NotConverged
from road_id.calibration.fit import Calibration, calibrate, fit_spectra
from road_id.calibration.parameters import DEFAULT_GROUPS, GROUPS, scaled_vehicle

__all__ = [
    "Calibration",
    "CalibrationError",
    "NotConverged",
    "calibrate",
    "fit_spectra",
    "DEFAULT_GROUPS",
    "GROUPS",
    "scaled_vehicle",
]
