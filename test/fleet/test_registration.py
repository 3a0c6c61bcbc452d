"""Registering passes by their profiles (road_id.fleet.registration): no ROS, no cluster."""

from __future__ import annotations

import numpy as np

from road_id.fleet.registration import PassProfile, Shift, register_passes, registered_tracks
from road_id.model.road import make_profile

DX = 0.05


def _road(length_m: float = 2400.0, seed: int = 11):
    road = make_profile(256e-6, length_m, seed=seed, x0_m=-50.0)
    return road.distance_m, 0.5 * (road.left_m + road.right_m)


def _pass(drive_id, x_road, z_road, start_m, end_m, offset, rng, noise=0.1):
    """Return a pass GPS placed ``offset(x)`` m behind where it was (it reads x + offset)."""
    x = DX * np.arange(round(start_m / DX), round(end_m / DX) + 1)
    z = np.interp(x + offset(x), x_road, z_road)
    z = z + noise * np.std(z) * rng.standard_normal(z.size)  # identification error
    return PassProfile(drive_id, float(x[0]), DX, {"avg": z})


def _offsets(rng, n):
    """Per pass: a GPS offset that wanders slowly, 1-3 m, along the route."""
    out = []
    for _ in range(n):
        a, b, phase = rng.normal(0, 2.0), rng.normal(0, 0.8), rng.uniform(0, 6)
        out.append(lambda x, a=a, b=b, p=phase: a + b * np.sin(x / 700.0 + p))
    return out


def test_passes_are_registered_to_each_other_to_centimetres():
    rng = np.random.default_rng(5)
    xr, zr = _road()
    offsets = _offsets(rng, 6)
    spans = [(200, 2200), (250, 2000), (400, 2300), (200, 1500), (900, 2300), (300, 2250)]
    profiles = [
        _pass(f"d{i}", xr, zr, a, b, off, rng)
        for i, ((a, b), off) in enumerate(zip(spans, offsets))
    ]
    shifts = register_passes(profiles)
    assert all(s.registered for s in shifts.values())
    errors = []
    for c in np.arange(1000.0, 1400.0, 50.0):  # where every pass covers the road
        true = np.array([off(c) for off in offsets])
        got = np.array([shifts[f"d{i}"].at(c) for i in range(6)])
        assert abs(got.sum()) < 1e-6  # the common frame is the passes' mean placement
        errors += list((true - true.mean()) - got)
    assert np.sqrt(np.mean(np.square(errors))) < 0.03  # GPS had them 1-3 m apart
    # Pass against pass wherever both are, stretches only some passes cover included: to the same
    # centimetres, except within 100 m of an end (fewer windows; the last one is held).
    for i, j in [(0, 3), (2, 4), (1, 5)]:
        a, b = shifts[f"d{i}"], shifts[f"d{j}"]
        c = np.intersect1d(a.centre_m, b.centre_m)
        rel = (offsets[i](c) - offsets[j](c)) - (a.at(c) - b.at(c))
        inner = (c > c[0] + 100) & (c < c[-1] - 100)
        assert inner.sum() >= 10 and np.sqrt(np.mean(rel[inner] ** 2)) < 0.03
        assert np.max(np.abs(rel)) < 0.25


def test_a_pass_of_another_road_is_not_registered_and_the_rest_are():
    rng = np.random.default_rng(6)
    xr, zr = _road()
    xo, zo = _road(seed=99)
    offsets = _offsets(rng, 4)
    profiles = [_pass(f"d{i}", xr, zr, 200, 2200, offsets[i], rng) for i in range(3)]
    profiles.append(_pass("stranger", xo, zo, 200, 2200, offsets[3], rng))
    shifts = register_passes(profiles)
    assert not shifts["stranger"].registered
    assert np.all(shifts["stranger"].at(np.array([500.0, 1500.0])) == 0.0)  # left where GPS put it
    assert np.nanmax(shifts["stranger"].correlation) < 0.5
    true = np.array([offsets[i](1200.0) for i in range(3)])
    got = np.array([shifts[f"d{i}"].at(1200.0) for i in range(3)])
    assert np.max(np.abs((true - true.mean()) - got)) < 0.05


def test_the_longest_pass_of_another_road_is_no_anchor_and_far_passes_still_register():
    """A stranger covers the most road; one pass overlaps only passes the anchor does not."""
    rng = np.random.default_rng(9)
    xr, zr = _road()
    xo, zo = _road(seed=98)
    offsets = _offsets(rng, 4)
    spans = [(200, 1200), (300, 1400), (1000, 2300), (200, 900)]
    profiles = [
        _pass(f"d{i}", xr, zr, a, b, off, rng)
        for i, ((a, b), off) in enumerate(zip(spans, offsets))
    ]
    profiles.insert(0, _pass("stranger", xo, zo, 100, 2300, lambda x: 0 * x, rng))
    shifts = register_passes(profiles)
    assert not shifts["stranger"].registered
    assert all(shifts[f"d{i}"].registered for i in range(4))
    for i, j, c in [(0, 1, 600.0), (0, 3, 500.0), (1, 2, 1150.0), (2, 0, 1100.0)]:
        rel = (offsets[i](c) - offsets[j](c)) - (shifts[f"d{i}"].at(c) - shifts[f"d{j}"].at(c))
        assert abs(rel) < 0.05, (i, j, rel)


def test_a_pass_that_correlates_with_nothing_leaves_every_pass_unregistered():
    rng = np.random.default_rng(7)
    xr, zr = _road()
    profiles = [
        _pass(f"d{i}", xr, zr, 200, 2200, lambda x: 0 * x, rng, noise=5.0) for i in range(3)
    ]
    shifts = register_passes(profiles)
    assert not any(s.registered for s in shifts.values())  # noise alone never registers


def test_moving_a_pass_keeps_its_holes_and_is_exact_without_a_shift():
    rng = np.random.default_rng(8)
    xr, zr = _road(800.0)
    p = _pass("d0", xr, zr, 100, 700, lambda x: 0 * x, rng)
    z = p.tracks["avg"].copy()
    z[4000:4100] = np.nan  # 5 m the identifier did not rate (a gap)
    p = PassProfile("d0", p.start_m, DX, {"avg": z})
    other = _pass("d1", xr, zr, 100, 700, lambda x: 1.3 + 0 * x, rng)
    shifts = register_passes([p, other])
    assert shifts["d0"].registered and abs(shifts["d0"].at(400.0) - (-0.65)) < 0.03
    grid, tracks = registered_tracks(p, shifts["d0"])
    moved = tracks["avg"]
    hole = (grid > p.start_m + 4000 * DX - 0.6) & (grid < p.start_m + 4099 * DX - 0.7)
    assert np.all(np.isnan(moved[hole]))  # no road invented across the gap
    assert np.isfinite(moved).sum() >= np.isfinite(z).sum() - 30
    s0 = shifts["d0"]
    still = Shift(s0.centre_m, 0 * s0.window_shift_m, s0.correlation, True)
    grid0, tracks0 = registered_tracks(p, still)
    np.testing.assert_allclose(grid0, p.x_m, atol=1e-9)
    np.testing.assert_allclose(tracks0["avg"], z, atol=1e-12, equal_nan=True)


def test_batch_registers_a_mixed_fleet_and_names_the_pass_it_cannot(
    short_drives, tmp_path, capsys
):
    """Register a mixed fleet: 200 Hz, 1 kHz, a jittered lossy IMU, a pass of another road.

    Five 600 m passes at 70-90 km/h, a shorter one at 1 kHz and 50 km/h, an IMU at 397.3 Hz with
    jittered stamps and 1 % of its samples dropped, and a pass of another road.
    """
    from road_id.cli import main
    from road_id.fleet.store import SegmentStore
    from road_id.io.route import read_route
    from test.fleet.conftest import placement_errors, simulate

    short = simulate(
        tmp_path / "short_1khz.csv", length_m=450, seed=30, speed_kmh=50, rate_hz=1000
    )
    jittery = simulate(
        tmp_path / "imu_397hz.csv",
        length_m=600,
        seed=32,
        speed_kmh=60,
        imu_rate_hz=397.3,
        start=["--jitter-s", "0.0002", "--drop-fraction", "0.01"],
    )
    stranger = simulate(tmp_path / "stranger.csv", length_m=600, seed=31, road_seed=9)
    inputs = [*map(str, short_drives), str(short), str(jittery), str(stranger)]
    out = tmp_path / "out"
    args = ["batch", *inputs, "--out", str(out), "--workers", "1", "--method", "kalman"]
    assert main([*args, "--trim-m", "100"]) == 0
    printed = capsys.readouterr().out
    assert "registration: 7 drives placed by their profiles" in printed
    assert printed.strip().endswith("stranger.csv")  # named, kept where GPS placed it
    with SegmentStore(out / "segments.duckdb", read_only=True) as store:
        rows = store.con.execute(
            "SELECT r.drive_id, r.station, r.shift_m, s.start_m, s.end_m FROM registration r "
            "JOIN segments s USING (drive_id, station) WHERE r.shift_m IS NOT NULL"
        ).fetchall()
    placed = placement_errors(inputs, out / "pseudonym.key", read_route("default"))
    by_station: dict[int, list[tuple[float, float]]] = {}
    for drive_id, station, shift, a, b in rows:
        by_station.setdefault(station, []).append((float(placed[drive_id](0.5 * (a + b))), shift))
    rel = []
    for pairs in by_station.values():
        true, got = np.array(pairs).T
        rel += list((true - true.mean()) - got)
    # A short drive's GPS fit gets its scale wrong by up to 1 % (its profile stretched by a metre
    # over one 100 m window): 6 cm RMS here, 1.4 cm on the 5 km passes of the acceptance
    assert len(rel) >= 12 and np.sqrt(np.mean(np.square(rel))) < 0.1


def test_passes_that_only_overlap_each_other_form_a_group_of_their_own():
    rng = np.random.default_rng(12)
    xr, zr = _road()
    offsets = _offsets(rng, 7)
    spans = [(200, 1500)] * 4 + [(1650, 2300)] * 3  # two stretches no pass links
    profiles = [
        _pass(f"d{i}", xr, zr, a, b, off, rng)
        for i, ((a, b), off) in enumerate(zip(spans, offsets))
    ]
    shifts = register_passes(profiles)
    assert all(s.registered for s in shifts.values())
    for group, c in ((range(4), 800.0), (range(4, 7), 2000.0)):  # each in its own mean frame
        true = np.array([offsets[i](c) for i in group])
        got = np.array([shifts[f"d{i}"].at(c) for i in group])
        assert np.max(np.abs((true - true.mean()) - got)) < 0.05


def test_a_few_missing_samples_in_every_window_do_not_stop_registration():
    rng = np.random.default_rng(13)
    xr, zr = _road()
    offsets = _offsets(rng, 3)
    profiles = []
    for i in range(3):
        p = _pass(f"d{i}", xr, zr, 200, 1800, offsets[i], rng)
        z = p.tracks["avg"].copy()
        z[::1000] = np.nan  # one sample in every 50 m lost
        profiles.append(PassProfile(p.drive_id, p.start_m, DX, {"avg": z}))
    shifts = register_passes(profiles)
    assert all(s.registered for s in shifts.values())
    true = np.array([off(1000.0) for off in offsets])
    got = np.array([shifts[f"d{i}"].at(1000.0) for i in range(3)])
    assert np.max(np.abs((true - true.mean()) - got)) < 0.05


def test_frame_uncertainty_where_the_longest_passes_do_not_reach_and_whole_stations_only():
    from road_id.fleet.network import Pass
    from road_id.fleet.registered_passes import registered_passes
    from road_id.fleet.stations import Stretch, rate_stretches

    rng = np.random.default_rng(14)
    xr, zr = _road()
    offsets = _offsets(rng, 7)
    spans = [(190, 1500.5)] * 4 + [(1090, 2310)] * 3  # the first four end just past station 14
    profiles = [
        _pass(f"d{i}", xr, zr, a, b, off, rng)
        for i, ((a, b), off) in enumerate(zip(spans, offsets))
    ]
    stations = [Stretch(k, str(k), 100.0 * k, 100.0 * (k + 1), ()) for k in range(2, 23)]
    passes = []
    for p in profiles:
        mine = [st for st in stations if p.x_m[0] <= st.start_m and st.end_m <= p.x_m[-1]]
        rated = rate_stretches(p.x_m, {"single": p.tracks["avg"]}, mine)
        for k, row in rated.items():
            h = row["single"].iri_m_per_km
            passes.append(Pass(k, "v", h, 0.01 * h, None, None, 1e-4, p.drive_id))
    out, rows, frame = registered_passes(passes, profiles, stations)
    counts = {}
    for r in rows:
        counts.setdefault(r.station, 0)
        counts[r.station] += r.shift_m is not None
    # Every station two or more registered passes rated has the frame's share, the stations
    # only the three shorter passes cover (16-22) included.
    assert {k for k, n in counts.items() if n >= 2} <= set(frame)
    assert all(f.sigma_m > 0 and 0 <= f.relative_hri_sigma < 0.05 for f in frame.values())
    assert {16, 20} <= set(frame)
    # A pass moved back by more than its last 0.5 m no longer holds station 14 (1400-1500 m)
    # whole: it keeps its GPS-placed value there; the others are rated where registered.
    kept = {(p.drive_id, p.station): p.hri for p in passes}
    at_14 = {r.drive_id: r for r in rows if r.station == 14 and r.drive_id < "d4"}
    short = [r for r in at_14.values() if r.shift_m < -0.5]
    assert short and all(not r.registered for r in short)
    assert all(r.hri_m_per_km == kept[(r.drive_id, 14)] for r in short)
    assert all(r.registered for r in at_14.values() if r.shift_m > 0.0)
    assert len(out) == len(passes)


def test_map_reads_a_database_of_an_older_version(tmp_path, capsys):
    from road_id.cli import main
    from road_id.fleet.store import SegmentStore

    db = tmp_path / "segments.duckdb"
    with SegmentStore(db) as store:  # today's schema, then the column the old one lacked gone
        store.con.execute(
            "INSERT INTO merged (station, segment_id, start_m, end_m, geometry_json, "
            "hri_m_per_km, sigma_hri_m_per_km, gd_n0_m3, iso_class, n_passes, n_vehicles) "
            "VALUES (3, '3', 300, 400, '[[8.54, 47.37], [8.55, 47.38]]', 6.5, 0.1, 1e-4, 'B', 2, "
            "1)"
        )
        store.con.execute("ALTER TABLE merged DROP COLUMN frame_sigma_m")
    with SegmentStore(db, read_only=True) as store:
        rows = store.merged_rows()
    assert len(rows) == 1 and rows[0]["frame_sigma_m"] is None and rows[0]["hri_m_per_km"] == 6.5
    assert main(["map", str(db), "--out", str(tmp_path / "map")]) == 0
