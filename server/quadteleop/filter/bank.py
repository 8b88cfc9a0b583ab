"""The paper's non-trainable filter bank (section IV-B).

Per input channel the bank has exactly 64 outputs, in this order:

* indices 0-31: moving averages over the last ``w`` samples, for
  ``w`` in 1, 2, ..., 8, 10, 20, 30, ..., 240 (8 + 24 = 32 windows;
  ``w = 1`` is the current sample itself);
* indices 32-63: the current sample scaled by ``0.9**k``, k = 1, ..., 32
  (0.9 down to 0.9**32 ≈ 0.034).

The paper lists scalings up to 0.9**33, which would make 65 outputs with the
32 moving averages; we keep its stated total of 64 and stop at 0.9**32.

The window is the last :data:`WINDOW` = 250 samples (1.25 s at 200 Hz), ordered
oldest first, so ``x[..., -1]`` is the current sample.

Example::

    >>> import numpy as np
    >>> x = np.linspace(0, 1, WINDOW)
    >>> out = bank_outputs(x)
    >>> out.shape
    (64,)
"""

from __future__ import annotations

import numpy as np

#: Samples in the input window (1.25 s at 200 Hz).
WINDOW = 250
#: Moving-average windows (samples).
MA_WINDOWS: tuple[int, ...] = tuple(range(1, 9)) + tuple(range(10, 241, 10))
#: Exponents k of the scalings 0.9**k.
SCALE_POWERS: tuple[int, ...] = tuple(range(1, 33))
#: Scaling factors 0.9**k.
SCALES: tuple[float, ...] = tuple(0.9**k for k in SCALE_POWERS)
#: Bank outputs per channel.
N_BANK = len(MA_WINDOWS) + len(SCALES)
assert N_BANK == 64


def bank_labels() -> list[str]:
    """Human-readable names of the 64 bank outputs, in order."""
    return [f"ma{w}" for w in MA_WINDOWS] + [f"0.9^{k}" for k in SCALE_POWERS]


def bank_matrix(dtype: type = np.float64) -> np.ndarray:
    """The bank as a (64, 250) matrix ``B``: ``bank = B @ window`` per channel."""
    b = np.zeros((N_BANK, WINDOW), dtype=np.float64)
    for i, w in enumerate(MA_WINDOWS):
        b[i, WINDOW - w :] = 1.0 / w
    for j, s in enumerate(SCALES):
        b[len(MA_WINDOWS) + j, WINDOW - 1] = s
    return b.astype(dtype)


def bank_outputs(x: np.ndarray) -> np.ndarray:
    """Bank outputs for windows ``x`` of shape (..., 250) -> (..., 64), float64."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1] != WINDOW:
        raise ValueError(f"expected windows of {WINDOW} samples, got {x.shape[-1]}")
    return x @ bank_matrix().T


class IncrementalBank:
    """The bank over a stream, O(1) work per window per step (float64 running sums).

    Keeps the last 250 samples of each channel in a ring buffer and one running
    sum per moving-average window: ``S_w += x_new - x[t - w]``.
    """

    def __init__(self, channels: int = 2) -> None:
        self.channels = channels
        self._w = np.asarray(MA_WINDOWS, dtype=np.int64)
        self._inv_w = 1.0 / self._w.astype(np.float64)
        self._scales = np.asarray(SCALES, dtype=np.float64)
        # ring of the last WINDOW samples, stored twice so any window is a contiguous slice
        self._ring = np.zeros((channels, 2 * WINDOW), dtype=np.float64)
        self._sums = np.zeros((channels, len(MA_WINDOWS)), dtype=np.float64)
        self._pos = 0  # index of the next write in [0, WINDOW)
        self._started = False
        self._out = np.zeros((channels, N_BANK), dtype=np.float64)

    def reset(self) -> None:
        """Forget the history; the next sample fills the window (start-up padding)."""
        self._started = False

    def push(self, x: np.ndarray) -> np.ndarray:
        """Add one sample per channel; returns the (channels, 64) bank outputs (a view)."""
        if not self._started:
            self._ring[:] = x[:, None]
            self._sums[:] = x[:, None] * self._w[None, :]
            self._pos = 0
            self._started = True
        else:
            p = self._pos
            # sample that leaves each moving-average window: x[t - w]
            old = self._ring[:, WINDOW + p - self._w]
            self._sums += x[:, None] - old
            self._ring[:, p] = x
            self._ring[:, p + WINDOW] = x
            self._pos = (p + 1) % WINDOW
        nm = len(MA_WINDOWS)
        np.multiply(self._sums, self._inv_w, out=self._out[:, :nm])
        np.multiply(x[:, None], self._scales[None, :], out=self._out[:, nm:])
        return self._out

    def window(self) -> np.ndarray:
        """The current window (channels, 250), oldest first (a view)."""
        p = self._pos
        return self._ring[:, p : p + WINDOW]
