"""Trajectory prediction: the paper's simplified UAV model and the particle filter.

Plain functions over numpy arrays: no JSBSim, no Rerun.
"""
