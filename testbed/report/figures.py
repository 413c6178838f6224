"""The four PNG figures of a batch report, from summary rows (`summary.summary_rows`).

FIGURES names them in order: minimum separation per run, separation margins, delay per
resolver, planner time against the number of UAVs. Failed runs are left out of every figure.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from testbed.report.summary import finite_or_none

FIGURES = ("min_separation.png", "margins.png", "delay.png", "planner_time.png")

_KNOWN_RESOLVERS = ("paper", "draft", "fcfs", "none")


@dataclass(frozen=True)
class _Batch:
    """What every figure draws from: the finished rows, the scenarios, the resolvers, a colour each."""

    done: list[dict[str, Any]]
    scenarios: list[str]
    resolvers: list[str]
    colours: dict[str, Any]


def _resolver_order(rows: Sequence[dict[str, Any]]) -> list[str]:
    seen = {str(r["resolver"]) for r in rows}
    return [r for r in _KNOWN_RESOLVERS if r in seen] + sorted(seen - set(_KNOWN_RESOLVERS))


def _pyplot():
    """matplotlib's pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _spread(k: int, n: int, step: float) -> float:
    """Horizontal offset of series k of n, so that points of different resolvers do not overlap."""
    return (k - (n - 1) / 2) * step


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _min_separation(plt, b: _Batch, path: Path) -> Path:
    """Minimum separation per run, one panel per scenario, one colour per resolver."""
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(len(b.scenarios), 1, figsize=(8, 2.6 * len(b.scenarios) + 0.6), squeeze=False)
    for ax, sc in zip(axes[:, 0], b.scenarios):
        rs = [r for r in b.done if r["scenario"] == sc and finite_or_none(r["min_separation_m"]) is not None]
        for k, res in enumerate(b.resolvers):
            pts = [(int(r["seed"]), r["min_separation_m"]) for r in rs if r["resolver"] == res]
            if pts:
                xs, ys = zip(*pts)
                off = _spread(k, len(b.resolvers), 0.15)
                ax.scatter([x + off for x in xs], ys, s=14, color=b.colours[res], label=res)
        thr = {r["minimum_separation_m"] for r in rs if r["minimum_separation_m"] is not None}
        for t in sorted(thr):
            ax.axhline(t, color="red", lw=1, ls="--", label=f"threshold {t:g} m")
        ax.set_title(sc)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("seed")
        ax.set_ylabel("min separation (m)")
        if rs:
            ax.legend(fontsize=7, loc="best")
    return _save(plt, fig, path)


def _margins(plt, b: _Batch, path: Path) -> Path:
    """Distribution of separation margins (min separation - threshold) per resolver."""
    fig, ax = plt.subplots(figsize=(8, 4))
    margins = {res: [r["margin_m"] for r in b.done
                     if r["resolver"] == res and finite_or_none(r["margin_m"]) is not None]
               for res in b.resolvers}
    allm = [m for ms in margins.values() for m in ms]
    if allm:
        lo, hi = min(allm), max(allm)
        bins = 30 if hi > lo else 1
        for res, ms in margins.items():
            if ms:
                ax.hist(ms, bins=bins, range=(lo, hi if hi > lo else lo + 1.0), histtype="step", lw=1.5,
                        color=b.colours[res], label=f"{res} ({len(ms)} runs)")
        ax.legend(fontsize=8)
    ax.axvline(0.0, color="red", lw=1, ls="--")
    ax.set_xlabel("separation margin: min separation - threshold (m); < 0 is a loss of separation")
    ax.set_ylabel("runs")
    ax.set_title("separation margins, all scenarios")
    return _save(plt, fig, path)


def _delay(plt, b: _Batch, path: Path) -> Path:
    """Box plots of the mean arrival delay per run, per scenario and resolver."""
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(b.scenarios) * len(b.resolvers)), 4))
    data, labels, cols = [], [], []
    for sc in b.scenarios:
        for res in b.resolvers:
            ds = [r["mean_delay_s"] for r in b.done
                  if r["scenario"] == sc and r["resolver"] == res and finite_or_none(r["mean_delay_s"]) is not None]
            if ds:
                data.append(ds)
                labels.append(f"{sc}\n{res}")
                cols.append(b.colours[res])
    if data:
        bp = ax.boxplot(data, patch_artist=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        for patch, c in zip(bp["boxes"], cols):
            patch.set_facecolor(c)
            patch.set_alpha(0.5)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_ylabel("mean arrival delay per run (s)")
    ax.set_title("delay per resolver")
    return _save(plt, fig, path)


def _planner_time(plt, b: _Batch, path: Path) -> Path:
    """Per-run planner p50 and p95 (ms) against the number of UAVs in the scenario."""
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, res in enumerate(b.resolvers):
        for key, marker in (("planner_p50_ms", "o"), ("planner_p95_ms", "^")):
            pts = [(r["n_uavs"], r[key]) for r in b.done
                   if r["resolver"] == res and finite_or_none(r[key]) is not None]
            if pts:
                xs, ys = zip(*pts)
                off = _spread(k, len(b.resolvers), 0.12)
                ax.scatter([x + off for x in xs], ys, s=14, marker=marker, color=b.colours[res],
                           alpha=0.7, label=f"{res} {key.split('_')[1]}")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("UAVs in the scenario")
    ax.set_ylabel("planner time per call (ms)")
    ax.set_title("planner time (per-run p50 and p95)")
    if b.done:
        ax.legend(fontsize=7)
    return _save(plt, fig, path)


def write_figures(rows: Sequence[dict[str, Any]], fig_dir: str | Path) -> list[Path]:
    """Write the four PNG figures of the report into fig_dir; returns their paths (FIGURES order)."""
    plt = _pyplot()
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    resolvers = _resolver_order(rows)
    batch = _Batch(done=[r for r in rows if r["status"] != "failed"],
                   scenarios=sorted({str(r["scenario"]) for r in rows}) or ["(no runs)"],
                   resolvers=resolvers,
                   colours={r: plt.get_cmap("tab10")(i) for i, r in enumerate(resolvers)})
    drawers = (_min_separation, _margins, _delay, _planner_time)
    return [draw(plt, batch, fig_dir / name) for draw, name in zip(drawers, FIGURES)]
