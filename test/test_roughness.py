"""IRI (ASTM E1926), HRI and ISO 8608 class per segment: published vectors and independent references."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from road_id.errors import UserError
from road_id.model.iso8608 import class_gd_n0, displacement_psd
from road_id.roughness import (RoughnessWarning, StreamingRoughness, fit_gd_n0, iri, iri_cumulative, iri_steps,
                               quarter_car_transition, segment_roughness)

V_IRI = 80.0 / 3.6


def iso_road(gd_n0: float, length_m: float, dx: float, seed: int, n_max: float | None = None) -> tuple:
    """Harmonic superposition h(x) = sum sqrt(2 Gd(n_i) dn) cos(2 pi n_i x + phi_i), by inverse FFT.

    Harmonics at n_i = i / length up to Nyquist (or n_max); random phases from ``seed``.
    """
    rng = np.random.default_rng(seed)
    n = int(round(length_m / dx))
    k = np.arange(n // 2 + 1)
    freq = k / (n * dx)
    amp = np.zeros(k.size)
    amp[1:-1] = np.sqrt(2.0 * displacement_psd(freq[1:-1], gd_n0) / (n * dx))
    if n_max is not None:
        amp[freq > n_max] = 0.0
    spectrum = 0.5 * n * amp * np.exp(1j * rng.uniform(0.0, 2.0 * np.pi, k.size))
    return np.arange(n) * dx, np.fft.irfft(spectrum, n)


def golden_slope_response(omega_rad_s: np.ndarray) -> np.ndarray:
    """(z_s - z_u) / z_road of the golden car, written from its two equations of motion.

    z_s'' = -k2 (z_s - z_u) - c (z_s' - z_u');  mu z_u'' = k2 (z_s - z_u) + c (z_s' - z_u') - k1 (z_u - y)
    """
    k1, k2, c, mu = 653.0, 63.3, 6.0, 0.15
    s = 1j * omega_rad_s
    p = c * s + k2
    return -k1 * s ** 2 / ((mu * s ** 2 + p + k1) * (s ** 2 + p) - p ** 2)


# --------------------------------------------------------------------------- published figures
def test_transition_matrix_matches_astm_e1926_at_quarter_metre() -> None:
    st, pr = quarter_car_transition(0.25)
    np.testing.assert_allclose(st[0], [0.9966071, 0.01091514, -0.002083274, 0.0003190145], rtol=2e-6)
    # The published PR[0] is 1e-7 off: a constant slope must be a fixed point, which needs
    # PR[0] = 1 - ST[0,0] - ST[0,2] = 0.00547617 from the published row itself (single precision).
    np.testing.assert_allclose(pr, [0.005476107, 1.388776, 0.2275968, 35.79262], rtol=2e-6, atol=1.1e-7)
    assert pr[0] == pytest.approx(1 - st[0, 0] - st[0, 2], abs=1e-12)


def test_transition_is_exact_for_any_spacing() -> None:
    """Two exact steps of dx equal one exact step of 2 dx (a ZOH-consistent discretisation)."""
    for dx in (0.01, 0.1, 0.3):
        st1, pr1 = quarter_car_transition(dx)
        st2, pr2 = quarter_car_transition(2 * dx)
        np.testing.assert_allclose(st1 @ st1, st2, atol=1e-12)
        np.testing.assert_allclose(st1 @ pr1 + pr1, pr2, rtol=1e-10, atol=1e-12)


def test_world_bank_test_vector() -> None:
    x = np.arange(0.0, 40.0 + 1e-9, 0.25)
    y = np.interp(x, [0.0, 1.0, 3.0, 5.0, 40.0], [0.0, 0.0, 0.020, 0.0, 0.0])
    cum = iri_cumulative(x, y)
    for at, expected in {5: 7.82931, 10: 5.08670, 11: 4.80283, 20: 2.95143, 30: 2.04955}.items():
        i = int(round(at / 0.25))
        assert abs(cum[i] - expected) <= 1e-5, (at, cum[i], expected)


def test_cumulative_ends_at_whole_profile_iri() -> None:
    x, y = iso_road(class_gd_n0("C"), 300.0, 0.25, seed=4)
    assert iri_cumulative(x, y)[-1] == pytest.approx(iri(x, y), rel=1e-12)


# --------------------------------------------------------------------------- independent check
@pytest.mark.parametrize("dx", [0.025, 0.05])
def test_sinusoid_steady_state_matches_frequency_response(dx: float) -> None:
    """mean |z_s' - z_u'| = (2/pi) |H| * slope amplitude of the 250 mm moving average (a sinc)."""
    amplitude = 0.005
    worst = 0.0
    for wavelength in (1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0):
        x = np.arange(0.0, 3000.0 + 1e-9, dx)
        y = amplitude * np.sin(2 * np.pi * x / wavelength + 0.3)
        steps = iri_steps(x, y)
        steady = steps.rectified_m_per_km[steps.centre_m > 500.0].mean()
        base = steps.smoothing_samples * dx
        assert base == pytest.approx(0.25)
        omega_x = 2 * np.pi / wavelength
        expected = 1000 * (2 / np.pi) * amplitude * omega_x * abs(np.sinc(base / wavelength)) \
            * abs(golden_slope_response(np.array(omega_x * V_IRI)))
        worst = max(worst, abs(steady / expected - 1))
        assert steady == pytest.approx(expected, rel=0.01), wavelength
    print(f"sinusoid dx={dx}: worst relative IRI error {worst:.2e}")


def test_iri_does_not_depend_on_the_spacing() -> None:
    """The same road (harmonics to 2 cycles/m) sampled at 0.05 m and 0.25 m gives the same IRI."""
    fine_x, fine_y = iso_road(class_gd_n0("C"), 2000.0, 0.05, seed=11, n_max=2.0)
    coarse_x, coarse_y = fine_x[::5], fine_y[::5]
    assert iri(coarse_x, coarse_y) == pytest.approx(iri(fine_x, fine_y), rel=0.02)


# --------------------------------------------------------------------------- ISO class
def test_iso_class_of_generated_roads_per_250_m_segment() -> None:
    ratios = []
    for seed, name in enumerate("ABCDE"):
        gd = class_gd_n0(name)
        x, y = iso_road(gd, 2500.0, 0.25, seed=100 + seed)
        rows = segment_roughness(x, {"single": y}, segment_m=250.0)
        assert len(rows) == 10
        hits = np.mean([r.iso_class == name for r in rows])
        print(f"class {name}: {hits:.0%} of 250 m segments right")
        assert hits >= 0.9, name
        ratios += [r.gd_n0_m3 / gd for r in rows]
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.1)


def test_fit_gd_n0_on_a_100_m_record_is_unbiased() -> None:
    """A 100 m record resolves 30 m only three times; the slope periodogram still has no bias."""
    ratios = []
    for seed in range(20):
        x, y = iso_road(256e-6, 100.0, 0.25, seed=200 + seed)
        ratios.append(fit_gd_n0(x, y) / 256e-6)
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.1)


@pytest.mark.parametrize("name", ["B", "C", "D"])
def test_rough_guide_iri_against_gd(name: str) -> None:
    gd = class_gd_n0(name)
    x, y = iso_road(gd, 10000.0, 0.25, seed=ord(name))
    guide = 0.54 * np.sqrt(gd / 1e-6)
    value = iri(x, y)
    print(f"class {name}: IRI {value:.3f} m/km, guide {guide:.3f}")
    assert value == pytest.approx(guide, rel=0.15)
    assert fit_gd_n0(x, y) == pytest.approx(gd, rel=0.1)


# --------------------------------------------------------------------------- segments and tracks
def test_segments_tracks_and_hri() -> None:
    x, left = iso_road(256e-6, 1000.0, 0.25, seed=1)
    _, other = iso_road(256e-6, 1000.0, 0.25, seed=2)
    right = 0.8 * left + 0.6 * other
    rows = segment_roughness(x, {"left": left, "right": right}, segment_m=100.0)
    # 0 .. 999.75 m: nine full segments and a 99.75 m tail (more than half a segment).
    assert [r.track for r in rows[:3]] == ["left", "right", "hri"]
    assert len(rows) == 30
    assert rows[-1].start_m == 900.0 and rows[-1].end_m == pytest.approx(999.75)
    avg = 0.5 * (left + right)
    steps = iri_steps(x, avg)
    first = (steps.centre_m >= 0) & (steps.centre_m < 100)
    assert rows[2].iri_m_per_km == pytest.approx(steps.rectified_m_per_km[first].mean(), rel=1e-12)
    for r in rows:
        assert np.isfinite([r.iri_m_per_km, r.gd_n0_m3]).all() and r.valid_fraction == 1.0
    # An estimator's own average replaces (left + right) / 2 for the HRI.
    with_avg = segment_roughness(x, {"left": left, "right": right, "avg": left}, segment_m=100.0)
    assert with_avg[2].iri_m_per_km == pytest.approx(with_avg[0].iri_m_per_km)


def test_short_tail_is_not_reported_and_said_so() -> None:
    x = np.arange(0.0, 230.0 + 1e-9, 0.25)
    y = 0.003 * np.sin(x)
    with pytest.warns(RoughnessWarning, match=r"last 30\.00 m"):
        rows = segment_roughness(x, {"single": y}, segment_m=100.0)
    assert [(r.start_m, r.end_m) for r in rows] == [(0.0, 100.0), (100.0, 200.0)]


# --------------------------------------------------------------------------- bad input
def test_profile_shorter_than_startup_is_a_clear_error() -> None:
    x = np.arange(0.0, 10.0, 0.25)
    with pytest.raises(UserError, match="11 m"):
        iri(x, np.zeros_like(x))
    with pytest.raises(UserError, match="11 m"):
        segment_roughness(x, {"single": np.zeros_like(x)})


def test_non_monotonic_distance_is_an_error() -> None:
    x = np.arange(0.0, 50.0, 0.25)
    x[40] = x[38]
    with pytest.raises(UserError, match="increase strictly: sample 40"):
        iri(x, np.zeros_like(x))


def test_irregular_spacing_is_resampled_with_a_warning() -> None:
    rng = np.random.default_rng(5)
    x_reg, y_reg = iso_road(256e-6, 1000.0, 0.1, seed=6, n_max=2.0)
    x = np.sort(x_reg[0] + (x_reg - x_reg[0]) * 1.0 + rng.uniform(-0.03, 0.03, x_reg.size))
    x[0], x[-1] = x_reg[0], x_reg[-1]
    y = np.interp(x, x_reg, y_reg)
    with pytest.warns(RoughnessWarning, match=r"resampled .* uniform spacing of 0\.1"):
        value = iri(x, y)
    assert value == pytest.approx(iri(x_reg, y_reg), rel=0.03)


def test_nan_stretch_is_excluded_from_its_segment_and_named() -> None:
    x, y = iso_road(256e-6, 500.0, 0.25, seed=8)
    clean = segment_roughness(x, {"single": y})
    holed = y.copy()
    holed[(x >= 230.0) & (x <= 240.0)] = np.nan
    holed[(x >= 400.0) & (x < 470.0)] = np.nan          # 70 % of the fifth segment
    with pytest.warns(RoughnessWarning) as record:
        rows = segment_roughness(x, {"single": holed})
    text = " ".join(str(w.message) for w in record)
    assert "230.00-240.00 m" in text and "400.00-469.75 m" in text
    assert "400.00-499.75 m" in text                     # the dropped (tail) segment is named
    assert [r.start_m for r in rows] == [0.0, 100.0, 200.0, 300.0]
    assert rows[0] == clean[0] and rows[1] == clean[1]   # before the gap: untouched
    assert 0.85 < rows[2].valid_fraction < 0.95
    assert rows[2].iri_m_per_km == pytest.approx(clean[2].iri_m_per_km, rel=0.25)
    for r in rows:
        assert np.isfinite([r.iri_m_per_km, r.gd_n0_m3, r.valid_fraction]).all()


def test_all_missing_profile_is_an_error_not_nan() -> None:
    x = np.arange(0.0, 50.0, 0.25)
    y = np.full_like(x, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RoughnessWarning)
        with pytest.raises(UserError, match="start-up"):
            iri(x, y)


def test_bad_tracks_and_parameters() -> None:
    x = np.arange(0.0, 50.0, 0.25)
    z = np.zeros_like(x)
    with pytest.raises(UserError, match="both 'left' and 'right'"):
        segment_roughness(x, {"left": z})
    with pytest.raises(UserError, match="unknown track"):
        segment_roughness(x, {"middle": z})
    with pytest.raises(UserError, match="segment length"):
        segment_roughness(x, {"single": z}, segment_m=0.0)
    with pytest.raises(UserError, match="band_wavelength_m"):
        segment_roughness(x, {"single": z}, band_wavelength_m=(30.0, 0.5))
    with pytest.raises(UserError, match="has 3 elevations"):
        iri(x, z[:3])


# --------------------------------------------------------------------------- live
@pytest.mark.parametrize("dx, n, tracks", [
    (0.25, 4137, ("left", "right")),            # 34 m tail: not reported
    (0.25, 4001, ("left", "right", "avg")),     # ends exactly on a segment end
    (0.05, 5600, ("single",)),                  # 5-sample moving average, 80 m tail reported
])
def test_streaming_gives_the_batch_rows(dx: float, n: int, tracks: tuple[str, ...]) -> None:
    rng = np.random.default_rng(n)
    x = np.arange(n) * dx
    data = {t: np.cumsum(rng.normal(0.0, 1e-3, n)) for t in tracks}
    first = tracks[0]
    data[first][n // 4:n // 4 + 10] = np.nan                # short gap
    data[first][n // 2:n // 2 + int(60 / dx)] = np.nan      # 60 m gap: drops a segment
    data[first][3 * n // 4:3 * n // 4 + 3] = np.nan         # two gaps 5 m apart: a run
    data[first][3 * n // 4 + int(5 / dx):3 * n // 4 + int(5 / dx) + 3] = np.nan  # under the start-up
    data[tracks[-1]][n // 3] = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RoughnessWarning)
        batch = segment_roughness(x, data)
        stream = StreamingRoughness(dx, tracks)
        live, i, emitted_before_end = [], 0, 0
        while i < n:
            m = int(rng.integers(1, 400))
            live += stream.push({t: v[i:i + m] for t, v in data.items()})
            i += m
        emitted_before_end = len(live)
        live += stream.finish()
    assert emitted_before_end >= len(batch) - 2 * len(stream.track_names)
    assert len(live) == len(batch) > 0
    for a, b in zip(batch, live):
        assert (a.start_m, a.end_m, a.track, a.iso_class, a.valid_fraction) == \
            (b.start_m, b.end_m, b.track, b.iso_class, b.valid_fraction)
        assert b.iri_m_per_km == pytest.approx(a.iri_m_per_km, rel=1e-9)
        assert b.gd_n0_m3 == pytest.approx(a.gd_n0_m3, rel=1e-9)


def test_streaming_memory_is_bounded_and_bad_pushes_are_errors() -> None:
    stream = StreamingRoughness(0.25, ("single",))
    for _ in range(20):
        stream.push({"single": np.zeros(400)})
    assert stream._y["single"].size < 2 * 400 + 20
    with pytest.raises(UserError, match="needs the tracks"):
        stream.push({"left": np.zeros(3)})
    stereo = StreamingRoughness(0.25)
    with pytest.raises(UserError, match="same number"):
        stereo.push({"left": np.zeros(3), "right": np.zeros(4)})
    stream.finish()
    with pytest.raises(UserError, match="finished"):
        stream.push({"single": np.zeros(3)})
