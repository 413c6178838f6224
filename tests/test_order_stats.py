"""The compiled order statistics of a prediction's particle sets (testbed/predict/order_stats.py)
against their numpy reference (prediction.reference_order_statistics): the same values, bit for
bit, so the compiled path changes no prediction."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.predict import order_stats
from testbed.predict.prediction import (order_index, pair_share_quantile,
                                        reference_order_statistics)

F32 = np.float32


def _sets(rng: np.random.Generator, T: int, V: int, M: int):
    """(T, V, M) float32 particle sets with ties, spreads from centimetres to kilometres and a
    set whose particles all coincide."""
    scale = np.geomspace(0.01, 1000.0, T * V).reshape(T, V, 1)
    e, n, u, s = (F32(500.0) + (rng.standard_normal((T, V, M)) * scale).astype(F32) for _ in range(4))
    e[0, 0, : M // 2] = e[0, 0, 0]  # ties
    e[-1, -1], n[-1, -1], u[-1, -1], s[-1, -1] = 3.0, 4.0, 5.0, 6.0  # one point
    mean = np.stack([e.mean(axis=2), n.mean(axis=2), u.mean(axis=2)], axis=2)
    s_mean = s.mean(axis=2)
    ang = rng.uniform(-np.pi, np.pi, (T, V))
    ue, un = np.sin(ang).astype(F32), np.cos(ang).astype(F32)
    return e, n, u, s, mean, s_mean, ue, un


@pytest.mark.parametrize("M,quantile", [(1000, 0.95), (301, 0.95), (64, 0.5), (7, 0.99), (1, 0.95)])
def test_the_compiled_order_statistics_equal_the_reference_bit_for_bit(M, quantile):
    args = _sets(np.random.default_rng(M), 5, 3, M)
    ref = reference_order_statistics(*args, quantile)
    kq, kp = order_index(quantile, M), order_index(pair_share_quantile(quantile), M)
    got = order_stats.deviation_order_statistics(*args, kq, kp)
    assert got.dtype == F32 and got.shape == ref.shape
    assert np.array_equal(got.astype(float), ref)


def test_select_returns_the_kth_smallest_value_for_every_k():
    rng = np.random.default_rng(4)
    x = rng.integers(0, 20, 257).astype(F32)  # many ties
    for k in range(x.size):
        assert order_stats.select(x.copy(), k) == np.sort(x)[k]


@pytest.mark.parametrize("kind", ["shuffled", "sorted", "reversed", "ties", "constant"])
def test_the_bracketed_order_statistic_is_the_kth_smallest_value(kind):
    rng = np.random.default_rng(5)
    x = rng.standard_normal(1000).astype(F32)
    x = {"shuffled": x, "sorted": np.sort(x), "reversed": np.sort(x)[::-1].copy(),
         "ties": np.round(x * 3).astype(F32), "constant": np.full(1000, F32(2.5))}[kind]
    ref = np.sort(x)
    cand = np.empty_like(x)
    for k in range(x.size):
        buf = x.copy()
        assert order_stats.order_statistic(buf, k, cand) == ref[k]
        assert np.array_equal(np.sort(buf), ref)  # reordered at most


def test_the_order_statistics_are_the_same_on_one_thread_and_on_all():
    import numba as nb

    args = _sets(np.random.default_rng(9), 6, 4, 500)
    threads = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        one = order_stats.deviation_order_statistics(*args, 474, 377)
    finally:
        nb.set_num_threads(threads)
    assert np.array_equal(one, order_stats.deviation_order_statistics(*args, 474, 377))
