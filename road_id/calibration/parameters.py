"""The car parameters calibration can estimate, as log-scale factors on the book vehicle.

Each estimated quantity is a multiplicative scale ``exp(theta)`` on one or more fields of the
book car's YAML; ``theta = 0`` is the book car. Groups (the ``--params`` names):

* ``mass``: sprung mass, with roll and pitch inertia in proportion (a payload at the centroid's
  radius of gyration; the centroid position a, b stays as in the book);
* ``damping``: damper rate per axle (``damping_front``, ``damping_rear``);
* ``springs``: spring rate per axle (``springs_front``, ``springs_rear``);
* ``tyre``: tyre vertical stiffness of all four tyres (one pressure).

Unsprung masses, tyre damping and the geometry are never estimated: they are what the book
says (the wheel-hop dynamics then fix the absolute scale of dampers and tyres).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from road_id.errors import UserError
from road_id.model.vehicle import CORNERS, Corner, Vehicle

FRONT, REAR = ("front_left", "front_right"), ("rear_left", "rear_right")


@dataclass(frozen=True)
class Parameter:
    """One scale factor: its name, its ``--params`` group and the YAML fields it scales."""

    name: str
    group: str
    yaml_paths: tuple[str, ...]
    label: str


PARAMETERS: tuple[Parameter, ...] = (
    Parameter(
        "mass",
        "mass",
        ("body.mass_kg", "body.roll_inertia_kgm2", "body.pitch_inertia_kgm2"),
        "sprung mass (inertias in proportion)",
    ),
    Parameter(
        "damping_front",
        "damping",
        tuple(f"corners.{c}.damper_ns_per_m" for c in FRONT),
        "front dampers",
    ),
    Parameter(
        "damping_rear",
        "damping",
        tuple(f"corners.{c}.damper_ns_per_m" for c in REAR),
        "rear dampers",
    ),
    Parameter(
        "springs_front",
        "springs",
        tuple(f"corners.{c}.spring_stiffness_n_per_m" for c in FRONT),
        "front springs",
    ),
    Parameter(
        "springs_rear",
        "springs",
        tuple(f"corners.{c}.spring_stiffness_n_per_m" for c in REAR),
        "rear springs",
    ),
    Parameter(
        "tyre",
        "tyre",
        tuple(f"corners.{c}.tyre_stiffness_n_per_m" for c in CORNERS),
        "tyre stiffness",
    ),
)
GROUPS = ("mass", "damping", "springs", "tyre")
DEFAULT_GROUPS = ("mass", "damping", "tyre")  # springs do not wear: fitting them costs precision


def parameters_for(groups: tuple[str, ...] | list[str]) -> tuple[Parameter, ...]:
    """Return the parameters of the named groups in the canonical order.

    A UserError for unknown names.
    """
    wanted = [g.strip() for g in groups if g.strip()]
    unknown = [g for g in wanted if g not in GROUPS]
    if unknown:
        raise UserError(
            f"unknown calibration parameter(s) {', '.join(unknown)}; "
            f"choose from {', '.join(GROUPS)}"
        )
    if not wanted:
        raise UserError(f"no calibration parameter given; choose from {', '.join(GROUPS)}")
    return tuple(p for p in PARAMETERS if p.group in wanted)


def _corner(c: Corner, *, damper: float = 1.0, spring: float = 1.0, tyre: float = 1.0) -> Corner:
    return replace(
        c,
        damper_ns_per_m=c.damper_ns_per_m * damper,
        spring_stiffness_n_per_m=c.spring_stiffness_n_per_m * spring,
        tyre_stiffness_n_per_m=c.tyre_stiffness_n_per_m * tyre,
    )


def scaled_vehicle(book: Vehicle, scales: dict[str, float]) -> Vehicle:
    """Return the book car with the named scale factors applied (missing names are 1)."""
    s = {p.name: 1.0 for p in PARAMETERS}
    unknown = set(scales) - set(s)
    if unknown:
        raise ValueError(f"unknown scale(s) {sorted(unknown)}")
    s.update(scales)
    corners = tuple(
        _corner(
            c,
            damper=s["damping_front" if name in FRONT else "damping_rear"],
            spring=s["springs_front" if name in FRONT else "springs_rear"],
            tyre=s["tyre"],
        )
        for name, c in zip(CORNERS, book.corners)
    )
    return replace(
        book,
        mass_kg=book.mass_kg * s["mass"],
        roll_inertia_kgm2=book.roll_inertia_kgm2 * s["mass"],
        pitch_inertia_kgm2=book.pitch_inertia_kgm2 * s["mass"],
        corners=corners,
    )  # type: ignore[arg-type]


def field_value(vehicle: Vehicle, yaml_path: str) -> float:
    """Return a vehicle field by its YAML path, e.g. ``corners.front_left.damper_ns_per_m``."""
    parts = yaml_path.split(".")
    if parts[0] == "body":
        return float(
            {
                "mass_kg": vehicle.mass_kg,
                "roll_inertia_kgm2": vehicle.roll_inertia_kgm2,
                "pitch_inertia_kgm2": vehicle.pitch_inertia_kgm2,
            }[parts[1]]
        )
    if parts[0] == "corners":
        return float(getattr(vehicle.corners[CORNERS.index(parts[1])], parts[2]))
    raise KeyError(yaml_path)


def log_scales(theta: np.ndarray, params: tuple[Parameter, ...]) -> dict[str, float]:
    """``{name: exp(theta_i)}`` for the estimated parameters."""
    return {p.name: float(np.exp(t)) for p, t in zip(params, theta)}
