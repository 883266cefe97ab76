import numpy as np
import pytest

from protocol.dialect import mavlink
from protocol.frames import (
    GeoPoint,
    TypeMask,
    UsedFields,
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_enu,
    ned_to_enu,
    position_target_type_mask,
    used_fields,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)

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
