"""``road-id demo`` on the default route: the live positions checked against the route.

The simulator drives the packaged route from its first vertex (odometry distance = route
distance) and publishes GPS fixes; the identifier, given the same route, snaps its profile and
segment ends onto it. From the bag, each ``road/roughness`` segment end that carries
coordinates is compared with the route's position at its distance (horizontal error, m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from msg_adapters import roughness_from_msg
from road_id.io.bags import read_topic_arrays
from road_id.io.route import read_route
from road_id.model.route import GpsModel

ROUGHNESS_TOPIC = "/road/roughness"


def demo_route(length_m: float) -> str:
    """Return the route the demo drives: ``default`` when the drive fits on it, else ''."""
    return "default" if length_m <= read_route("default").length_m else ""


def position_figures(bag: Path) -> tuple[list[str], dict]:
    """Table rows and figures of the live segment ends' error against the route (m)."""
    route = read_route("default")
    ends = []
    for _, msg in read_topic_arrays(bag, ROUGHNESS_TOPIC):
        for seg in roughness_from_msg(msg)[1]:
            for d, lat, lon in (
                (seg.start_m, seg.start_lat_deg, seg.start_lon_deg),
                (seg.end_m, seg.end_lat_deg, seg.end_lon_deg),
            ):
                if lat is not None:
                    ends.append((d, lat, lon))
    if not ends:
        return ["| live segment ends placed by GPS | none |"], {"position_rms_m": None}
    d, lat, lon = (np.array(c) for c in zip(*sorted(set(ends))))
    east, north = route.to_plane(lat, lon)
    true_e, true_n = route.plane_at(d)
    error = np.hypot(east - true_e, north - true_n)
    rms = float(np.sqrt(np.mean(error**2)))
    rows = [
        f"| live segment ends vs the route (GPS {GpsModel().horizontal_rms_m:.1f} m RMS per fix): "
        f"RMS / max error | {rms:.2f} / {error.max():.2f} m ({d.size} ends) |"
    ]
    return rows, {"position_rms_m": rms, "positioned_ends": int(d.size)}
