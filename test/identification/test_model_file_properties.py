"""Property tests of ``road_id.identification.model_file.load_model`` on damaged and forged files.

A model file is user input: flipped or overwritten bytes, a truncated download, arrays of the
wrong shape, type or with NaN, and garbled metadata must each give a :class:`UserError` (one line,
``road-id`` exits 2), never ``zlib.error``/``TokenError``/``TypeError`` tracebacks (issue 11), and
a file that loads must hold only finite numbers.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from road_id.errors import UserError
from road_id.identification.model_file import load_model, save_model
from road_id.identification.training import TrainingSpec, train

FAST = settings(max_examples=50, deadline=None)
TINY = TrainingSpec(
    method="ridge", speeds_kmh=(80.0,), classes=("C",), length_m=200.0, window_s=(-0.5, 0.5)
)  # 0.1 s to train: the file's structure is what matters here


class _Tiny(tuple):
    def __repr__(self) -> str:  # keeps hypothesis' failure reports short
        return "<tiny ridge model file>"


@pytest.fixture(scope="module")
def model_file(micro_car) -> tuple[Path, bytes, dict[str, np.ndarray]]:
    path = save_model(train(micro_car, TINY), Path(tempfile.mkdtemp()) / "tiny.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    return _Tiny((path, path.read_bytes(), arrays))


def _check(path: Path, vehicle=None) -> None:
    try:
        model = load_model(path, vehicle)
    except UserError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    for name, array in model.estimator.to_arrays().items():
        if np.issubdtype(np.asarray(array).dtype, np.number):
            assert np.all(np.isfinite(array)), name


def _written(data: bytes) -> Path:
    path = Path(tempfile.mkdtemp()) / "model.npz"
    path.write_bytes(data)
    return path


@FAST
@given(data=st.data())
def test_damaged_bytes_are_a_user_error(model_file, micro_car, data):
    _, original, _ = model_file
    raw = bytearray(original)
    how = data.draw(st.sampled_from(["flip", "overwrite", "truncate"]))
    if how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    else:
        for _ in range(data.draw(st.integers(1, 4))):
            at = data.draw(st.integers(0, len(raw) - 1))
            if how == "flip":
                raw[at] ^= 1 << data.draw(st.integers(0, 7))
            else:
                raw[at] = data.draw(st.integers(0, 255))
    _check(_written(bytes(raw)), micro_car)


weird_arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5).map(np.array),
    st.sampled_from([np.array("text"), np.zeros((0,)), np.zeros((2, 2, 2, 2)), np.array(True)]),
    st.integers(-5, 5).map(np.array),
)


@FAST
@given(data=st.data())
def test_forged_arrays_are_refused_or_finite(model_file, micro_car, data):
    _, _, arrays = model_file
    forged = dict(arrays)
    key = data.draw(st.sampled_from(sorted(forged)))
    value = data.draw(st.one_of(weird_arrays, st.just(None)))
    if value is None:  # NaN or Inf inside an array of the right shape
        value = forged[key].astype(float, copy=True) if forged[key].dtype.kind in "fi" else None
        if value is None or value.size == 0:
            return
        value.flat[data.draw(st.integers(0, value.size - 1))] = data.draw(
            st.sampled_from([np.nan, np.inf, -np.inf])
        )
    forged[key] = value
    path = Path(tempfile.mkdtemp()) / "forged.npz"
    np.savez(path, **forged)
    _check(path, micro_car)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner),
    max_leaves=6,
)


@FAST
@given(data=st.data())
def test_garbled_metadata_is_a_user_error(model_file, micro_car, data):
    _, _, arrays = model_file
    meta = json.loads(str(arrays["meta_json"]))
    path_keys = [(k,) for k in meta] + [(k, s) for k, v in meta.items() if isinstance(v, dict)
                                       for s in v]  # fmt: skip
    where = data.draw(st.sampled_from(path_keys))
    target = meta
    for k in where[:-1]:
        target = target[k]
    if data.draw(st.booleans()):
        del target[where[-1]]
    else:
        target[where[-1]] = data.draw(json_values)
    forged = dict(arrays, meta_json=np.array(json.dumps(meta)))
    path = Path(tempfile.mkdtemp()) / "meta.npz"
    np.savez(path, **forged)
    _check(path, micro_car)
