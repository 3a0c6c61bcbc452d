"""Locate the package's shared files (vehicle YAML, pipeline config, launch files).

Looked up, in order: the ament index (a colcon install or the Makefile's venv with
``AMENT_PREFIX_PATH`` set), the source checkout, and ``<sys.prefix>/share/road_id``
(a plain ``pip install`` without ``AMENT_PREFIX_PATH``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "road_id"


def share_dirs() -> list[Path]:
    """Candidate share directories, best first."""
    dirs: list[Path] = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import (
                PackageNotFoundError,
                get_package_share_directory,
            )

            try:
                dirs.append(Path(get_package_share_directory(PACKAGE)))
            except PackageNotFoundError:
                pass
        except ImportError:
            pass
    dirs.append(Path(__file__).resolve().parents[1])
    dirs.append(Path(sys.prefix) / "share" / PACKAGE)
    return dirs


def share_file(relative: str) -> Path:
    """Path of a shared file such as ``config/vehicles/micro_car.yaml``.

    Raises FileNotFoundError naming every place searched.
    """
    tried = []
    for base in share_dirs():
        candidate = base / relative
        if candidate.is_file():
            return candidate
        tried.append(str(candidate))
    raise FileNotFoundError(f"{relative} not found; looked in: {', '.join(tried)}")


def default_vehicle_file() -> Path:
    """Return the path of the paper's micro car, the default vehicle."""
    return share_file("config/vehicles/micro_car.yaml")


def cache_dir() -> Path:
    """Per-user cache for trained default models (``$ROAD_ID_CACHE`` or XDG cache)."""
    root = os.environ.get("ROAD_ID_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), PACKAGE
    )
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path
