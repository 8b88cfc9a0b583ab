"""The filter bank: exact set, hand-computed moving averages and scalings, streaming sums."""

from __future__ import annotations

import numpy as np
import pytest

from quadteleop.filter.bank import (
    MA_WINDOWS,
    N_BANK,
    SCALES,
    WINDOW,
    IncrementalBank,
    bank_labels,
    bank_matrix,
    bank_outputs,
)


def test_bank_exact_set():
    assert MA_WINDOWS == (1, 2, 3, 4, 5, 6, 7, 8, *range(10, 241, 10))
    assert len(MA_WINDOWS) == 32 and len(SCALES) == 32 and N_BANK == 64
    assert SCALES[0] == pytest.approx(0.9) and SCALES[-1] == pytest.approx(0.9**32)
    assert bank_labels()[0] == "ma1" and bank_labels()[-1] == "0.9^32"
    assert bank_matrix().shape == (64, WINDOW)


def test_bank_equals_hand_computed_averages_and_scalings():
    x = np.arange(WINDOW, dtype=np.float64) / WINDOW  # oldest first, current = 249/250
    out = bank_outputs(x)
    cur = x[-1]
    assert out[0] == pytest.approx(cur)  # window 1
    assert out[1] == pytest.approx((x[-1] + x[-2]) / 2)
    assert out[7] == pytest.approx(sum(x[-8:]) / 8)
    assert out[8] == pytest.approx(sum(x[-10:]) / 10)  # window 10
    assert out[31] == pytest.approx(sum(x[-240:]) / 240)  # window 240
    assert out[32] == pytest.approx(0.9 * cur)
    assert out[33] == pytest.approx(0.81 * cur)
    assert out[63] == pytest.approx(0.9**32 * cur)
    # a constant window: every average equals it
    np.testing.assert_allclose(bank_outputs(np.full(WINDOW, 0.5))[:32], 0.5)


def test_bank_rejects_wrong_window():
    with pytest.raises(ValueError, match="250"):
        bank_outputs(np.zeros(100))


def test_incremental_bank_equals_full_window_with_startup_padding():
    rng = np.random.default_rng(0)
    xs = rng.uniform(-1, 1, (700, 2))
    pad = np.concatenate([np.repeat(xs[:1], WINDOW - 1, axis=0), xs])
    ib = IncrementalBank(2)
    for t in range(len(xs)):
        got = ib.push(xs[t]).copy()
        win = pad[t : t + WINDOW].T
        np.testing.assert_allclose(got, bank_outputs(win), atol=1e-12)
        np.testing.assert_array_equal(ib.window(), win)
    ib.reset()
    np.testing.assert_allclose(ib.push(np.array([0.3, -0.2]))[:, :32], [[0.3] * 32, [-0.2] * 32])
