"""Conflict detection on a 3-D grid and velocity planning (search tree + QP).

Plain functions over numpy arrays and small dataclasses: no JSBSim, no Rerun.
"""
