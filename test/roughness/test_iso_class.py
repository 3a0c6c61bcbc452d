"""ISO 8608 class fit (Gd(n0), waviness 2) on generated roads of known class."""

from __future__ import annotations

import numpy as np
import pytest

from road_id.model.iso8608 import class_gd_n0
from road_id.roughness import fit_gd_n0, iri, segment_roughness

from .roads import iso_road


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
