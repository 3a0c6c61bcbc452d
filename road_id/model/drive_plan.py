"""What a simulated drive covers: the road under it, where it starts and how long it lasts."""

from __future__ import annotations

from dataclasses import dataclass

from road_id.errors import UserError
from road_id.model.road import TrackProfile, make_profile
from road_id.model.vehicle import Vehicle

DEFAULT_LENGTH_M = 1000.0
MAX_LENGTH_M = 1.0e5  # 100 km: longer drives belong in several files (memory)
ROAD_MARGIN_M = 5.0  # generated road beyond the wheelbase at both ends (m)


@dataclass(frozen=True)
class DrivePlan:
    """A road and the stretch of it the front axle drives: from ``start_m`` for ``length_m``."""

    road: TrackProfile
    start_m: float
    length_m: float
    speed_mps: float

    @property
    def duration_s(self) -> float:
        """Drive duration (s) at the constant ``speed_mps``."""
        return self.length_m / self.speed_mps


def plan_drive(
    vehicle: Vehicle,
    speed_mps: float,
    *,
    length_m: float | None = None,
    duration_s: float | None = None,
    gd_n0_m3: float | None = None,
    road: TrackProfile | None = None,
    road_method: str = "fwn",
    seed: int = 0,
) -> DrivePlan:
    """Plan a constant-speed drive over ``road`` (a measured profile) or a generated ISO road.

    The length is ``length_m``, else ``duration_s * speed``, else all of a measured road after the
    first wheelbase, else :data:`DEFAULT_LENGTH_M`. Raises UserError on what cannot be driven.
    """
    if not (speed_mps > 0 and speed_mps < float("inf")):
        raise UserError(f"speed must be a finite number > 0 m/s, got {speed_mps}")
    for name, value in (("length", length_m), ("duration", duration_s)):
        if value is not None and not (value > 0 and value < float("inf")):
            raise UserError(f"the drive {name} must be a finite number > 0, got {value}")
    asked = (
        length_m
        if length_m is not None
        else (duration_s * speed_mps if duration_s is not None else None)
    )
    if road is not None:
        start = road.x0_m + vehicle.wheelbase_m
        available = road.end_m - start
        length = available if asked is None else asked
        if length > available + 1e-9:
            raise UserError(
                f"the road holds {available:.1f} m after the first wheelbase; "
                f"asked for {length:.1f} m"
            )
        return DrivePlan(road, start, length, speed_mps)
    length = DEFAULT_LENGTH_M if asked is None else asked
    if length > MAX_LENGTH_M:
        raise UserError(
            f"a {length:.3g} m drive is too long to simulate at once "
            f"(at most {MAX_LENGTH_M:.0f} m)"
        )
    if gd_n0_m3 is None or not (gd_n0_m3 > 0 and gd_n0_m3 < float("inf")):
        raise UserError(f"the road level Gd(n0) must be a finite number > 0 m^3, got {gd_n0_m3}")
    margin = vehicle.wheelbase_m + ROAD_MARGIN_M
    generated = make_profile(
        gd_n0_m3, length + 2 * margin, method=road_method, seed=seed, x0_m=-margin
    )
    return DrivePlan(generated, 0.0, length, speed_mps)
