"""IRI (ASTM E1926 golden quarter car): published vectors and an independent frequency response."""

from __future__ import annotations

import numpy as np
import pytest

from road_id.model.iso8608 import class_gd_n0
from road_id.roughness import iri, iri_cumulative, iri_steps, quarter_car_transition

from .roads import V_IRI, golden_slope_response, iso_road


# --------------------------------------------------------------------------- published figures
def test_transition_matrix_matches_astm_e1926_at_quarter_metre() -> None:
    st, pr = quarter_car_transition(0.25)
    np.testing.assert_allclose(
        st[0], [0.9966071, 0.01091514, -0.002083274, 0.0003190145], rtol=2e-6
    )
    # The published PR[0] is 1e-7 off: a constant slope must be a fixed point, which needs
    # PR[0] = 1 - ST[0,0] - ST[0,2] = 0.00547617 from the published row itself (single
    # precision).
    np.testing.assert_allclose(
        pr, [0.005476107, 1.388776, 0.2275968, 35.79262], rtol=2e-6, atol=1.1e-7
    )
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
    """Mean |z_s' - z_u'| = (2/pi) |H| * slope amplitude of the 250 mm moving average (a sinc)."""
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
        expected = (
            1000
            * (2 / np.pi)
            * amplitude
            * omega_x
            * abs(np.sinc(base / wavelength))
            * abs(golden_slope_response(np.array(omega_x * V_IRI)))
        )
        worst = max(worst, abs(steady / expected - 1))
        assert steady == pytest.approx(expected, rel=0.01), wavelength
    print(f"sinusoid dx={dx}: worst relative IRI error {worst:.2e}")


def test_iri_does_not_depend_on_the_spacing() -> None:
    """The same road (harmonics to 2 cycles/m) sampled at 0.05 m and 0.25 m gives the same IRI."""
    fine_x, fine_y = iso_road(class_gd_n0("C"), 2000.0, 0.05, seed=11, n_max=2.0)
    coarse_x, coarse_y = fine_x[::5], fine_y[::5]
    assert iri(coarse_x, coarse_y) == pytest.approx(iri(fine_x, fine_y), rel=0.02)
