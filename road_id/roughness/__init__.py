"""Roughness indices of a longitudinal road profile: IRI, HRI and the ISO 8608 class per segment.

Profiles are elevations z (m, up) sampled along the travelled distance x (m, forward).

- ``iri``: the ASTM E1926 golden quarter car, IRI of a track and HRI of a track average;
- ``iso_class``: the ISO 8608 level Gd(n0) and class, fitted to the profile's slope PSD;
- ``segments``: per-segment rows (:func:`segment_roughness`) of a whole profile;
- ``streaming``: the same rows live (:class:`StreamingRoughness`), one segment at a time;
- ``profile``: the input checks and uniform grid they share.

Bad input: a non-increasing distance, a profile shorter than the 11 m start-up or sampled
more coarsely than 1 m raises :class:`~road_id.errors.UserError` (coarser than 0.3 m: a
:class:`RoughnessWarning`, IRI comes out low); irregular spacing is resampled to uniform
spacing (linear interpolation) with a warning; missing elevations (NaN or inf) and holes in
the distance axis are excluded from the segments they fall in (their valid fraction says
how much), with a warning that names the stretches. Nothing is interpolated across a hole.

Note: ``road_id.roughness.iri`` is the function (re-exported here); import names from the
module with ``from road_id.roughness.iri import ...``.
"""

from road_id.roughness.iri import (
    GOLDEN_C,
    GOLDEN_K1,
    GOLDEN_K2,
    GOLDEN_MU,
    IRI_SPEED_M_PER_S,
    MAX_SPACING_M,
    MAX_WARN_SPACING_M,
    SMOOTHING_BASE_M,
    STARTUP_LENGTH_M,
    IriSteps,
    check_iri_spacing,
    iri,
    iri_cumulative,
    iri_steps,
    quarter_car_matrices,
    quarter_car_transition,
)
from road_id.roughness.iso_class import (
    DEFAULT_BAND_WAVELENGTH_M,
    MIN_CYCLES_PER_RECORD,
    MIN_PSD_BINS,
    NYQUIST_MARGIN,
    fit_gd_n0,
)
from road_id.roughness.profile import RoughnessWarning
from road_id.roughness.segments import (
    MIN_VALID_FRACTION,
    TRACK_NAMES,
    SegmentRoughness,
    segment_roughness,
    whole_profile_iri,
)
from road_id.roughness.streaming import StreamingRoughness

__all__ = [
    "DEFAULT_BAND_WAVELENGTH_M",
    "GOLDEN_C",
    "GOLDEN_K1",
    "GOLDEN_K2",
    "GOLDEN_MU",
    "IRI_SPEED_M_PER_S",
    "IriSteps",
    "MAX_SPACING_M",
    "MAX_WARN_SPACING_M",
    "MIN_CYCLES_PER_RECORD",
    "MIN_PSD_BINS",
    "MIN_VALID_FRACTION",
    "NYQUIST_MARGIN",
    "RoughnessWarning",
    "SMOOTHING_BASE_M",
    "STARTUP_LENGTH_M",
    "SegmentRoughness",
    "StreamingRoughness",
    "TRACK_NAMES",
    "check_iri_spacing",
    "fit_gd_n0",
    "iri",
    "iri_cumulative",
    "iri_steps",
    "quarter_car_matrices",
    "quarter_car_transition",
    "segment_roughness",
    "whole_profile_iri",
]
