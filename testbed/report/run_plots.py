"""Static figures of a run (matplotlib, PNG): a top view, separation over time, airspeeds.

Rerun is the place to explore a run in 3-D; these are for reports and docs.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from testbed.run.metrics import all_pairs  # noqa: E402

_COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _color(scenario, uid: str) -> str:
    ids = [u.id for u in scenario.uavs]
    return _COLORS[ids.index(uid) % len(_COLORS)]


def top_view(scenario, outcome, path: str | Path, title: str | None = None) -> Path:
    """Planned paths, truth trajectories and the conflict cells of the first predicted collision.

    Cells of zones with a predicted collision are red, other conflict zones grey; the dots mark
    every UAV's position at that moment, the crosses each pair's closest approach.
    """
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    cell = scenario.separation.cell_m
    if outcome.log.zone_snapshots:
        t_snap, det = outcome.log.zone_snapshots[0]
        for z in det.zones:
            face = (0.9, 0.2, 0.2, 0.35) if z.collision else (0.5, 0.5, 0.5, 0.25)
            for i, j in {(int(c[0]), int(c[1])) for c in z.cells}:
                ax.add_patch(plt.Rectangle((i * cell, j * cell), cell, cell, facecolor=face, edgecolor="none"))
        for uid, tr in outcome.tracks.items():
            k = np.searchsorted(tr["t"], t_snap)
            if 0 <= k < tr["t"].size:
                ax.plot(*tr["pos"][k, :2], "o", color=_color(scenario, uid), ms=6)
        ax.plot([], [], "s", color=(0.9, 0.2, 0.2, 0.5), label=f"collision zone cells at t = {t_snap:.0f} s")
    for u in scenario.uavs:
        wp = u.waypoints_array
        ax.plot(wp[:, 0], wp[:, 1], "--", color=_color(scenario, u.id), lw=0.8, alpha=0.6)
        tr = outcome.tracks.get(u.id)
        if tr is not None and tr["t"].size:
            ax.plot(tr["pos"][:, 0], tr["pos"][:, 1], "-", color=_color(scenario, u.id), lw=1.6, label=u.id)
    for p in all_pairs(outcome.tracks):
        if p.at_s is None:
            continue
        for uid in (p.a, p.b):
            tr = outcome.tracks[uid]
            xy = [np.interp(p.at_s, tr["t"], tr["pos"][:, i]) for i in (0, 1)]
            ax.plot(*xy, "x", color="k", ms=5)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{scenario.name}: truth trajectories (x: closest approach of each pair)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def separation_over_time(scenario, outcomes: dict[str, object], path: str | Path) -> Path:
    """Distance of each pair over time for one or more runs (e.g. {"avoidance": o1, "none": o2}),
    with the predicted required separation sigma_req (m) and the minimum separation."""
    path = Path(path)
    pairs = sorted({(p.a, p.b) for o in outcomes.values() for p in all_pairs(o.tracks)})
    fig, axes = plt.subplots(len(pairs), 1, figsize=(8, 2.4 * len(pairs)), sharex=True, squeeze=False)
    styles = ["-", ":", "-."]
    for ax, (a, b) in zip(axes[:, 0], pairs):
        for (label, o), style in zip(outcomes.items(), styles):
            for p in all_pairs(o.tracks):
                if (p.a, p.b) == (a, b) and p.t.size:
                    ax.plot(p.t, p.distance_m, style, color="C0", label=f"distance ({label})")
            req = o.log.required_sep_m.get((a, b))
            if req and style == "-":
                arr = np.asarray(req)
                ax.step(arr[:, 0], arr[:, 1], where="post", color="C1", lw=0.8, label="sigma_req, paper mode (predicted)")
        ax.axhline(scenario.separation.minimum_m, color="r", lw=0.8, label="minimum")
        ax.set_ylabel(f"{a}-{b} (m)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{scenario.name}: pair distances")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def airspeeds(scenario, outcome, path: str | Path) -> Path:
    """Commanded and actual airspeed of every UAV."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for uid, tr in outcome.tracks.items():
        if tr["t"].size:
            c = _color(scenario, uid)
            ax.plot(tr["t"], tr["airspeed"], color=c, lw=0.8, alpha=0.7)
            ax.plot(tr["t"], tr["airspeed_cmd"], "--", color=c, lw=1.4, label=f"{uid} command")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("airspeed (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario.name}: commanded (dashed) and true airspeed")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
