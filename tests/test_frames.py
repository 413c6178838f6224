"""The local ENU frame: geodetic round trips and metric sanity."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.sim.frames import LocalFrame, ned_to_enu

FRAME = LocalFrame(37.41, -6.00, 12.0)


def test_origin_is_zero():
    np.testing.assert_allclose(FRAME.to_enu(37.41, -6.00, 12.0), [0.0, 0.0, 0.0], atol=1e-6)


def test_1000_m_east_is_1000_m_east():
    lat, lon, h = FRAME.to_geodetic([1000.0, 0.0, 0.0])
    assert lon > -6.0 and abs(lat - 37.41) < 1e-3
    # a degree of longitude is ~88.5 km at 37.4 deg: 1 km east is ~0.0113 deg
    assert abs((lon + 6.0) - 1000.0 / (111_320.0 * np.cos(np.radians(37.41)))) < 2e-5
    back = FRAME.to_enu(lat, lon, h)
    np.testing.assert_allclose(back, [1000.0, 0.0, 0.0], atol=1e-6)
    # the great-circle distance of the two geodetic points is ~1000 m as well
    r = 6_371_000.0
    d = r * np.radians(lon + 6.0) * np.cos(np.radians(37.41))
    assert abs(d - 1000.0) < 5.0


def test_north_and_up_axes():
    lat, _, _ = FRAME.to_geodetic([0.0, 500.0, 0.0])
    assert lat > 37.41
    _, _, h = FRAME.to_geodetic([0.0, 0.0, 100.0])
    assert abs(h - 112.0) < 1e-6


@settings(max_examples=50, deadline=None)
@given(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-50, 2000))
def test_round_trip(e, n, u):
    lat, lon, h = FRAME.to_geodetic([e, n, u])
    np.testing.assert_allclose(FRAME.to_enu(lat, lon, h), [e, n, u], atol=1e-5)


def test_vectorised_shapes():
    pts = np.array([[0.0, 0.0, 0.0], [100.0, -200.0, 50.0]])
    lat, lon, h = FRAME.to_geodetic(pts)
    assert lat.shape == (2,)
    np.testing.assert_allclose(FRAME.to_enu(lat, lon, h), pts, atol=1e-6)


def test_ned_to_enu():
    np.testing.assert_allclose(ned_to_enu(1.0, 2.0, 3.0), [2.0, 1.0, -3.0])


def test_bad_origin():
    with pytest.raises(ValueError):
        LocalFrame(95.0, 0.0, 0.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-50, 2000))
def test_enu_from_ecef_matches_pymap3d(e, n, u):
    import pymap3d

    lat, lon, h = FRAME.to_geodetic([e, n, u])
    x, y, z = pymap3d.geodetic2ecef(lat, lon, h)
    np.testing.assert_allclose(FRAME.enu_from_ecef(float(x), float(y), float(z)), [e, n, u], atol=1e-5)
