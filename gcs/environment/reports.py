"""MAVLink track messages as observations in the fleet frame: :mod:`protocol.track_report`
decodes them, :func:`protocol.track_report.report_problem` rejects the absurd ones, and
:mod:`protocol.frames` moves the geodetic position (AMSL) and NED velocity into the fleet's ENU frame."""
from __future__ import annotations

from gcs.environment.tracks import Observation
from gcs.scenarios.scenario import Scenario
from protocol.frames import GeoPoint
from protocol.track_report import TrackReport, report_from_message, report_problem


def fleet_origin(scenario: Scenario) -> GeoPoint:
    """The geodetic origin of ``scenario``'s fleet frame, as :mod:`protocol.frames` takes it."""
    o = scenario.origin
    return GeoPoint(o.lat_deg, o.lon_deg, o.alt_m)


class InvalidReport(ValueError):
    """A track message no body can send (NaN, a latitude beyond ±90°, ...); the message is one line."""


def observation(report: TrackReport, origin: GeoPoint) -> Observation:
    """``report`` in the fleet frame whose geodetic origin is ``origin``.

    Raises:
        InvalidReport: :func:`protocol.track_report.report_problem` found it absurd.
    """
    problem = report_problem(report)
    if problem is not None:
        raise InvalidReport(problem)
    return Observation(source=report.source, ident=report.ident, pos_m=report.pos_enu_m(origin),
                       vel_mps=report.vel_enu_mps(),
                       stamp_s=report.sample_time_s, age_s=report.age_s, callsign=report.callsign)


def observation_from_message(msg: object, origin: GeoPoint) -> Observation | None:
    """The observation a MAVLink message carries; None if it is no track message.

    Raises:
        InvalidReport: it is one, but absurd.
    """
    report = report_from_message(msg)
    return None if report is None else observation(report, origin)
