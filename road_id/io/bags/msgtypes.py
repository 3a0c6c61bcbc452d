"""Message type names: their Python classes, and the definitions and hashes a bag stores.

A type name is rosbag2's full form ``package/msg/Name`` (``sensor_msgs/msg/Imu``);
the short form ``package/Name`` is accepted and normalised.

Definitions (the concatenated ``ros2msg`` text MCAP schemas hold) and RIHS01 type
hashes come from rosbags' typestore for ROS 2 Jazzy. A type it does not know is read
from ``share/<package>/msg/<Name>.msg`` under ``AMENT_PREFIX_PATH`` (and this
interpreter's prefix), dependencies included, and registered in a private copy of
the store. Nothing here imports rclpy.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
import threading
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import TypesysError
from rosbags.typesys.msg import get_types_from_msg
from rosbags.typesys.store import Typestore

from road_id.errors import UserError

_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")
_store: Typestore | None = None
_lock = threading.Lock()


def normalize_msgtype(msgtype: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``; UserError for anything else."""
    match = _NAME.match(msgtype.strip()) if isinstance(msgtype, str) else None
    if not match:
        raise UserError(
            f"invalid message type name {msgtype!r}: expected 'package/msg/Name', "
            "e.g. 'sensor_msgs/msg/Imu'"
        )
    return f"{match.group(1)}/msg/{match.group(3)}"


def resolve_msg_class(msgtype: str) -> type[Any]:
    """Find the generated Python class of a ROS message type with importlib.

    ``resolve_msg_class("sensor_msgs/msg/Imu")`` is ``sensor_msgs.msg.Imu``. Raises
    UserError when the package or the message does not exist in this environment.
    """
    name = normalize_msgtype(msgtype)
    package, _, cls_name = name.split("/")
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError as exc:
        raise UserError(
            f"unknown message type {msgtype!r}: cannot import {package}.msg ({exc}); "
            "is the interface package installed?"
        ) from None
    cls = getattr(module, cls_name, None)
    if not isinstance(cls, type):
        raise UserError(
            f"unknown message type {msgtype!r}: {package}.msg has no message {cls_name!r}"
        )
    return cls


def typestore() -> Typestore:
    """Return the process-wide Jazzy typestore, extended with types registered here."""
    global _store
    with _lock:
        if _store is None:
            _store = get_typestore(Stores.ROS2_JAZZY)
        return _store


def message_definition(msgtype: str) -> tuple[str, str]:
    """``(definition, rihs01)`` of a message type as rosbag2 stores them in an MCAP bag.

    ``definition`` is the ``ros2msg`` schema text (the type, then every nested type after
    a ``====`` line and ``MSG: pkg/msg/Name``); ``rihs01`` is ``RIHS01_<sha256 hex>``.
    Raises UserError when the type is neither in the Jazzy typestore nor on disk.
    """
    name = normalize_msgtype(msgtype)
    store = typestore()
    with _lock:
        if name not in store.fielddefs:
            _register_from_share(store, name, set())
        msgdef, _ = store.generate_msgdef(name, ros_version=2)
        return msgdef, store.hash_rihs01(name)


def register_definition(msgtype: str, msgdef: str) -> str:
    """Register a type from the schema text found in a bag; return its RIHS01 hash.

    Used by recovery when a bag holds a type this environment does not have.
    """
    name = normalize_msgtype(msgtype)
    store = typestore()
    with _lock:
        if name not in store.fielddefs:
            try:
                store.register(get_types_from_msg(msgdef, name))
            except (TypesysError, ValueError) as exc:
                raise UserError(f"cannot parse the stored definition of {name}: {exc}") from None
        return store.hash_rihs01(name)


def _share_roots() -> list[Path]:
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    roots = [Path(p) / "share" for p in prefixes if p]
    roots.append(Path(sys.prefix) / "share")
    return roots


def _register_from_share(store: Typestore, name: str, seen: set[str]) -> None:
    package, _, cls_name = name.split("/")
    for root in _share_roots():
        path = root / package / "msg" / f"{cls_name}.msg"
        if path.is_file():
            break
    else:
        raise UserError(
            f"unknown message type {name!r}: not in the ROS 2 Jazzy typestore and no "
            f"{package}/msg/{cls_name}.msg under AMENT_PREFIX_PATH"
        )
    seen.add(name)
    try:
        types = get_types_from_msg(path.read_text(encoding="utf-8"), name)
    except (TypesysError, ValueError) as exc:
        raise UserError(f"cannot parse {path}: {exc}") from None
    # Register dependencies first so the store can resolve every field.
    for dep in _nested_types(types[name][1]):
        if dep not in store.fielddefs and dep not in seen:
            _register_from_share(store, dep, seen)
    store.register(types)


def _nested_types(fields: Any) -> list[str]:
    """Names of message types used by a parsed field list (nested at any array depth)."""
    found: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, tuple):
            if len(node) == 2 and isinstance(node[1], str) and "/" in node[1]:
                found.append(node[1])
            for item in node:
                walk(item)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(fields)
    return [normalize_msgtype(n) for n in found if _NAME.match(n)]
