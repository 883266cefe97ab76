"""The setpoints to one vehicle: SET_POSITION_TARGET_LOCAL_NED in its local NED frame, one path for all.

The formation tick (:meth:`gcs.flight.fleet.Fleet.send_setpoints`) and the stream that holds or
climbs a vehicle between ticks (:meth:`SetpointStream.stream`) both send through
:meth:`SetpointStream.send_local_ned`, which counts the setpoints and watches the gaps between
them in the vehicle's own time: a gap that nears, then passes, the autopilot's setpoint timeout
(PX4 COM_OF_LOSS_T, ArduCopter GUID_TIMEOUT) means the ground station is not keeping up. Each
such gap is logged for a person and recorded as a :class:`gcs.flight.events.SetpointGapWarning`.

A formation's setpoints take one of two forms (:attr:`SetpointStream.form`, ``gcs run --setpoints``):
position, velocity and acceleration, or the paper's position only.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence

import numpy as np

from gcs.defaults import DEFAULT_RATE_HZ, DEFAULT_SETPOINT_FORM, SetpointForm
from gcs.flight.events import SetpointGapWarning
from gcs.flight.telemetry import VehicleTelemetry
from protocol.dialect import mavlink
from protocol.frames import enu_to_ned, position_target_type_mask
from protocol.link import Message

logger = logging.getLogger(__name__)

# Position, velocity and acceleration used; yaw and yaw rate ignored (the vehicle holds its heading).
SETPOINT_TYPE_MASK = position_target_type_mask(position=True, velocity=True, acceleration=True, yaw=False,
                                               yaw_rate=False)
# The paper's form: position only. sitl_sim, PX4 and ArduCopter then track the position with no
# velocity or acceleration feed-forward (zero desired velocity), the set-point regulator (37)-(38).
POSITION_ONLY_TYPE_MASK = position_target_type_mask(position=True, velocity=False, acceleration=False, yaw=False,
                                                    yaw_rate=False)
SETPOINT_TYPE_MASKS: dict[SetpointForm, int] = {"full": SETPOINT_TYPE_MASK, "position": POSITION_ONLY_TYPE_MASK}
# Setpoints are local NED, relative to the vehicle's EKF origin (GPS_GLOBAL_ORIGIN), in both families.
SETPOINT_FRAME = mavlink.MAV_FRAME_LOCAL_NED
# Warn when two setpoints are further apart in vehicle time than this share of the autopilot's
# setpoint timeout: the vehicle is about to fail over (the ground station is falling behind).
SETPOINT_GAP_WARNING_FRACTION = 0.5

SetpointSource = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


def setpoint_form(type_mask: int) -> SetpointForm | None:
    """The form whose type_mask this is (None: neither, e.g. a mask another ground station sent)."""
    return next((form for form, mask in SETPOINT_TYPE_MASKS.items() if mask == type_mask), None)


def setpoint_local_ned(pos_m: np.ndarray, vel_mps: np.ndarray, acc_mps2: np.ndarray,
                       origin_enu_m: np.ndarray) -> np.ndarray:
    """Fleet-frame setpoints (position m, velocity m/s, acceleration m/s², ENU) as rows in local NED
    frames with origins ``origin_enu_m``: (3,) each gives one vehicle's (3, 3), (N, 3) each the
    fleet's (N, 3, 3) in one conversion."""
    return enu_to_ned(np.stack((np.asarray(pos_m, dtype=float) - origin_enu_m, vel_mps, acc_mps2), axis=-2))


class SetpointStream:
    """Every setpoint one vehicle is sent: built, dated by its clock, counted, its gaps watched.

    Args:
        vehicle: whom the setpoints are for (its ids address them, its clock dates them).
        send: sends one message on the vehicle's link.

    Attributes:
        sent: setpoints sent so far.
        timeout_s: the autopilot's setpoint-loss timeout (set by its adapter); None: no warnings.
        longest_gap_s: the longest vehicle time between two setpoints so far.
        gap_warnings: the :class:`SetpointGapWarning` recorded, oldest first (a :class:`~gcs.flight.fleet.Fleet`
            shares one list among its vehicles, so that it holds the fleet's in the order they came).
        source: what :meth:`stream` streams (None: nothing).
        form: what :meth:`send_local_ned` sends, see :attr:`form`; a streamed source always sends
            position, velocity and acceleration (a climb ramp needs its velocity).
    """

    def __init__(self, vehicle: VehicleTelemetry, send: Callable[[Message], None]) -> None:
        self.vehicle = vehicle
        self._clock = vehicle.clock
        self._send = send
        self.sent = 0
        self.timeout_s: float | None = None
        self.longest_gap_s = 0.0
        self.gap_warnings: list[SetpointGapWarning] = []
        self._last_s: float | None = None
        self.source: SetpointSource | None = None
        self._source_period_s = math.inf
        self._next_source_s = -math.inf
        self._form: SetpointForm = DEFAULT_SETPOINT_FORM
        self._type_mask = SETPOINT_TYPE_MASK

    @property
    def form(self) -> SetpointForm:
        """The shape of the setpoints :meth:`send_local_ned` sends: "full" (position, velocity and
        acceleration) or "position" (position only: velocity and acceleration ignored by the type_mask
        and sent as zeros, so that a receiver that read them anyway would still not feed them forward)."""
        return self._form

    @form.setter
    def form(self, form: SetpointForm) -> None:
        if form not in SETPOINT_TYPE_MASKS:
            raise ValueError(f"setpoint form must be one of {', '.join(SETPOINT_TYPE_MASKS)}, got {form!r}")
        self._form, self._type_mask = form, SETPOINT_TYPE_MASKS[form]

    @property
    def type_mask(self) -> int:
        """The type_mask of the :attr:`form`: what :meth:`send_local_ned` sends by default."""
        return self._type_mask

    def send_local_ned(self, setpoint_ned: np.ndarray | Sequence[Sequence[float]], *,
                       type_mask: int | None = None) -> None:
        """SET_POSITION_TARGET_LOCAL_NED of rows (position m, velocity m/s, acceleration m/s²) in local NED,
        a (3, 3) array or three rows of Python floats, dated with the vehicle's time, in the :attr:`form`'s
        type_mask (or ``type_mask``); counted in :attr:`sent`, its gap from the last one noted (and
        warned of, see the module docstring)."""
        rows = setpoint_ned.tolist() if isinstance(setpoint_ned, np.ndarray) else setpoint_ned
        (n, e, d), (vn, ve, vd), (an, ae, ad) = rows
        mask = self._type_mask if type_mask is None else type_mask
        if mask == POSITION_ONLY_TYPE_MASK:
            vn = ve = vd = an = ae = ad = 0.0
        time_boot_ms = int(round((self._clock.time_s or 0.0) * 1000)) & 0xFFFFFFFF
        vehicle = self.vehicle
        self._send(mavlink.MAVLink_set_position_target_local_ned_message(
            time_boot_ms, vehicle.system_id, vehicle.component_id, SETPOINT_FRAME, mask,
            n, e, d, vn, ve, vd, an, ae, ad, 0.0, 0.0))
        self.note_sent()

    def note_sent(self) -> None:
        """Count a setpoint that just went out (sent here, or packed with the fleet's by
        :meth:`gcs.flight.fleet.Fleet.send_setpoints`) and note its gap from the last one."""
        self.sent += 1
        self._note_gap()

    def _note_gap(self) -> None:
        """Track the longest vehicle-time gap between setpoints; warn when it nears, then passes, the timeout."""
        t, last = self._clock.time_s, self._last_s
        self._last_s = t
        timeout = self.timeout_s
        if t is None or last is None or t - last <= self.longest_gap_s:
            return
        previous, gap = self.longest_gap_s, t - last
        self.longest_gap_s = gap
        if timeout is None:
            return
        for limit, beyond in ((timeout, True), (SETPOINT_GAP_WARNING_FRACTION * timeout, False)):
            if previous <= limit < gap:
                vehicle = self.vehicle
                logger.warning("%s: %.2f s of vehicle time between two setpoints, %s its %g s setpoint timeout: "
                               "the ground station is not keeping up", vehicle.name, gap,
                               "beyond" if beyond else "close to", timeout)
                self.gap_warnings.append(SetpointGapWarning(system_id=vehicle.system_id, vehicle=vehicle.name,
                                                            gap_s=gap, timeout_s=timeout, beyond_timeout=beyond))
                break

    def stream(self, source: SetpointSource | None, *, rate_hz: float = DEFAULT_RATE_HZ) -> None:
        """Send ``source(vehicle time)`` every 1/rate_hz s of vehicle time, or stop (None); see
        :meth:`send_from_source_if_due`."""
        self.source = source
        self._source_period_s = 1.0 / rate_hz
        self._next_source_s = -math.inf

    def send_from_source_if_due(self, t_s: float, origin_enu_m: np.ndarray) -> None:
        """On a position report of vehicle time ``t_s``: send the streamed source's setpoint if one is
        due, converted to local NED about the vehicle's origin ``origin_enu_m`` (fleet frame)."""
        period = self._source_period_s
        if self.source is None or t_s < self._next_source_s - 0.001 * period:
            return
        # Stream at the source's period of vehicle time, so a sped-up fleet sees the same rate. Keep
        # to the schedule rather than one period after the last send: on telemetry that comes at
        # uneven intervals (a 40 Hz stream from a 50 Hz loop) that would lower the rate.
        behind = t_s - self._next_source_s
        self._next_source_s = self._next_source_s + period if behind < period else t_s + period
        self.send_local_ned(setpoint_local_ned(*self.source(t_s), origin_enu_m), type_mask=SETPOINT_TYPE_MASK)
