"""The ``road_identifier`` node's online calibration (``calibrate:=true``): setup and diagnostics.

A mixin of :class:`road_id.nodes.road_identifier.RoadIdentifier`. The identifier is wrapped in a
:class:`road_id.identification.calibrating_stream.CalibratingIdentifier`: the identification
worker pushes the same validated, resampled chunks into its
:class:`road_id.calibration.online.OnlineCalibrator` (cutting a segment costs one FFT) and the
stream switches to the fitted car with a clean handover (docs/calibration.md section 7).

A refit (Fisher scoring on the window's spectra: about 0.3 s warm-started, a few seconds for the
first) runs in a thread of its own: in the identification worker it would hold up the chunks
behind it for that long, and on the executor (a timer) it would hold up every subscription (the
node spins one EventsExecutor). numpy's linear algebra releases the GIL, so the refit and the
identification share the cores.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

from msg_adapters import StatusSpec
from road_id.calibration.online import OnlineCalibrator
from road_id.errors import UserError
from road_id.identification.calibrating_stream import CalibratingIdentifier, CalibratingStream
from road_id.identification.protocol import Identifier

STATUS_NAME = "road_identifier: calibration"


class IdentifierCalibration:
    """Online calibration of the road identifier node (``calibrate``, ``calibration_*``)."""

    _refits: ThreadPoolExecutor | None = None
    _switches_logged = 0

    def _calibrating(self, identifier: Identifier) -> Identifier:
        """Return ``identifier``, wrapped to calibrate the car while it identifies when asked."""
        if not self.p["calibrate"]:
            return identifier
        book = self.vehicle
        imu = self.p["input"] == "imu"
        # An IMU measures the roll rate whether or not it is identified: fitted on, as offline.
        use_roll = identifier.use_roll or imu
        imu_position = book.imu_position_m if imu else None
        refits = ThreadPoolExecutor(max_workers=1, thread_name_prefix="road_identifier-refit")

        def calibrator(rate_hz: float) -> OnlineCalibrator:
            return OnlineCalibrator(
                book,
                rate_hz,
                use_roll=use_roll,
                window_m=float(self.p["calibration_window_m"]),
                refit_every_m=float(self.p["calibration_refit_m"]),
                reset_standstill_s=float(self.p["calibration_standstill_s"]),
                imu_position_m=imu_position,
                executor=refits,
            )

        try:
            wrapped = CalibratingIdentifier(identifier, book, calibrator)
        except UserError as exc:
            refits.shutdown()
            raise UserError(f"{self.get_name()}: calibrate:=true: {exc}") from None
        self._refits = refits
        self.get_logger().info("calibrating the car online (docs/calibration.md section 7)")
        return wrapped

    def stop_calibration(self) -> None:
        """End the refit thread (a refit under way finishes; none queued is started)."""
        if self._refits is not None:
            self._refits.shutdown(wait=False, cancel_futures=True)

    def calibration_statuses(self) -> list[StatusSpec]:
        """Return the calibration's ``/diagnostics`` status (none when ``calibrate`` is off).

        OK once converged and identifying on that car; WARN while collecting, converging or
        handing over; ERROR when the latest refit failed (the car in use stays).
        """
        stream = self.identifier.stream
        if not isinstance(stream, CalibratingStream):
            return []
        status = stream.status
        if stream.switches > self._switches_logged:
            self._switches_logged = stream.switches
            scales = ", ".join(f"{k} x{v:.3f}" for k, v in stream.scales.items()) or "the book car"
            where = f" from {stream.handovers_m[-1]:.0f} m" if stream.handovers_m else ""
            self.get_logger().info(f"identifying on the car fitted online ({scales}){where}")
        car = "the book car" if not stream.scales else "the fitted car"
        if stream.handovers_m:
            car += f" (since {stream.handovers_m[-1]:.0f} m)"
        if status.state in ("failed", "not converged"):
            level, message = "ERROR", f"calibration {status.state}: {status.message}"
        elif stream.in_handover:
            level, message = "WARN", "converged; handing over to the fitted car"
        elif status.converged:
            level, message = "OK", f"converged; identifying on {car}"
        else:
            level, message = "WARN", f"calibration {status.state}: {status.message}"
        values = {
            **status.diagnostic_values(),
            "car_in_use": car,
            "switches": stream.switches,
            **{f"in_use_{k}_scale": round(v, 4) for k, v in stream.scales.items()},
        }
        if level != "OK":
            message += f"; identifying on {car}"
        return [StatusSpec(STATUS_NAME, "road_id", level, message, values)]
