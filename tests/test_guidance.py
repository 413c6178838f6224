"""The shared waypoint guidance law (numpy): vector field, leg switching, wind correction."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.guidance import crab_heading, guide, path_geometry, stack_paths, wrap_pi

EAST = path_geometry(np.array([[0.0, 0.0, 100.0], [1000.0, 0.0, 100.0]]))


def test_on_the_leg_the_command_is_the_leg_course():
    cmd = guide(EAST, np.array([[200.0, 0.0, 100.0]]), np.array([0]), 20.0)
    assert cmd.course[0] == pytest.approx(np.pi / 2)
    assert cmd.cross_track[0] == pytest.approx(0.0)
    assert cmd.s[0] == pytest.approx(200.0)
    assert cmd.altitude[0] == pytest.approx(100.0)


def test_off_the_leg_it_steers_back_and_approaches_at_chi_inf_far_away():
    left = guide(EAST, np.array([[200.0, 30.0, 100.0]]), np.array([0]), 20.0)  # north of an eastbound leg
    right = guide(EAST, np.array([[200.0, -30.0, 100.0]]), np.array([0]), 20.0)
    assert left.cross_track[0] < 0 < right.cross_track[0]
    assert left.course[0] > np.pi / 2 > right.course[0]  # turn right (south) / left (north)
    far = guide(EAST, np.array([[200.0, 1e5, 100.0]]), np.array([0]), 20.0, chi_inf=np.deg2rad(60))
    assert far.course[0] == pytest.approx(np.pi / 2 + np.deg2rad(60), abs=1e-3)


def test_leg_switching_and_arrival():
    geom = path_geometry(np.array([[0.0, 0.0, 100.0], [500.0, 0.0, 100.0], [500.0, 500.0, 150.0]]))
    cmd = guide(geom, np.array([[499.0, 0.0, 100.0], [501.0, 1.0, 100.0], [500.0, 501.0, 150.0]]),
                np.array([0, 0, 1]), 20.0)
    assert list(cmd.leg) == [0, 1, 1]
    assert list(cmd.arrived) == [False, False, True]
    assert cmd.s[1] == pytest.approx(501.0)
    assert cmd.course[1] == pytest.approx(0.0, abs=0.05)  # north, corrected for the 1 m offset
    assert cmd.altitude[1] == pytest.approx(100.0 + 50.0 * 1.0 / 500.0)


@given(course=st.floats(-np.pi, np.pi), v=st.floats(12.0, 40.0),
       we=st.floats(-8.0, 8.0), wn=st.floats(-8.0, 8.0))
@settings(max_examples=200, deadline=None)
def test_crab_heading_makes_the_ground_track_follow_the_course(course, v, we, wn):
    psi = crab_heading(np.array([course]), v, np.array([we, wn]))[0]
    ground = np.array([v * np.sin(psi) + we, v * np.cos(psi) + wn])
    track = np.arctan2(ground[0], ground[1])
    assert abs(wrap_pi(track - course)) < 1e-9
    assert np.dot(ground, [np.sin(course), np.cos(course)]) > 0


def _fly_kinematic(geom, pos0, v, wind, seconds, dt=0.1):
    """A point-mass that turns instantly to the commanded heading, in a steady wind."""
    pos = np.array([pos0], dtype=float)
    leg = np.array([0])
    errs = []
    for _ in range(int(seconds / dt)):
        cmd = guide(geom, pos, leg, v, wind)
        leg = cmd.leg
        if cmd.arrived[0]:
            break
        psi = cmd.heading[0]
        pos[0, 0] += (v * np.sin(psi) + wind[0]) * dt
        pos[0, 1] += (v * np.cos(psi) + wind[1]) * dt
        errs.append(cmd.cross_track[0])
    return np.array(errs), cmd


def test_converges_to_the_leg_in_a_cross_wind():
    errs, _ = _fly_kinematic(EAST, [0.0, 80.0, 100.0], 20.0, np.array([0.0, 4.0]), 45.0)
    assert abs(errs[0]) == pytest.approx(80.0)
    assert np.max(np.abs(errs[-50:])) < 0.5


def test_stacked_paths_give_the_same_commands_as_separate_ones():
    a = path_geometry(np.array([[0.0, 0.0, 100.0], [1000.0, 0.0, 100.0]]))
    b = path_geometry(np.array([[0.0, -500.0, 80.0], [0.0, 0.0, 100.0], [400.0, 300.0, 100.0]]))
    stack, first = stack_paths([a, b])
    pa = np.array([[300.0, 12.0, 100.0]])
    pb = np.array([[2.0, 5.0, 99.0]])
    both = guide(stack, np.vstack([pa, pb]), np.array([first[0], first[1]]), 20.0, np.array([1.0, 2.0]))
    sa = guide(a, pa, np.array([0]), 20.0, np.array([1.0, 2.0]))
    sb = guide(b, pb, np.array([0]), 20.0, np.array([1.0, 2.0]))
    assert both.heading[0] == sa.heading[0] and both.heading[1] == sb.heading[0]
    assert both.s[1] == sb.s[0] and both.leg[1] == first[1] + sb.leg[0]


def test_point_at_walks_the_path():
    b = path_geometry(np.array([[0.0, 0.0, 100.0], [300.0, 0.0, 100.0], [300.0, 400.0, 140.0]]))
    pts = b.point_at(np.array([0.0, 150.0, 500.0, 1e6]))
    np.testing.assert_allclose(pts, [[0, 0, 100], [150, 0, 100], [300, 200, 120], [300, 400, 140]])
