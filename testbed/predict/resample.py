"""Resampling of particle weights, drawing only from a passed numpy Generator.

filterpy.monte_carlo's resamplers draw from numpy's global random state; these give the same
indices for the same uniform draws (tests/test_predict_filter.py compares them) but take the
draws from the run's Generator, and are vectorised (searchsorted instead of a Python loop).
"""

from __future__ import annotations

import numpy as np


def effective_size(weights: np.ndarray) -> float:
    """N_eff = 1 / sum(w^2) of normalised weights (M,): between 1 and M."""
    w = np.asarray(weights, dtype=float)
    return float(1.0 / np.dot(w, w))


def _check(weights: np.ndarray) -> np.ndarray:
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"weights must be a non-empty 1-D array, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and >= 0")
    return w


def _select(weights: np.ndarray, positions: np.ndarray) -> np.ndarray:
    # index j such that cumsum[j-1] <= position < cumsum[j], as filterpy's loop; the last bin
    # is closed at 1 so that rounding of the cumulative sum cannot index past the end
    cum = np.cumsum(weights)
    idx = np.searchsorted(cum, positions, side="right")
    return np.minimum(idx, weights.size - 1)


def systematic_indices(weights: np.ndarray, u: float) -> np.ndarray:
    """Systematic resampling with the offset u in [0, 1): positions (u + arange(M)) / M."""
    w = _check(weights)
    m = w.size
    return _select(w, (u + np.arange(m)) / m)


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(M,) int indices of the systematic resampling of normalised weights (M,)."""
    return systematic_indices(weights, float(rng.random()))


def stratified_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(M,) int indices of stratified resampling: one uniform draw inside each 1/M stratum."""
    w = _check(weights)
    m = w.size
    return _select(w, (rng.random(m) + np.arange(m)) / m)


def residual_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(M,) int indices of residual resampling: floor(M w) copies, multinomial on the rest."""
    w = _check(weights)
    m = w.size
    copies = np.floor(m * w).astype(np.int64)
    idx = np.repeat(np.arange(m), copies)
    rest = m - idx.size
    if rest == 0:
        return idx
    resid = m * w - copies
    resid /= resid.sum()
    cum = np.cumsum(resid)
    cum[-1] = 1.0
    extra = np.searchsorted(cum, rng.random(rest))
    return np.concatenate([idx, extra])


RESAMPLERS = {
    "systematic": systematic_resample,
    "stratified": stratified_resample,
    "residual": residual_resample,
}
