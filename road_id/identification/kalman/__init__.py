"""Model-based road estimator: a Kalman filter on the 7-DOF car with the road as states.

Inputs are the body's ``[z5'', z6'', z7'']`` (bounce m/s^2, roll and pitch rad/s^2; body
frame, REP 103) and the forward speed u (m/s), sampled uniformly in time (1 kHz typical). The
output is the elevation (m) of the left and right front tracks with its uncertainty, on a
uniform grid in the front axle's distance from the first input sample (``grid_dx_m``).
Nothing is trained: the model comes from the vehicle YAML and the measured speed. The design
(states, measurements, anti-alias model, road prior, smoother, latency) is described in
``docs/identifiers/kalman.md``.

Modules, by responsibility:

* :mod:`.config`: :class:`KalmanConfig`, :class:`RoadEstimate` and the fixed constants;
* :mod:`.priors`: the sensor noise and road level (Gd(n0)) read from the data;
* :mod:`.measurement`: the input layouts (body, or an IMU at its lever arm);
* :mod:`.antialias`: the anti-alias Butterworth, its exact discretisation and the decimator;
* :mod:`.model`: the car-plus-road state-space model and its road grid;
* :mod:`.smoother`: the Kalman filter and the block fixed-lag smoother (time-stepped);
* :mod:`.distance_smoother`: the same stepped in distance with steady-state gains (the
  default for decimated input), with :mod:`.grid_feed` (its measurements), :mod:`.steady`
  (step models and steady states per speed bin), :mod:`.lowrank` (the return to the steady
  state) and :mod:`.blocks` (steady runs a block of steps at a time);
* :mod:`.estimator`: the streaming front end :class:`KalmanRoadEstimator`.
"""

from road_id.identification.kalman.antialias import Decimator, antialias_analog, foh
from road_id.identification.kalman.config import (
    AA_CUTOFF_FRACTION,
    AA_ORDER,
    CHANNELS,
    KalmanConfig,
    RoadEstimate,
)
from road_id.identification.kalman.estimator import KalmanRoadEstimator, estimate_road
from road_id.identification.kalman.measurement import (
    estimator_input,
    imu_input,
    vertical_specific_force,
)
from road_id.identification.kalman.model import CarRoadModel
from road_id.identification.kalman.priors import (
    estimate_gd_n0,
    estimate_noise_std,
    predicted_body_acc_variance,
)
from road_id.identification.kalman.smoother import RoadKalman

# The names the module had before it became a package (tests reach these internals).
_Decimator = Decimator
_RoadKalman = RoadKalman

__all__ = [
    "AA_CUTOFF_FRACTION",
    "AA_ORDER",
    "CHANNELS",
    "CarRoadModel",
    "Decimator",
    "KalmanConfig",
    "KalmanRoadEstimator",
    "RoadEstimate",
    "RoadKalman",
    "antialias_analog",
    "estimate_gd_n0",
    "estimate_road",
    "estimator_input",
    "estimate_noise_std",
    "foh",
    "imu_input",
    "predicted_body_acc_variance",
    "vertical_specific_force",
]
