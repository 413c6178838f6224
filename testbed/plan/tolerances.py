"""The planner's numerical tolerances, named once.

These are round-off slacks, not safety margins: quantities that are computed two ways (the
planning model and the exact kinematics, the tree and the QP, a sum forwards and backwards) or
compared against a bound they may meet with equality differ in their last bits, and a comparison
must not fail on that. The safety margins are elsewhere: TIME_PAD_S and ACCEL_SAFETY
(problem.py) and the requested margin of eq. 14 (PlannerConfig.margin_s).
"""

from __future__ import annotations

TIME_EPS_S = 1e-9
"""Slack of a comparison between two times (s): an entry, exit or arrival is "not before"
another when it is at most this much earlier; an arrival of at most this is "now"."""
RELATIVE_EPS = 1e-9
"""Relative slack of a comparison with a bound (a fraction of the bound): costs, accelerations,
fixed-point lengths."""
COST_EPS_S2 = 1e-12
"""Absolute slack of a comparison between two costs J (s^2), added to the relative one."""
SPEED_EPS_MPS = 1e-9
"""Slack of a comparison between two speeds (m/s); also the smallest speed divided by."""
ACCEL_EPS_MPS2 = 1e-9
"""Absolute slack of the acceleration check (m/s^2), added to the relative one."""
START_SPEED_TOL_MPS = 1e-6
"""A profile starts at the vehicle's current speed when they differ by at most this (m/s)."""
KNOT_EPS_M = 1e-6
"""Two breakpoints closer than this are one knot; a predicted sequence that ends this close to
the end of its path reaches it (m)."""
