"""Property tests of the vehicle YAML loader (``road_id.model.vehicle``): load or ConfigError.

Arbitrary bytes, garbled YAML and the default car with any field replaced by a random value
(numbers of any size or sign, NaN, Inf, text, lists, mappings, nothing) must give a Vehicle whose
every number is finite and physical, or one :class:`ConfigError` (a UserError: exit 2 with one
line), never a TypeError, AttributeError or UnicodeDecodeError traceback.
"""

from __future__ import annotations

import copy
import math
import tempfile
from dataclasses import astuple
from pathlib import Path

import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from road_id.errors import ConfigError
from road_id.model.vehicle import Vehicle, load_vehicle, vehicle_from_dict
from road_id.resources import default_vehicle_file

FAST = settings(max_examples=60, deadline=None)
DEFAULT_TREE = yaml.safe_load(default_vehicle_file().read_text())


def _leaves(tree, prefix=()):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, prefix + (key,))
    else:
        yield prefix


LEAF_PATHS = sorted(_leaves(DEFAULT_TREE), key=str)
values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**30), 10**30),
    st.text(max_size=6),
    st.none(),
    st.booleans(),
    st.lists(st.floats(-10, 10), max_size=4),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _numbers(vehicle: Vehicle) -> list[float]:
    out: list[float] = []

    def walk(value) -> None:
        if isinstance(value, (tuple, list)):
            for v in value:
                walk(v)
        elif hasattr(value, "__dataclass_fields__"):
            walk(astuple(value))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out.append(float(value))

    walk(astuple(vehicle))
    return out


def _check(tree) -> None:
    try:
        vehicle = vehicle_from_dict(tree)
    except ConfigError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert all(math.isfinite(x) for x in _numbers(vehicle))
    assert vehicle.mass_kg > 0 and vehicle.track_m > 0 and vehicle.wheelbase_m > 0


@FAST
@given(st.lists(st.tuples(st.sampled_from(LEAF_PATHS), values), min_size=1, max_size=3))
def test_any_field_replaced_by_any_value_loads_or_is_a_config_error(changes):
    tree = copy.deepcopy(DEFAULT_TREE)
    for path, value in changes:
        node = tree
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    _check(tree)


@FAST
@given(st.sampled_from(LEAF_PATHS), st.integers(1, 3))
def test_a_missing_field_or_section_is_a_config_error(path, depth):
    tree = copy.deepcopy(DEFAULT_TREE)
    cut = path[: min(depth, len(path))]
    node = tree
    for key in cut[:-1]:
        node = node[key]
    del node[cut[-1]]
    _check(tree)


@FAST
@given(st.one_of(st.binary(max_size=300), st.text(max_size=200), values))
def test_any_file_content_loads_or_is_a_config_error(content):
    path = Path(tempfile.mkdtemp()) / "car.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    else:
        path.write_text(yaml.safe_dump(content))
    try:
        vehicle = load_vehicle(path)
    except ConfigError as exc:
        assert str(exc).startswith(("cannot read", "vehicle file", str(path)))
        return
    assert all(math.isfinite(x) for x in _numbers(vehicle))
