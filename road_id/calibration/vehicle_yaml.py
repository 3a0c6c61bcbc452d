"""The fitted vehicle as YAML: the book file's tree with the estimated fields replaced.

Every field the calibration did not estimate keeps the book file's value. A ``calibration:``
section maps each estimated field by its YAML path (``body.mass_kg``,
``corners.front_left.damper_ns_per_m``, ...) to ``{value, interval_95: [low, high]}`` and lists the
parameter combinations the drive could not separate; :func:`road_id.model.vehicle.load_vehicle`
ignores that section, so the file is an ordinary vehicle file.
"""

from __future__ import annotations

import copy
import textwrap
from datetime import datetime, timezone
from pathlib import Path

import yaml

from road_id.calibration.fit import Calibration
from road_id.calibration.parameters import field_value
from road_id.errors import UserError
from road_id.model.iso8608 import classify_gd_n0
from road_id.resources import default_vehicle_file


def read_tree(path: str | Path | None) -> dict:
    """Return the book vehicle file's YAML tree (the packaged micro car when ``path`` is None)."""
    file = Path(path) if path is not None else default_vehicle_file()
    try:
        tree = yaml.safe_load(file.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise UserError(f"cannot read vehicle file {file}: {exc}") from None
    if not isinstance(tree, dict):
        raise UserError(f"{file} is not a vehicle file")
    return tree


def _set(tree: dict, yaml_path: str, value: float) -> None:
    node = tree
    *parents, leaf = yaml_path.split(".")
    for key in parents:
        node = node[key]
    node[leaf] = value


def _sig(value: float) -> float:
    return float(f"{value:.6g}")


class _Pair(list):
    """A [low, high] interval, written in flow style."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(
    _Pair,
    lambda dumper, data: dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True),
)


def calibration_section(cal: Calibration, drive: str = "") -> dict:
    """Return the ``calibration:`` section of the fitted file."""
    fields: dict[str, dict] = {}
    for e in cal.estimates:
        for path in e.parameter.yaml_paths:
            book = field_value(cal.book, path)
            fields[path] = {
                "value": _sig(book * e.scale),
                "interval_95": _Pair([_sig(book * e.low), _sig(book * e.high)]),
                "book": _sig(book),
            }
    return {
        "method": "Whittle maximum likelihood of the body-response spectra (docs/calibration.md)",
        "drive": str(drive),
        "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "distance_m": round(cal.distance_m, 1),
        "channels": _Pair(cal.channels),
        "fields": fields,
        "scales": {
            e.parameter.name: {
                "value": round(e.scale, 4),
                "interval_95": _Pair([round(e.low, 4), round(e.high, 4)]),
            }
            for e in cal.estimates
        },
        "road": {
            "gd_n0_m3": _sig(cal.gd_n0_m3),
            "interval_95": _Pair(_sig(v) for v in cal.gd_interval_95),
            "iso_class": classify_gd_n0(cal.gd_n0_m3),
        },
        "not_separable": [
            {
                "weights": {k: round(v, 3) for k, v in c.weights.items()},
                "half_width_95_log": round(c.half_width_95, 3),
            }
            for c in cal.unidentified
        ],
    }


def fitted_tree(book_tree: dict, cal: Calibration, drive: str = "") -> dict:
    """Return the book tree with the fitted values and the calibration section."""
    tree = copy.deepcopy(book_tree)
    tree.pop("calibration", None)
    section = calibration_section(cal, drive)
    for path, entry in section["fields"].items():
        _set(tree, path, entry["value"])
    tree["calibration"] = section
    return tree


def write_fitted_yaml(
    path: str | Path, book_tree: dict, cal: Calibration, drive: str = ""
) -> None:
    """Write the fitted vehicle file (atomically: a failed write leaves no partial file)."""
    tree = fitted_tree(book_tree, cal, drive)
    fitted = "; ".join(e.parameter.label for e in cal.estimates)
    text = (
        f"{tree.get('name', 'vehicle')} calibrated by 'road-id calibrate' on "
        f"{drive or 'a drive'}. Fitted by Whittle maximum likelihood of the measured body "
        f"spectra (docs/calibration.md): {fitted}. Every other field is the book file's; "
        "the 'calibration' section gives each fitted field's 95 % interval."
    )
    header = "".join(f"# {line}\n" for line in textwrap.wrap(text, 95))
    out = Path(path)
    tmp = out.with_name(out.name + ".tmp")
    try:
        tmp.write_text(header + yaml.dump(tree, Dumper=_Dumper, sort_keys=False, width=99))
        tmp.replace(out)
    except OSError as exc:
        raise UserError(f"cannot write {out}: {exc.strerror or exc}") from None


def calibration_meta(path: str | Path) -> dict[str, str]:
    """Report lines for a vehicle file's ``calibration:`` section (empty when it has none)."""
    section = read_tree(path).get("calibration")
    if not isinstance(section, dict):
        return {}
    out = {
        "vehicle calibrated on": f"{section.get('drive', '?')} "
        f"({section.get('distance_m', '?')} m)"
    }
    for name, entry in (section.get("scales") or {}).items():
        low, high = entry["interval_95"]
        out[f"fitted {name}"] = f"x{entry['value']:.3f} (95 %: {low:.3f}-{high:.3f})"
    for combo in section.get("not_separable") or []:
        out.setdefault("not separable", "")
        out["not separable"] += (
            " ".join(f"{w:+.2f} {k}" for k, w in combo["weights"].items() if abs(w) >= 0.1) + "; "
        )
    return out
