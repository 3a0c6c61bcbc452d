"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), without rclpy.

A bag keeps, per topic, the QoS profiles its publishers offered, as rosbags
:class:`~rosbags.interfaces.Qos` tuples. In ``metadata.yaml`` (version 9) they are a
YAML list with lower-case enum names; in an MCAP channel's metadata they are the same
list dumped to a YAML string. The enum values are rmw's, so a node converts an rclpy
``QoSProfile`` with :func:`qos_from_rmw` and back with :func:`rmw_kwargs`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from road_id.errors import UserError

NS_PER_S = 1_000_000_000
#: rmw's "infinite" duration (INT64_MAX ns), stored as sec 9223372036, nsec 854775807.
DURATION_INFINITE_NS = 2**63 - 1


def _time(ns: int) -> QosTime:
    return QosTime(int(ns) // NS_PER_S, int(ns) % NS_PER_S)


def _ns(t: QosTime) -> int:
    return t.sec * NS_PER_S + t.nsec


def qos_from_rmw(
    *,
    history: int,
    depth: int,
    reliability: int,
    durability: int,
    deadline_ns: int = DURATION_INFINITE_NS,
    lifespan_ns: int = DURATION_INFINITE_NS,
    liveliness: int = 1,
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS,
    avoid_ros_namespace_conventions: bool = False,
) -> Qos:
    """Build a rosbags Qos from rmw enum values (as ``int(rclpy QoS policy)``), durations in ns."""
    return Qos(
        QosHistory(int(history)),
        int(depth),
        QosReliability(int(reliability)),
        QosDurability(int(durability)),
        _time(deadline_ns),
        _time(lifespan_ns),
        QosLiveliness(int(liveliness)),
        _time(liveliness_lease_duration_ns),
        bool(avoid_ros_namespace_conventions),
    )


def rmw_kwargs(qos: Qos) -> dict[str, Any]:
    """Return the fields of ``qos`` as rmw ints and ns durations.

    Keyed like :func:`qos_from_rmw`.
    """
    return {
        "history": qos.history.value,
        "depth": qos.depth,
        "reliability": qos.reliability.value,
        "durability": qos.durability.value,
        "deadline_ns": _ns(qos.deadline),
        "lifespan_ns": _ns(qos.lifespan),
        "liveliness": qos.liveliness.value,
        "liveliness_lease_duration_ns": _ns(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": qos.avoid_ros_namespace_conventions,
    }


def parse_offered_qos(
    profiles: str | Sequence[Qos] | Sequence[Mapping[str, Any]] | None,
) -> list[Qos]:
    """Parse QoS profiles.

    From a rosbag2 YAML string (v8 or v9 style), the list metadata.yaml v9 holds, a list of Qos,
    or None/''.
    """
    if not profiles:
        return []
    items = profiles if isinstance(profiles, str) else list(profiles)
    if isinstance(items, list) and all(isinstance(q, Qos) for q in items):
        return items
    try:
        return parse_qos(items)  # type: ignore[arg-type]
    except (ReaderError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise UserError(f"invalid offered_qos_profiles: {exc!r}") from None


def dump_offered_qos(profiles: Sequence[Qos]) -> str:
    """Return the YAML string rosbag2 (version 9) puts in an MCAP channel's metadata."""
    if not profiles:
        return ""
    # rosbag2 keeps the field order (history, depth, reliability, ...): no sorting
    return yaml.safe_dump(
        metadata_qos(profiles), sort_keys=False, default_flow_style=False
    ).strip()


def metadata_qos(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    """Return the list ``metadata.yaml`` version 9 holds under ``offered_qos_profiles``."""
    return [dict(d) for d in dump_qos_v9(list(profiles))]
