"""The tyre load the linear car needs to follow a profile (a feature of grnn-smoother)."""

from __future__ import annotations

import numpy as np

from road_id.identification.tyre_load import TyreLoad
from road_id.model.simulation import Simulator
from road_id.model.vehicle import matrices

DX = 0.1


def _exact_ratios(car, elevation: np.ndarray, distance: np.ndarray, u: float) -> np.ndarray:
    """Tyre load / static load of the left front and rear wheel, by the exact simulator."""
    rear = np.interp(distance - car.wheelbase_m, distance, elevation)
    q = np.column_stack([elevation, elevation, rear, rear])
    sim = Simulator(car, DX / u, q0=q[0])
    x = np.vstack([sim.state, sim.advance(q[1:])])
    m = matrices(car)
    load = TyreLoad(car)
    rate = np.gradient(q, DX / u, axis=0)
    kt, ct = np.diag(m.Kt)[[0, 2]], np.diag(m.Ct)[[0, 2]]
    zu, zud = x[:, [0, 2]], x[:, [7, 9]]
    force = kt * (q[:, [0, 2]] - zu) + ct * (rate[:, [0, 2]] - zud)
    return 1.0 + force / load.static_n


def test_a_flat_road_carries_the_static_load(micro_car):
    d = np.arange(0.0, 60.0, DX)
    ratios = TyreLoad(micro_car).ratios(np.full(d.size, 0.3), np.full(d.size, 20.0), d)
    np.testing.assert_allclose(ratios, 1.0, atol=1e-9)


def test_it_is_the_linear_cars_tyre_load_once_the_memory_is_filled(micro_car):
    rng = np.random.default_rng(4)
    d = np.arange(0.0, 200.0, DX)
    e = np.cumsum(rng.normal(0.0, 3e-3, d.size))
    e = np.convolve(e - e.mean(), np.ones(5) / 5, mode="same")
    u = 20.0
    ours = TyreLoad(micro_car).ratios(e, np.full(d.size, u), d)
    exact = _exact_ratios(micro_car, e, d, u)
    settled = d > 60.0  # past the memory and the start transient of both
    err = np.abs(ours[settled] - exact[settled])
    assert np.std(exact[settled]) > 0.2  # a road that loads the tyres hard
    assert err.max() < 0.03, err.max()


def test_a_road_that_falls_away_asks_the_tyre_to_pull(micro_car):
    d = np.arange(0.0, 60.0, DX)
    e = np.where(d < 40.0, 0.0, -0.08)  # an 8 cm step down at 40 m
    ratios = TyreLoad(micro_car).ratios(e, np.full(d.size, 22.0), d)
    just_after = (d > 40.0) & (d < 41.0)
    assert ratios[just_after, 0].min() < 0.0  # a real tyre is in the air here
    assert np.all(ratios[d < 39.9] == 1.0)
    assert np.all(np.isfinite(ratios))


def test_a_standstill_is_the_static_load(micro_car):
    d = np.arange(0.0, 10.0, DX)
    e = np.sin(d)
    ratios = TyreLoad(micro_car).ratios(e, np.zeros(d.size), d)
    assert np.all(ratios == 1.0)


def test_identify_warns_when_a_tyre_was_probably_in_the_air():
    from types import SimpleNamespace

    from road_id.identification.identify import gap_warnings
    from road_id.identification.profile import ProfileEstimate

    n = 10
    est = ProfileEstimate(
        *(np.zeros(n) for _ in range(8)), "grnn-smoother", False, lift_off_fraction=0.12
    )
    m = SimpleNamespace(gaps=SimpleNamespace(invalid_samples=0))
    (warning,) = gap_warnings(m, est)
    assert warning.startswith("a tyre was probably off the road at 12.0 % of the points")
    calm = ProfileEstimate(*(np.zeros(n) for _ in range(8)), "grnn-smoother", False)
    assert gap_warnings(m, calm) == []


def test_it_pickles_for_the_batch_workers(micro_car):
    import pickle

    load = TyreLoad(micro_car)
    d = np.arange(0.0, 30.0, DX)
    e = 0.01 * np.sin(d)
    before = load.ratios(e, np.full(d.size, 20.0), d)
    again = pickle.loads(pickle.dumps(load))
    np.testing.assert_array_equal(again.ratios(e, np.full(d.size, 20.0), d), before)
