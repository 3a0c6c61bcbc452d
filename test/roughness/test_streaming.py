"""Live roughness (StreamingRoughness) against the whole-profile rows."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from road_id.errors import UserError
from road_id.roughness import RoughnessWarning, StreamingRoughness, segment_roughness


# --------------------------------------------------------------------------- live
@pytest.mark.parametrize(
    "dx, n, tracks",
    [
        (0.25, 4137, ("left", "right")),  # 34 m tail: not reported
        (0.25, 4001, ("left", "right", "avg")),  # ends exactly on a segment end
        (0.05, 5600, ("single",)),  # 5-sample moving average, 80 m tail reported
    ],
)
def test_streaming_gives_the_batch_rows(dx: float, n: int, tracks: tuple[str, ...]) -> None:
    rng = np.random.default_rng(n)
    x = np.arange(n) * dx
    data = {t: np.cumsum(rng.normal(0.0, 1e-3, n)) for t in tracks}
    first = tracks[0]
    data[first][n // 4 : n // 4 + 10] = np.nan  # short gap
    data[first][n // 2 : n // 2 + int(60 / dx)] = np.nan  # 60 m gap: drops a segment
    data[first][3 * n // 4 : 3 * n // 4 + 3] = np.nan  # two gaps 5 m apart: a run
    second = 3 * n // 4 + int(5 / dx)
    data[first][second : second + 3] = np.nan  # under the start-up
    data[tracks[-1]][n // 3] = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RoughnessWarning)
        batch = segment_roughness(x, data)
        stream = StreamingRoughness(dx, tracks)
        live, i, emitted_before_end = [], 0, 0
        while i < n:
            m = int(rng.integers(1, 400))
            live += stream.push({t: v[i : i + m] for t, v in data.items()}, x[i : i + m])
            i += m
        emitted_before_end = len(live)
        live += stream.finish()
    assert emitted_before_end >= len(batch) - 2 * len(stream.track_names)
    assert len(live) == len(batch) > 0
    for a, b in zip(batch, live):
        assert (a.start_m, a.track, a.iso_class) == (b.start_m, b.track, b.iso_class)
        if a.end_m - a.start_m < 100.0 - 1e-9:
            # The batch's shorter tail segment is, live, the whole segment partly driven.
            assert b.end_m == a.start_m + 100.0
            assert b.valid_fraction == pytest.approx(
                a.valid_fraction * (x[-1] - a.start_m + dx) / 100.0, abs=1e-9
            )
        else:
            assert (a.end_m, a.valid_fraction) == (b.end_m, b.valid_fraction)
        assert b.iri_m_per_km == pytest.approx(a.iri_m_per_km, rel=1e-9)
        assert b.gd_n0_m3 == pytest.approx(a.gd_n0_m3, rel=1e-9)


def test_streaming_memory_is_bounded_and_bad_pushes_are_errors() -> None:
    stream = StreamingRoughness(0.25, ("single",))
    for i in range(20):
        stream.push({"single": np.zeros(400)}, 0.25 * np.arange(400 * i, 400 * (i + 1)))
    assert stream._run is not None and stream._run._y["single"].size < 2 * 400 + 20
    with pytest.raises(UserError, match="needs the tracks"):
        stream.push({"left": np.zeros(3)}, np.arange(3.0))
    stereo = StreamingRoughness(0.25)
    with pytest.raises(UserError, match="same number"):
        stereo.push({"left": np.zeros(3), "right": np.zeros(4)}, np.arange(3.0))
    stream.finish()
    with pytest.raises(UserError, match="finished"):
        stream.push({"single": np.zeros(3)}, np.arange(3.0))
