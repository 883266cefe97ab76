import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from protocol.dialect import mavlink
from protocol.frames import (
    GeoPoint,
    TypeMask,
    UsedFields,
    body_ned_to_local_ned,
    body_rates_enu_to_ned,
    course_ned_rad,
    deg_e7,
    deg_e7_array,
    deg_from_e7,
    enu_columns_to_ned,
    enu_to_geodetic,
    enu_to_ned,
    euler_enu_to_ned,
    geodetic_to_enu,
    heading_cdeg,
    ned_to_enu,
    ned_to_enu_xyz,
    position_target_type_mask,
    used_fields,
    wrap_pi,
    yaw_enu_to_ned,
    yaw_enu_to_ned_float,
    yaw_ned_to_enu,
    yaw_ned_to_enu_float,
    yaw_rate_enu_to_ned,
    yaw_rate_ned_to_enu,
)

FINITE = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
ANGLE = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)
VECTORS = hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3).map(lambda s: (*s[:-1], 3)),
                     elements=FINITE)

EQUATOR = GeoPoint(lat_deg=0.0, lon_deg=0.0, alt_m=0.0)
ZURICH = GeoPoint(lat_deg=47.3977, lon_deg=8.5456, alt_m=488.0)  # PX4 SITL's default home


def test_enu_ned_swap_known_values() -> None:
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


def test_enu_ned_works_on_stacks_and_copies() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 5, 3))
    ned = enu_to_ned(v)
    assert ned.shape == v.shape
    np.testing.assert_array_equal(ned[..., 0], v[..., 1])
    np.testing.assert_array_equal(ned[..., 2], -v[..., 2])
    np.testing.assert_array_equal(ned_to_enu(ned), v)
    ned[..., 0] = 0.0
    assert np.all(v[..., 1] != 0.0)  # the input was not modified


def test_enu_ned_rejects_other_shapes() -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        enu_to_ned([1.0, 2.0])
    with pytest.raises(ValueError):
        ned_to_enu(5.0)


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [
        (0.0, np.pi / 2),  # facing east
        (np.pi / 2, 0.0),  # facing north
        (np.pi, -np.pi / 2),  # facing west
        (-np.pi / 2, -np.pi),  # facing south (wrapped to [-pi, pi))
        (np.pi / 4, np.pi / 4),  # north-east is the fixed point
    ],
)
def test_yaw_conversions(yaw_enu: float, yaw_ned: float) -> None:
    assert yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned)
    assert float(yaw_ned_to_enu(yaw_ned)) == pytest.approx(np.mod(yaw_enu + np.pi, 2 * np.pi) - np.pi)


def test_yaw_round_trip_is_vectorised() -> None:
    yaw = np.linspace(-np.pi, np.pi, 101, endpoint=False)
    back = yaw_ned_to_enu(yaw_enu_to_ned(yaw))
    np.testing.assert_allclose(back, yaw, atol=1e-12)
    assert np.all((back >= -np.pi) & (back < np.pi))


@given(VECTORS)
def test_enu_ned_round_trip_is_exact(v: np.ndarray) -> None:
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_array_equal(enu_to_ned(ned_to_enu(v)), v)


@given(FINITE, FINITE, FINITE)
def test_float_forms_match_the_array_forms(x: float, y: float, z: float) -> None:
    assert ned_to_enu_xyz(x, y, z) == tuple(ned_to_enu([x, y, z]).tolist())
    assert tuple(enu_to_ned(ned_to_enu_xyz(x, y, z)).tolist()) == (x, y, z)


@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 5), st.just(12)), elements=FINITE))
def test_column_gather_is_enu_to_ned_of_each_block(rows: np.ndarray) -> None:
    ned = enu_columns_to_ned(rows, (0, 6))
    np.testing.assert_array_equal(ned[:, 0:3], enu_to_ned(rows[:, 0:3]))
    np.testing.assert_array_equal(ned[:, 3:6], enu_to_ned(rows[:, 6:9]))


@given(ANGLE)
def test_yaw_round_trips_wrap_to_minus_pi_pi(yaw: float) -> None:
    for there, back in ((yaw_enu_to_ned_float, yaw_ned_to_enu_float), (yaw_ned_to_enu_float, yaw_enu_to_ned_float)):
        once = there(yaw)
        assert -math.pi <= once < math.pi
        twice = back(once)
        assert -math.pi <= twice < math.pi
        assert math.cos(twice - yaw) == pytest.approx(1.0, abs=1e-9)  # the same heading
        assert twice == pytest.approx(float(wrap_pi(yaw)), abs=1e-9) or abs(abs(twice) - math.pi) < 1e-9


@given(ANGLE)
def test_float_yaw_matches_the_array_yaw(yaw: float) -> None:
    assert yaw_enu_to_ned_float(yaw) == float(yaw_enu_to_ned(yaw))
    assert yaw_ned_to_enu_float(yaw) == float(yaw_ned_to_enu(yaw))


@given(FINITE)
def test_yaw_rate_round_trip(rate: float) -> None:
    assert yaw_rate_ned_to_enu(yaw_rate_enu_to_ned(rate)) == rate
    assert yaw_rate_enu_to_ned(rate) == -rate


def test_non_finite_yaw_wraps_to_nan() -> None:
    assert math.isnan(yaw_ned_to_enu_float(math.inf)) and math.isnan(yaw_ned_to_enu_float(math.nan))


@given(hnp.arrays(np.float64, (4, 3), elements=st.floats(-3.0, 3.0)))
def test_attitude_signs_and_yaw(euler: np.ndarray) -> None:
    roll, pitch, yaw = euler_enu_to_ned(euler)
    np.testing.assert_array_equal(roll, euler[:, 0])
    np.testing.assert_array_equal(pitch, -euler[:, 1])
    np.testing.assert_array_equal(yaw, yaw_enu_to_ned(euler[:, 2]))
    p, q, r = body_rates_enu_to_ned(euler)
    np.testing.assert_array_equal(np.stack((p, -q, -r), axis=-1), euler)


@given(st.floats(-4 * math.pi, 4 * math.pi), hnp.arrays(np.float64, (3, 3), elements=st.floats(-1e3, 1e3)))
def test_body_ned_turns_by_the_heading_and_keeps_lengths(yaw_ned: float, frd: np.ndarray) -> None:
    local = body_ned_to_local_ned(frd, yaw_ned)
    np.testing.assert_allclose(np.linalg.norm(local, axis=-1), np.linalg.norm(frd, axis=-1), rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(local[:, 2], frd[:, 2])
    forward = body_ned_to_local_ned([1.0, 0.0, 0.0], yaw_ned)
    np.testing.assert_allclose(forward, [math.cos(yaw_ned), math.sin(yaw_ned), 0.0], atol=1e-12)


@given(st.floats(-179.0, 179.0), st.floats(-179.0, 179.0))
def test_heading_and_course_in_centidegrees(east: float, north: float) -> None:
    if math.hypot(east, north) < 1e-3:
        return
    course = float(course_ned_rad([east, north, 0.0]))
    assert math.sin(course) == pytest.approx(east / math.hypot(east, north), abs=1e-9)
    cdeg = int(heading_cdeg(course))
    assert 0 <= cdeg < 36000
    assert cdeg == int(round(math.degrees(course) * 100)) % 36000


@given(st.floats(-180.0, 180.0))
def test_deg_e7_round_trip_within_half_a_unit(angle_deg: float) -> None:
    e7 = deg_e7(angle_deg)
    assert isinstance(e7, int) and e7 == int(deg_e7_array(angle_deg))
    assert abs(deg_from_e7(e7) - angle_deg) <= 0.5e-7 + 1e-12


@given(st.floats(-10_000.0, 10_000.0), st.floats(-10_000.0, 10_000.0), st.floats(-500.0, 500.0),
       st.sampled_from([EQUATOR, ZURICH, GeoPoint(-33.9, 151.2, 30.0), GeoPoint(89.9, -120.0, 0.0)]))
def test_geodetic_round_trip_property(east: float, north: float, up: float, origin: GeoPoint) -> None:
    lat, lon, alt = enu_to_geodetic([east, north, up], origin)
    back = geodetic_to_enu(lat, lon, alt, origin)
    assert np.linalg.norm(back - [east, north, up]) < 1e-3


def test_origin_maps_to_zero() -> None:
    enu = geodetic_to_enu(ZURICH.lat_deg, ZURICH.lon_deg, ZURICH.alt_m, ZURICH)
    np.testing.assert_allclose(enu, [0.0, 0.0, 0.0], atol=1e-6)


def test_north_and_east_of_the_equator_origin() -> None:
    # WGS-84 meridian radius at the equator is a(1 - e^2) = 6335439 m, so 1000 m north is
    # 0.0090437 deg (0.008993 deg would be the spherical mean-radius figure).
    lat, lon, alt = enu_to_geodetic([0.0, 1000.0, 0.0], EQUATOR)
    assert float(lat) == pytest.approx(np.degrees(1000.0 / 6335439.327), rel=1e-6)
    assert float(lat) == pytest.approx(0.0090437, abs=1e-7)
    assert float(lon) == pytest.approx(0.0, abs=1e-12)
    assert float(alt) == pytest.approx(1000.0**2 / (2 * 6335439.327), rel=1e-3)  # tangent plane rises
    lat, lon, _ = enu_to_geodetic([1000.0, 0.0, 0.0], EQUATOR)
    assert float(lon) == pytest.approx(np.degrees(1000.0 / 6378137.0), rel=1e-6)
    assert float(lat) == pytest.approx(0.0, abs=1e-12)


def test_geodetic_to_enu_known_directions() -> None:
    enu = geodetic_to_enu(ZURICH.lat_deg + 0.001, ZURICH.lon_deg, ZURICH.alt_m, ZURICH)
    assert enu[1] == pytest.approx(111.2, abs=0.2)  # ~111 m per millidegree of latitude
    assert abs(enu[0]) < 1e-6
    enu = geodetic_to_enu(ZURICH.lat_deg, ZURICH.lon_deg, ZURICH.alt_m + 25.0, ZURICH)
    np.testing.assert_allclose(enu, [0.0, 0.0, 25.0], atol=1e-6)


@pytest.mark.parametrize("origin", [EQUATOR, ZURICH, GeoPoint(-33.9, 151.2, 30.0), GeoPoint(89.9, -120.0, 0.0)])
def test_round_trip_within_a_millimetre_at_10_km(origin: GeoPoint) -> None:
    rng = np.random.default_rng(42)
    enu = rng.uniform(-10_000.0, 10_000.0, size=(200, 3)) * [1.0, 1.0, 0.05]
    lat, lon, alt = enu_to_geodetic(enu, origin)
    assert lat.shape == lon.shape == alt.shape == (200,)
    back = geodetic_to_enu(lat, lon, alt, origin)
    assert np.max(np.linalg.norm(back - enu, axis=-1)) < 1e-3


def test_geodetic_inputs_broadcast() -> None:
    lat = ZURICH.lat_deg + np.array([[0.0], [0.01]])
    lon = ZURICH.lon_deg + np.array([0.0, 0.01, 0.02])
    enu = geodetic_to_enu(lat, lon, ZURICH.alt_m, ZURICH)
    assert enu.shape == (2, 3, 3)
    assert enu[1, 0, 1] > 1000.0 and enu[0, 2, 0] > 1000.0


def test_geopoint_validates() -> None:
    with pytest.raises(ValueError, match="latitude"):
        GeoPoint(91.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="longitude"):
        GeoPoint(0.0, 181.0, 0.0)


def test_type_mask_bits_come_from_the_dialect() -> None:
    assert TypeMask.X_IGNORE == mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE == 1
    assert TypeMask.FORCE_SET == 512
    assert TypeMask.YAW_IGNORE == 1024 and TypeMask.YAW_RATE_IGNORE == 2048
    assert TypeMask.POSITION_IGNORE == 0b111


@pytest.mark.parametrize(
    ("used", "mask"),
    [
        # ArduPilot's guided-mode docs: "use position" 0b110111111000, "use velocity" 0b110111000111
        (dict(position=True), 0b1101_1111_1000),
        (dict(velocity=True), 0b1101_1100_0111),
        (dict(acceleration=True), 0b1100_0011_1111),
        (dict(position=True, yaw=True), 0b1001_1111_1000),
        (dict(position=True, velocity=True, yaw_rate=True), 0b0101_1100_0000),
        (dict(), 0b1101_1111_1111),
        (dict(position=True, velocity=True, acceleration=True, yaw=True, yaw_rate=True), 0),
    ],
)
def test_type_mask_known_values(used: dict[str, bool], mask: int) -> None:
    fields = {name: used.get(name, False) for name in UsedFields._fields}
    assert position_target_type_mask(**fields) == mask
    assert used_fields(mask) == UsedFields(**fields)


def test_position_only_is_3576() -> None:
    mask = position_target_type_mask(position=True, velocity=False, acceleration=False, yaw=False, yaw_rate=False)
    assert mask == 3576 == 0x0DF8


def test_partial_masks_read_as_group_unused() -> None:
    z_only_ignored = int(TypeMask.Z_IGNORE | TypeMask.VELOCITY_IGNORE | TypeMask.ACCELERATION_IGNORE)
    assert used_fields(z_only_ignored) == UsedFields(False, False, False, True, True)
    with_force = 3576 | TypeMask.FORCE_SET
    assert used_fields(with_force) == used_fields(3576)
