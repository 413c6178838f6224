"""One run: the closed loop (loop.py), truth-only flights (fly.py), the estimation side
(tracking.py), metrics (metrics.py), the Rerun recording (record.py) and the airframe
identification flights (identify.py): the room where JSBSim, the predictor, the planner and the
files meet."""
