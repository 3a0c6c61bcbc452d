"""What the resampler did about missing samples (:mod:`road_id.resampling`), and its warnings."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class GapReport:
    """What the resampler did about missing samples. Times are stamps (s)."""

    bridged_gaps: int = 0
    bridged_samples: int = 0  # missing samples bridged inside short gaps
    long_gaps: list[tuple[float, float]] = field(
        default_factory=list
    )  # (last stamp before, first after)
    dropped_stamps: int = 0  # samples without a finite stamp (left out)
    invalid_samples: int = 0  # stamped samples with a non-finite or invalid value (masked)
    # Stamped samples whose held channel (the speed) was non-finite: bridged, not taken as 0.
    held_nonfinite: int = 0
    held_longest_s: float = 0.0  # the longest such run (s)

    def merge(self, other: "GapReport") -> None:
        """Add another report's counts and gaps to this one."""
        self.bridged_gaps += other.bridged_gaps
        self.bridged_samples += other.bridged_samples
        self.long_gaps += other.long_gaps
        self.dropped_stamps += other.dropped_stamps
        self.invalid_samples += other.invalid_samples
        self.held_nonfinite += other.held_nonfinite
        self.held_longest_s = max(self.held_longest_s, other.held_longest_s)

    def warnings(self, what: str = "input") -> list[str]:
        """Human-readable lines for the CLI and diagnostics (empty when nothing happened)."""
        out = []
        if self.dropped_stamps:
            out.append(
                f"{self.dropped_stamps} {what} sample(s) without a finite time stamp were left out"
            )
        if self.bridged_gaps:
            out.append(
                f"{self.bridged_samples} missing {what} sample(s) in {self.bridged_gaps} "
                f"short gap(s) "
                f"were bridged"
            )
        for a, b in self.long_gaps:
            out.append(f"{what} gap of {b - a:.3f} s from t = {a:.3f} s: no estimate across it")
        if self.held_nonfinite:
            run = f" (longest run {self.held_longest_s:.3f} s)" if self.held_longest_s else ""
            out.append(
                f"{self.held_nonfinite} {what} sample(s) had a NaN/Inf speed{run}: masked, and "
                "the distance across them bridged at the speed interpolated in time (later "
                "distances are off by whatever the speed really did meanwhile)"
            )
        return out
