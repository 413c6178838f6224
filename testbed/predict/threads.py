"""numba's threading layer for the compiled predictor's parallel loops (kernel.py, order_stats.py).

numba picks TBB, then OpenMP, then its own workqueue. With GNU OpenMP (Linux) a process that has
run a parallel loop cannot fork safely: the forked child is terminated ("fork() called from a
process already using GNU OpenMP"), and `testbed run` forks its run's child. "forksafe" picks
TBB where it is installed and else the workqueue, which is fork-safe. The workqueue is not
thread-safe (two Python threads must not run parallel loops at once); nothing here does. A
NUMBA_THREADING_LAYER set by the user is kept.
"""

from __future__ import annotations

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "forksafe"
