"""The reference network: centreline features along the route, and merging passes onto it."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from road_id.cli import main
from road_id.errors import UserError
from road_id.fleet.network import Pass, drive_scatter_sigmas, merge_passes
from road_id.fleet.stations import fixed_stations, network_stretches
from road_id.fleet.store import SegmentStore
from road_id.io.route import read_route


def _centrelines(route, cuts_m, offset_m=3.0, extra=True) -> str:
    """Features covering the route between ``cuts_m``, drawn 3 m to the side of it."""
    features = []
    for i, (a, b) in enumerate(zip(cuts_m[:-1], cuts_m[1:])):
        s = np.linspace(a, b, 7)
        east, north = route.plane_at(s)
        heading = route.heading_at(s)
        lat, lon = route.from_plane(
            east + offset_m * np.sin(heading), north - offset_m * np.cos(heading)
        )
        features.append(
            {
                "type": "Feature",
                "id": f"R7-{i:03d}",
                "properties": {},
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[x, y] for x, y in zip(lon, lat)],
                },
            }
        )
    if extra:  # a road of the network that the route does not take
        features.append(
            {
                "type": "Feature",
                "properties": {"segment_id": "side-road"},
                "geometry": {"type": "LineString", "coordinates": [[8.60, 47.40], [8.61, 47.41]]},
            }
        )
    return json.dumps({"type": "FeatureCollection", "features": features})


def test_network_features_along_the_route_become_stretches():
    route = read_route("default")
    stretches = network_stretches(_centrelines(route, [0, 130, 250, 420, 600]), route)
    assert [s.segment_id for s in stretches] == ["R7-000", "R7-001", "R7-002", "R7-003"]
    assert [round(s.start_m) for s in stretches] == [0, 130, 250, 420]
    assert [round(s.end_m) for s in stretches] == [130, 250, 420, 600]
    with pytest.raises(UserError, match="no feature lies along route"):
        network_stretches(json.dumps({"type": "FeatureCollection", "features": []}), route)
    twice = json.loads(_centrelines(route, [0, 100, 200], extra=False))
    twice["features"][1]["id"] = "R7-000"
    with pytest.raises(UserError, match="appears twice"):
        network_stretches(json.dumps(twice), route)
    fixed = fixed_stations(route)
    assert len(fixed) == 49 and fixed[3].start_m == 300.0 and fixed[3].segment_id == "3"


@pytest.mark.slow
def test_batch_rates_the_network_segments_and_map_exports_their_ids(
    short_drives, tmp_path, capsys
):
    route = read_route("default")
    network = tmp_path / "centrelines.geojson"
    network.write_text(_centrelines(route, [0, 90, 230, 300, 480, 600]))
    out = tmp_path / "out"
    assert (
        main(
            [
                "batch",
                *map(str, short_drives[:2]),
                "--network",
                str(network),
                "--out",
                str(out),
                "--method",
                "kalman",
                "--trim-m",
                "80",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    assert "2 drives done" in capsys.readouterr().out
    with SegmentStore(out / "segments.duckdb", read_only=True) as store:
        merged = store.merged_rows()
    # 80 m (plus the placement guard) trimmed from 0-600 m: the whole segments in between.
    assert [m["segment_id"] for m in merged] == ["R7-001", "R7-002", "R7-003"]
    assert all(m["n_passes"] == 2 and m["hri_m_per_km"] > 0 for m in merged)
    assert main(["map", str(out / "segments.duckdb"), "--out", str(tmp_path / "map")]) == 0
    collection = json.loads((tmp_path / "map" / "segments.geojson").read_text())
    assert [f["properties"]["segment_id"] for f in collection["features"]] == [
        "R7-001",
        "R7-002",
        "R7-003",
    ]
    shape = json.loads(network.read_text())["features"][1]["geometry"]["coordinates"]
    assert collection["features"][0]["geometry"]["coordinates"] == shape  # the network's own


def test_merge_weights_gains_and_repeatability():
    passes = []
    for k in range(6):
        passes += [
            Pass(k, "a", 2.0, 0.1, None, None, 1e-4),
            Pass(k, "b", 2.2, 0.2, None, None, 1e-4),
            Pass(k, "heavy", 1.6, 0.1, None, None, 0.64e-4),
        ]
    merged, gains = merge_passes(passes, {"a": True, "b": True, "heavy": False})
    assert len(gains) == 1 and gains[0].estimated
    ref = (2.0 / 0.01 + 2.2 / 0.04) / (1 / 0.01 + 1 / 0.04)
    assert gains[0].gain == pytest.approx(ref / 1.6)
    m = merged[0]
    assert m.n_passes == 3 and m.n_vehicles == 3
    values = np.array([2.0, 2.2, ref])
    weights = np.array([100.0, 25.0, 1 / (0.1 * ref / 1.6) ** 2])
    assert m.hri_m_per_km == pytest.approx(np.sum(weights * values) / np.sum(weights))
    assert m.repeatability_m_per_km == pytest.approx(np.std(values, ddof=1))
    assert m.sigma_hri_m_per_km == pytest.approx(np.std(values, ddof=1) / np.sqrt(3))
    # Too few shared stations: no gain is estimated, the vehicle is left as it is.
    merged, gains = merge_passes(passes[:6], {"a": True, "b": True, "heavy": False})
    assert not gains[0].estimated and gains[0].gain == 1.0


def test_each_drive_is_weighted_by_its_own_measured_scatter():
    # Four drives over 30 stations with relative errors of 0.5, 1, 2 and 4 %, whose identifier
    # sigmas claim the opposite order: the drives' scatter against each other sets the weights.
    rng = np.random.default_rng(5)
    truth = rng.uniform(1.0, 3.0, 30)
    spread = {"d0": 0.005, "d1": 0.01, "d2": 0.02, "d3": 0.04}
    claimed = {"d0": 0.08, "d1": 0.06, "d2": 0.04, "d3": 0.02}
    passes = [
        Pass(k, f"v{d}", t * (1 + rng.normal(0, s)), t * claimed[d], None, None, 1e-4, d)
        for d, s in spread.items()
        for k, t in enumerate(truth)
    ]
    known = {f"v{d}": True for d in spread}
    measured = drive_scatter_sigmas(passes, known)
    rel = {p.drive_id: p.sigma / p.hri for p in measured}
    assert sorted(rel, key=rel.get) == ["d0", "d1", "d2", "d3"]
    merged, _ = merge_passes(passes, known)
    err = np.array([m.hri_m_per_km for m in merged]) / truth - 1
    anonymous = [replace(p, drive_id="") for p in passes]  # no drive: the identifier's sigma
    plain, _ = merge_passes(anonymous, known)
    err_plain = np.array([m.hri_m_per_km for m in plain]) / truth - 1
    assert np.sqrt(np.mean(err**2)) < 0.006 < np.sqrt(np.mean(err_plain**2))
