"""Health reports: ``diagnostic_msgs/DiagnosticArray`` <-> plain Python.

Each :class:`StatusSpec` becomes one ``DiagnosticStatus``; its values become
``KeyValue`` strings formatted so they parse back exactly:

* ``bool``  -> ``"True"`` / ``"False"`` (as ROS's diagnostic_updater writes them);
* ``int``   -> decimal (``"42"``);
* ``float`` -> the shortest round-trip repr (``"0.1"``, ``"1e-05"``); NaN/Inf refused
  (ValueError): publish a string such as ``"n/a"`` instead;
* ``str``   -> as is.

numpy scalars count as their Python equivalents. Units belong in the key name
(``latency_p99_ms``, ``input_rate_hz``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Union

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from msg_adapters._checks import text
from msg_adapters.time import make_header

Value = Union[bool, int, float, str]

LEVELS: dict[str, bytes] = {
    "OK": DiagnosticStatus.OK,
    "WARN": DiagnosticStatus.WARN,
    "ERROR": DiagnosticStatus.ERROR,
    "STALE": DiagnosticStatus.STALE,
}
_LEVEL_NAMES = {code: name for name, code in LEVELS.items()}

__all__ = [
    "Value",
    "LEVELS",
    "StatusSpec",
    "format_value",
    "level_byte",
    "level_name",
    "status_msg",
    "diagnostic_array",
    "diagnostic_values",
    "diagnostic_statuses",
]


def format_value(value: Value, key: str = "value") -> str:
    """Return the KeyValue string for ``value`` (rules in the module docstring).

    ValueError naming ``key`` for a value that has no string form there.
    """
    if isinstance(value, (bool, np.bool_)):
        return "True" if value else "False"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        number = float(value)
        if not math.isfinite(number):
            raise ValueError(
                f"diagnostic value {key!r}: non-finite {number}; publish a string such as 'n/a'"
            )
        return repr(number)
    if isinstance(value, str):
        return text(value, f"diagnostic value {key!r}")
    raise ValueError(
        f"diagnostic value {key!r}: unsupported type {type(value).__name__} "
        "(use bool, int, float or str)"
    )


def level_byte(level: str) -> bytes:
    """Return the ``DiagnosticStatus`` level byte for ``'OK' | 'WARN' | 'ERROR' | 'STALE'``.

    ValueError for any other level.
    """
    try:
        return LEVELS[level]
    except (KeyError, TypeError):
        raise ValueError(f"diagnostic level {level!r}: expected one of {list(LEVELS)}") from None


def level_name(level: bytes | int) -> str:
    """Return ``'OK' | 'WARN' | 'ERROR' | 'STALE'`` for a level byte (or its int value).

    ValueError for any other byte.
    """
    code = bytes([level]) if isinstance(level, int) else level
    try:
        return _LEVEL_NAMES[code]
    except KeyError:
        raise ValueError(
            f"diagnostic level {level!r}: not one of the DiagnosticStatus constants"
        ) from None


@dataclass(frozen=True)
class StatusSpec:
    """One component's status.

    Attributes:
        name: the component, e.g. ``"road_identifier: input"`` (unique within one array).
        hardware_id: the device or node it concerns, e.g. ``"road_id"``.
        level: ``'OK' | 'WARN' | 'ERROR' | 'STALE'``.
        message: a short human-readable summary.
        values: key -> bool | int | float | str (units in the key names).
    """

    name: str
    hardware_id: str = ""
    level: str = "OK"
    message: str = ""
    values: Mapping[str, Value] = field(default_factory=dict)

    def __post_init__(self) -> None:
        text(self.name, "status name")
        text(self.hardware_id, "hardware_id")
        text(self.message, "message")
        level_byte(self.level)
        object.__setattr__(self, "values", dict(self.values))
        for key in self.values:
            text(key, f"status {self.name!r}: value key")


def status_msg(spec: StatusSpec) -> DiagnosticStatus:
    """Build the ``diagnostic_msgs/DiagnosticStatus`` for ``spec`` (see :func:`format_value`)."""
    values = [
        KeyValue(key=key, value=format_value(value, f"{spec.name}/{key}"))
        for key, value in spec.values.items()
    ]
    return DiagnosticStatus(
        level=level_byte(spec.level),
        name=spec.name,
        message=spec.message,
        hardware_id=spec.hardware_id,
        values=values,
    )


def diagnostic_array(stamp_ns: int, statuses: Iterable[StatusSpec]) -> DiagnosticArray:
    """Build a ``diagnostic_msgs/DiagnosticArray`` holding ``statuses`` in order.

    Stamped ``stamp_ns`` (int ns), empty frame_id.

    Raises ValueError when two statuses share a name, or for a bad level or value.
    """
    specs = list(statuses)
    names = [s.name for s in specs]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"diagnostic status names must be unique; repeated: {duplicates}")
    return DiagnosticArray(header=make_header(stamp_ns, ""), status=[status_msg(s) for s in specs])


def diagnostic_statuses(msg: DiagnosticArray) -> list[StatusSpec]:
    """Return the statuses of ``msg`` as :class:`StatusSpec` (values stay strings), in order.

    Raises ValueError for an unknown level byte or a key repeated within one status.
    """
    specs = []
    for status in msg.status:
        values: dict[str, str] = {}
        for kv in status.values:
            if kv.key in values:
                raise ValueError(f"diagnostic status {status.name!r}: key {kv.key!r} repeated")
            values[kv.key] = kv.value
        specs.append(
            StatusSpec(
                name=status.name,
                hardware_id=status.hardware_id,
                level=level_name(status.level),
                message=status.message,
                values=values,
            )
        )
    return specs


def diagnostic_values(msg: DiagnosticArray) -> dict[str, dict[str, str]]:
    """Return ``{status name: {key: value string}}`` for ``msg``.

    ValueError when a status name or a key repeats.
    """
    result: dict[str, dict[str, str]] = {}
    for spec in diagnostic_statuses(msg):
        if spec.name in result:
            raise ValueError(f"diagnostic status name {spec.name!r} repeated")
        result[spec.name] = dict(spec.values)  # type: ignore[arg-type]
    return result
