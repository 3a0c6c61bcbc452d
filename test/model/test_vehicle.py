"""The 7-DOF model: matrices against the paper's printed ones, modes, vehicle file validation."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from road_id.errors import ConfigError
from road_id.model.vehicle import Corner, body_acceleration_frf, load_vehicle, matrices, modes
from road_id.resources import default_vehicle_file


def _unequal_car():
    """Every corner different, so index errors in K and C cannot cancel."""
    v = load_vehicle()
    corners = tuple(
        Corner(
            unsprung_mass_kg=25.0 + i,
            tyre_stiffness_n_per_m=140e3 + 3e3 * i,
            tyre_damping_ns_per_m=40.0 + 5 * i,
            spring_stiffness_n_per_m=15e3 + 2.1e3 * i,
            damper_ns_per_m=2500.0 + 310 * i,
        )
        for i in range(4)
    )
    return replace(v, corners=corners)


def _printed(v, which: str) -> np.ndarray:
    """Return the paper's eq. (16)/(17), typed from its appendix with the bracket typos fixed."""
    if which == "K":
        t = [c.tyre_stiffness_n_per_m for c in v.corners]
        s = [c.spring_stiffness_n_per_m for c in v.corners]
    else:
        t = [c.tyre_damping_ns_per_m for c in v.corners]
        s = [c.damper_ns_per_m for c in v.corners]
    k1, k3, k5, k7 = t
    k2, k4, k6, k8 = s
    a, b, L = v.a_m, v.b_m, v.track_m
    h = L / 2
    return np.array(
        [
            [k1 + k2, 0, 0, 0, -k2, -h * k2, a * k2],
            [0, k3 + k4, 0, 0, -k4, h * k4, a * k4],
            [0, 0, k5 + k6, 0, -k6, -h * k6, -b * k6],
            [0, 0, 0, k7 + k8, -k8, h * k8, -b * k8],
            [
                -k2,
                -k4,
                -k6,
                -k8,
                k2 + k4 + k6 + k8,
                h * (k2 - k4 + k6 - k8),
                -a * k2 - a * k4 + b * k6 + b * k8,
            ],
            [
                -h * k2,
                h * k4,
                -h * k6,
                h * k8,
                h * (k2 - k4 + k6 - k8),
                h**2 * (k2 + k4 + k6 + k8),
                h * (-a * k2 + a * k4 + b * k6 - b * k8),
            ],
            [
                a * k2,
                a * k4,
                -b * k6,
                -b * k8,
                -a * k2 - a * k4 + b * k6 + b * k8,
                h * (-a * k2 + a * k4 + b * k6 - b * k8),
                a**2 * (k2 + k4) + b**2 * (k6 + k8),
            ],
        ]
    )


@pytest.mark.parametrize("which", ["K", "C"])
def test_matrices_equal_the_papers_printed_ones_for_an_unequal_car(which):
    v = _unequal_car()
    got = getattr(matrices(v), which)
    np.testing.assert_allclose(got, _printed(v, which), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got, got.T)
    assert np.all(np.linalg.eigvalsh(got) > 0)


def test_tyre_input_matrices_and_mass():
    v = _unequal_car()
    m = matrices(v)
    np.testing.assert_allclose(m.Kt[:4], np.diag([c.tyre_stiffness_n_per_m for c in v.corners]))
    assert not m.Kt[4:].any() and not m.Ct[4:].any()
    np.testing.assert_allclose(np.diag(m.M), [25, 26, 27, 28, 920, 239, 948])


def test_micro_car_modes_match_the_reference_within_two_percent():
    by_label = {m.label: m for m in modes(load_vehicle())}
    for label, hz in (("bounce", 1.32), ("pitch", 1.50), ("roll", 1.62)):
        assert by_label[label].undamped_hz == pytest.approx(hz, rel=0.02)
    wheel = [m.undamped_hz for m in by_label.values() if "wheel" in m.label]
    assert len(wheel) == 4 and min(wheel) >= 12.9 * 0.98 and max(wheel) <= 13.1 * 1.02
    assert all(0.6 <= m.damping_ratio <= 0.9 for m in by_label.values())


def test_frf_is_static_gain_free_and_signs_follow_rep103():
    v = load_vehicle()
    H = body_acceleration_frf(v, np.array([1e-3, 1.3]))
    assert np.abs(H[0]).max() < 1e-3  # accelerations vanish at DC
    # Quasi-static: a slow rise under the front-left tyre lifts the left (roll > 0) and the nose
    # (pitch < 0); acceleration ~ -w^2 * displacement, so the sign of Re(H) at low frequency is
    # opposite to the displacement.
    low = body_acceleration_frf(v, np.array([0.05]))[0]
    assert low[1, 0].real < 0 and low[2, 0].real > 0 and low[0, 0].real < 0


def _write(tmp_path: Path, tree: dict) -> Path:
    path = tmp_path / "car.yaml"
    path.write_text(yaml.safe_dump(tree))
    return path


def _tree() -> dict:
    return yaml.safe_load(default_vehicle_file().read_text())


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda t: t["body"].pop("mass_kg"), "body.mass_kg"),
        (
            lambda t: t["corners"]["rear_right"].__setitem__("spring_stiffness_n_per_m", -5.0),
            "corners.rear_right.spring_stiffness_n_per_m",
        ),
        (lambda t: t["geometry"].__setitem__("track_width_m", "wide"), "geometry.track_width_m"),
        (lambda t: t["corners"].pop("front_left"), "corners.front_left"),
        (lambda t: t["body"].__setitem__("roll_inertia_kgm2", 0), "body.roll_inertia_kgm2"),
        (lambda t: t["imu"].__setitem__("position_m", [0, 1]), "imu.position_m"),
        (lambda t: t["imu"].__setitem__("lowpass_hz", -40.0), "imu.lowpass_hz"),
        (lambda t: t["imu"].__setitem__("lowpass_hz", "fast"), "imu.lowpass_hz"),
    ],
)
def test_bad_vehicle_files_name_the_field(tmp_path, mutate, message):
    tree = _tree()
    mutate(tree)
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        load_vehicle(_write(tmp_path, tree))


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_vehicle(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("body: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_vehicle(bad)


def test_digest_changes_with_physics_not_name():
    v = load_vehicle()
    assert v.digest() == replace(v, name="other").digest()
    assert v.digest() != replace(v, mass_kg=921.0).digest()


def test_the_imu_low_pass_is_read_and_only_a_set_one_enters_the_digest(tmp_path):
    v = load_vehicle()
    assert v.imu_lowpass_hz is None
    tree = _tree()
    tree["imu"]["lowpass_hz"] = 40
    filtered = load_vehicle(_write(tmp_path, tree))
    assert filtered.imu_lowpass_hz == 40.0
    assert filtered.digest() != v.digest()
    # Body-acceleration models do not depend on the IMU; models from before the field stay valid.
    assert filtered.digest(include_imu=False) == v.digest(include_imu=False)
    assert replace(v, imu_lowpass_hz=None).digest() == v.digest()
