"""Why a drive cannot calibrate the car."""

from __future__ import annotations

from road_id.errors import UserError


class CalibrationError(UserError):
    """The drive cannot calibrate the car: too short, too smooth, no body motion."""


class NotConverged(Exception):
    """The fit did not converge to a plausible car; the book values stand."""
