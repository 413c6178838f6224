"""One seed per run, split into named independent streams (no global random state anywhere)."""

from __future__ import annotations

import numpy as np


def seed_streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """Independent seed streams of a run, derived from its one seed.

    The names are fixed so that adding a component never changes another's stream.
    """
    names = ("turbulence", "sensors", "predictor", "planner", "confirm")
    root = np.random.SeedSequence(int(seed))
    return dict(zip(names, root.spawn(len(names))))
