"""Acceptance run of the fleet pipeline: 20 drives of 5 vehicles over the 5 km default route.

Two of the five vehicles carry a payload their vehicle model does not know (150 and 250 kg);
4 passes each at 3 % noise, 200 Hz body layout, speeds at the posted limits 50-90 km/h. The
drives go through the real CLI (``road-id batch --manifest`` on a local 2-worker cluster) with
the default identifier (``grnn-smoother``, its model trained at 200 Hz, the drives' rate) and
the merged HRI per 100 m station is compared with the HRI of the true road's axle average.
The merge first registers the passes to each other by their profiles (GPS had them 1.5 m RMS
off; the test checks their relative positions against the truth), then removes the payload
vehicles' gain error and weights each drive by its measured scatter. What it cannot remove is
the error all passes share: the common frame is the mean of the drives' GPS placements (0.37 m
RMS off here, a 0.37 % floor on this road), the identifiers' 0.5-30 m band misses the long
waves the IRI reads (0.3 % of HRI) and the identifiers' own errors over one station are
correlated (the same road and car). A pass whose GPS happened to place it within a few
centimetres reads better than the map (docs/fleet.md sections 3 and 6).

``ROAD_ID_FLEET_METHOD=grnn`` or ``kalman`` runs the same acceptance with another identifier.
"""

from __future__ import annotations

import os
from collections import defaultdict

import numpy as np
import pytest

from road_id.cli import main
from road_id.fleet.simulate import FleetScenario, true_station_hri, write_fleet
from road_id.fleet.store import SegmentStore
from road_id.io.route import read_route
from test.fleet.conftest import placement_errors


@pytest.mark.slow
def test_fleet_merge_meets_the_acceptance(micro_car, tmp_path, capsys):
    route = read_route("default")
    scenario = FleetScenario()
    manifest, road = write_fleet(tmp_path / "drives", route, micro_car, scenario)
    out = tmp_path / "out"
    method = os.environ.get("ROAD_ID_FLEET_METHOD", "grnn-smoother")
    assert (
        main(
            [
                "batch",
                "--manifest",
                manifest,
                "--out",
                str(out),
                "--workers",
                "2",
                "--method",
                method,
            ]
        )
        == 0
    )
    assert "20 drives done, 0 skipped (already done), 0 failed" in capsys.readouterr().out
    truth = true_station_hri(road, route)
    with SegmentStore(out / "segments.duckdb", read_only=True) as store:
        merged = store.merged_rows()
        passes = store.con.execute(
            "SELECT d.drive_id, s.station, s.hri_m_per_km, "
            "v.payload_known FROM segments s JOIN drives d USING "
            "(drive_id) JOIN vehicles v ON v.vehicle_id = d.vehicle_id"
        ).fetchall()
        gains = store.table("vehicle_gains")
        moved = store.con.execute(
            "SELECT r.drive_id, r.station, r.shift_m, r.registered, r.hri_m_per_km, "
            "s.start_m, s.end_m "
            "FROM registration r JOIN segments s USING (drive_id, station) "
            "JOIN drives d USING (drive_id)"
        ).fetchall()
    # Every station between the trimmed ends of the route is rated by all 20 passes.
    assert len(merged) >= 40 and all(m["n_passes"] == 20 and m["n_vehicles"] == 5 for m in merged)
    err = np.array([m["hri_m_per_km"] / truth[m["station"]] - 1 for m in merged])
    within = float(np.mean(np.abs(err) <= 0.05))
    per_pass = defaultdict(list)
    unknown = set()
    for drive_id, station, hri, known in passes:
        per_pass[drive_id].append(hri / truth[station] - 1)
        if not known:
            unknown.add(drive_id)
    pass_within = {d: float(np.mean(np.abs(e) <= 0.05)) for d, e in per_pass.items()}
    pass_rms = {d: float(np.sqrt(np.mean(np.square(e)))) for d, e in per_pass.items()}
    rms = float(np.sqrt(np.mean(err**2)))
    print(
        f"{method}: merged HRI within 5 %: {within:.3f} of {len(merged)} stations, "
        f"RMS error {rms:.4f} (mean {err.mean():+.4f}); "
        f"single passes within 5 %: {min(pass_within.values()):.2f}-"
        f"{max(pass_within.values()):.2f}, RMS {min(pass_rms.values()):.4f}-"
        f"{max(pass_rms.values()):.4f}; gains {[round(g[1], 3) for g in gains]}"
    )
    # Registration: every pass was moved to where the passes agree it was. The drives start at
    # route 0 with an exact odometer, so where each really was is known: GPS had them 1-2 m
    # off, registration puts them relative to each other to centimetres.
    assert all(r[3] for r in moved) and len(moved) == len(passes)
    placed = placement_errors(
        sorted((tmp_path / "drives").glob("*.csv")), out / "pseudonym.key", route
    )
    true_offset = defaultdict(dict)
    for drive_id, station, shift, _, _, a, b in moved:
        true_offset[station][drive_id] = (float(placed[drive_id](0.5 * (a + b))), shift)
    rel = []
    for by_drive in true_offset.values():
        o, s = np.array(list(by_drive.values())).T
        rel += list((o - o.mean()) - s)
    gps = np.sqrt(np.mean([o**2 for v in true_offset.values() for o, _ in v.values()]))
    frame = np.sqrt(
        np.mean([np.mean([o for o, _ in v.values()]) ** 2 for v in true_offset.values()])
    )
    reg_rms = {}
    for drive_id, station, _, _, hri, *_ in moved:
        reg_rms.setdefault(drive_id, []).append(hri / truth[station] - 1)
    reg_rms = {d: float(np.sqrt(np.mean(np.square(e)))) for d, e in reg_rms.items()}
    rel_rms = float(np.sqrt(np.mean(np.square(rel))))
    print(
        f"placement: GPS {gps:.2f} m RMS, registered relative {rel_rms:.3f} m RMS, "
        f"common frame {frame:.2f} m RMS; registered known passes RMS "
        f"{min(reg_rms[d] for d in reg_rms if d not in unknown):.4f}-"
        f"{max(reg_rms[d] for d in reg_rms if d not in unknown):.4f}"
    )
    assert rel_rms < 0.05 and gps > 1.0
    # The merged sigma carries the common frame's uncertainty, estimated from the passes' spread.
    frame_sigma = np.median([m["frame_sigma_m"] for m in merged])
    z = err / np.array([m["sigma_hri_m_per_km"] / m["hri_m_per_km"] for m in merged])
    print(
        f"frame sigma {frame_sigma:.2f} m (true frame error {frame:.2f} m RMS); merged error "
        f"{np.sqrt(np.mean(z**2)):.2f} sigma RMS"
    )
    assert 0.5 < frame_sigma / frame < 2.0
    assert np.sqrt(np.mean(z**2)) < 2.5  # 3.9 without the frame's share
    assert within >= 0.95
    # The merged map's bias (measured: grnn-smoother -0.34 %, kalman +0.04 %, grnn -1.06 %; the
    # default read -1.4 % before the spline onto the rating grid and the drives' own-rate model).
    assert abs(err.mean()) < 0.012
    assert within >= max(pass_within.values())  # never worse than the best pass
    assert rms < np.median(list(pass_rms.values()))  # better than the typical pass
    assert rms < min(pass_rms[d] for d in unknown) / 3  # the payload error is removed
    # The two payload vehicles' gains were estimated (a heavier car reads low: gain > 1).
    assert len(gains) == 2 and all(g[3] and 1.05 < g[1] < 1.5 for g in gains)
    # Repeatability between passes is stored per station.
    cv = [m["repeatability_cv"] for m in merged]
    assert all(c is not None and 0 < c < 0.1 for c in cv)
