"""The boot of a simulated autopilot: when it has a 3D GPS fix, an EKF origin, its pre-arm bit, and can arm.

No autopilot is ready at power-on. Measured on the firmware (``../shared/peers/README.md``,
``docs/autopilot-fidelity.md``): ArduCopter 4.7 SITL has a 3D fix at 10 s ("GPS 1: detected
u-blox"), its EKF origin at 20 s ("EKF3 IMU0 origin set"; no LOCAL_POSITION_NED before it),
its SYS_STATUS pre-arm bit at 23.5 s, and arms from about 42 s ("EKF3 IMU0 is using GPS"),
refusing before with "Arm: Need Position Estimate" and saying "PreArm: Need Position Estimate"
every 30 s; PX4 SIH has its position from its first HEARTBEAT, says "Preflight Fail: heading
estimate not stable" at 3 s and arms from about 4.2 s.

``sitl-fleet --boot firmware`` follows those times, ``short`` (the default) the same events in
the same order within a second or two, so that tests and demos do not wait half a minute;
``instant`` has everything from the first tick (the personalities before they had a boot).
In ``short`` an ArduCopter can arm as soon as it has its EKF origin (the firmware: 22 s
later), since a ground station that waits for the origin and a fix, as ours does, would
otherwise race the last step.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from protocol.dialect import mavlink
from sitl_sim.defaults import BOOT_CHOICES


@dataclass(frozen=True, kw_only=True)
class BootTimeline:
    """When each step of the boot is reached, s of the vehicle's time from its start.

    ``prearm_text_first_s`` and ``prearm_text_period_s``: when the reason it cannot arm is first
    said, and how often again while it still cannot (inf: never again).
    """

    gps_fix_s: float
    ekf_origin_s: float
    prearm_bit_s: float
    armable_s: float
    prearm_text_first_s: float = math.inf
    prearm_text_period_s: float = math.inf


@dataclass(frozen=True, kw_only=True)
class BootTexts:
    """What a family says while it boots: a STATUSTEXT as each step is reached, why it cannot arm yet."""

    milestones: tuple[tuple[str, str], ...]  # (BootTimeline field, text)
    not_armable: str  # said every prearm_text_period_s until armable
    arm_refused: str  # the answer to an arm command before it is armable


INSTANT = BootTimeline(gps_fix_s=0.0, ekf_origin_s=0.0, prearm_bit_s=0.0, armable_s=0.0)
TIMELINES: dict[str, dict[str, BootTimeline]] = {
    "ardupilot": {
        "firmware": BootTimeline(gps_fix_s=10.0, ekf_origin_s=20.0, prearm_bit_s=23.5, armable_s=42.0,
                                 prearm_text_first_s=30.0, prearm_text_period_s=30.0),
        "short": BootTimeline(gps_fix_s=0.5, ekf_origin_s=1.0, prearm_bit_s=1.0, armable_s=1.0,
                              prearm_text_first_s=0.5, prearm_text_period_s=0.5),
        "instant": INSTANT,
    },
    "px4": {
        "firmware": BootTimeline(gps_fix_s=0.0, ekf_origin_s=0.0, prearm_bit_s=0.0, armable_s=4.2,
                                 prearm_text_first_s=3.0),
        "short": BootTimeline(gps_fix_s=0.0, ekf_origin_s=0.0, prearm_bit_s=0.0, armable_s=1.0,
                              prearm_text_first_s=0.5),
        "instant": INSTANT,
    },
}
"""Family -> ``sitl-fleet --boot`` choice (:data:`sitl_sim.defaults.BOOT_CHOICES`) -> timeline."""

TEXTS: dict[str, BootTexts] = {
    "ardupilot": BootTexts(milestones=(("gps_fix_s", "GPS 1: detected u-blox"),
                                       ("ekf_origin_s", "EKF3 IMU0 origin set"),
                                       ("armable_s", "EKF3 IMU0 is using GPS")),
                           not_armable="PreArm: Need Position Estimate", arm_refused="Arm: Need Position Estimate"),
    "px4": BootTexts(milestones=(), not_armable="Preflight Fail: heading estimate not stable",
                     arm_refused="Preflight Fail: heading estimate not stable"),
}


class Boot:
    """One vehicle's boot: what it has at a time, and the STATUSTEXTs of the steps as they pass.

    Args:
        timeline: when each step is reached.
        texts: what the family says about them.
    """

    def __init__(self, timeline: BootTimeline, texts: BootTexts) -> None:
        self.timeline = timeline
        self.texts = texts
        # Latest last, so that pop() gives the next; steps at the same time in the family's order.
        self._pending = [(at, text) for at, _, text in sorted(
            ((getattr(timeline, field), k, text) for k, (field, text) in enumerate(texts.milestones)
             if getattr(timeline, field) > 0.0), reverse=True)]
        self._next_prearm_text_s = timeline.prearm_text_first_s
        self.next_event_s = self._next_event_s()
        """When :meth:`update` next has something to say (the autopilot skips it until then), s."""

    def _next_event_s(self) -> float:
        return min(self._pending[-1][0] if self._pending else math.inf, self._next_prearm_text_s)

    def has_fix(self, now_s: float) -> bool:
        return now_s >= self.timeline.gps_fix_s

    def has_origin(self, now_s: float) -> bool:
        return now_s >= self.timeline.ekf_origin_s

    def prearm_healthy(self, now_s: float) -> bool:
        return now_s >= self.timeline.prearm_bit_s

    def armable(self, now_s: float) -> bool:
        return now_s >= self.timeline.armable_s

    def update(self, now_s: float, *, armed: bool, say: Callable[[int, str], None]) -> None:
        """Say each step reached by ``now_s``, and why it cannot arm yet when that is due."""
        while self._pending and self._pending[-1][0] <= now_s:
            say(mavlink.MAV_SEVERITY_INFO, self._pending.pop()[1])
        if now_s >= self._next_prearm_text_s:
            if not armed and not self.armable(now_s):
                say(mavlink.MAV_SEVERITY_CRITICAL, self.texts.not_armable)
            self._next_prearm_text_s = now_s + self.timeline.prearm_text_period_s if not self.armable(now_s) \
                else math.inf
        self.next_event_s = self._next_event_s()


def make_boot(family: str, choice: str) -> Boot:
    """The boot of a ``family`` vehicle under ``sitl-fleet --boot choice``; ValueError for an unknown choice."""
    try:
        timeline = TIMELINES[family][choice]
    except KeyError:
        raise ValueError(f"unknown boot {choice!r}; choose from {', '.join(BOOT_CHOICES)}") from None
    return Boot(timeline, TEXTS[family])
