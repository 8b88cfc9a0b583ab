"""The trajectory library: Bézier swing weights per cell of a (v̂, r̂) grid.

The grid is ``GRID_V × GRID_R`` = 10 × 10 = 100 cells, each axis ``linspace(-1, 1, 10)``
(spacing 2/9). Each cell stores 6 swing weights per leg (legs in ``LEG_NAMES`` order), so the
weights array has shape (10, 10, 4, 6). For any command the weights are interpolated
bilinearly in (v̂, r̂) on ``log w`` (so they stay positive); commands beyond the grid clamp
to its edge.

Mirror symmetry: a left turn is the mirror image (y → -y) of a right turn, so the cell at
-r̂ holds the weights of the cell at +r̂ with left and right legs swapped (:meth:`mirrored`).

Files are JSON (``format: quadteleop-gait-library``, ``version: 1``), written atomically
(temporary file + rename) so that a partial file is never read.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadteleop.fileio import atomic_write_json
from quadteleop.robot.params import LEG_NAMES

GRID_V = np.linspace(-1.0, 1.0, 10)
GRID_R = np.linspace(-1.0, 1.0, 10)
N_WEIGHTS = 6
FORMAT = "quadteleop-gait-library"
VERSION = 1
#: leg order after swapping left and right
MIRROR_LEGS = tuple(LEG_NAMES.index(n) for n in ("fr", "fl", "br", "bl"))


class LibraryError(ValueError):
    """A gait library file that is missing, corrupt or incompatible."""


def _axis_weights(grid: np.ndarray, x: float) -> tuple[int, int, float]:
    x = min(max(x, grid[0]), grid[-1])
    i = int(np.searchsorted(grid, x, side="right") - 1)
    i = min(max(i, 0), len(grid) - 2)
    f = (x - grid[i]) / (grid[i + 1] - grid[i])
    return i, i + 1, f


@dataclass
class TrajectoryLibrary:
    """Bézier weights over the command grid."""

    weights: np.ndarray  # (n_v, n_r, 4, 6), all > 0
    grid_v: np.ndarray = field(default_factory=lambda: GRID_V.copy())
    grid_r: np.ndarray = field(default_factory=lambda: GRID_R.copy())
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.weights = np.asarray(self.weights, dtype=float)
        want = (len(self.grid_v), len(self.grid_r), len(LEG_NAMES), N_WEIGHTS)
        if self.weights.shape != want:
            raise LibraryError(f"weights have shape {self.weights.shape}, expected {want}")
        if not np.all(np.isfinite(self.weights)) or not np.all(self.weights > 0):
            raise LibraryError("every Bézier weight must be finite and > 0")
        self._log = np.log(self.weights)

    @classmethod
    def unit(cls) -> TrajectoryLibrary:
        """All weights 1: the plain Bézier swing in every cell."""
        return cls(np.ones((len(GRID_V), len(GRID_R), len(LEG_NAMES), N_WEIGHTS)),
                   meta={"name": "unit", "source": "unit weights"})

    @property
    def cells(self) -> list[tuple[int, int]]:
        return [(i, j) for i in range(len(self.grid_v)) for j in range(len(self.grid_r))]

    def cell_command(self, i: int, j: int) -> tuple[float, float]:
        return float(self.grid_v[i]), float(self.grid_r[j])

    @property
    def stride_gain(self) -> tuple[float, float]:
        """(backwards, forwards) stride calibration factors stored with the library."""
        g = self.meta.get("stride_gain", (1.0, 1.0))
        return float(g[0]), float(g[1])

    @property
    def turn_gain(self) -> float:
        """Curvature calibration factor stored with the library."""
        return float(self.meta.get("turn_gain", 1.0))

    def mirror_index(self, j: int) -> int:
        """Index of the r̂ column that mirrors column ``j`` (-r̂)."""
        target = -self.grid_r[j]
        k = int(np.argmin(np.abs(self.grid_r - target)))
        if abs(self.grid_r[k] - target) > 1e-9:
            raise LibraryError("the r̂ grid is not symmetric; cannot mirror")
        return k

    def mirrored(self) -> TrajectoryLibrary:
        """The library of the mirror-image robot: r̂ → -r̂ and left/right legs swapped."""
        w = self.weights[:, ::-1][:, :, MIRROR_LEGS, :]
        return TrajectoryLibrary(w.copy(), self.grid_v.copy(), self.grid_r.copy(), dict(self.meta))

    def weights_at(self, v_hat: float, r_hat: float) -> np.ndarray:
        """(4, 6) swing weights for a command, interpolated on the grid."""
        i0, i1, fv = _axis_weights(self.grid_v, v_hat)
        j0, j1, fr = _axis_weights(self.grid_r, r_hat)
        lw = self._log
        mix = (
            (1 - fv) * (1 - fr) * lw[i0, j0]
            + (1 - fv) * fr * lw[i0, j1]
            + fv * (1 - fr) * lw[i1, j0]
            + fv * fr * lw[i1, j1]
        )
        return np.exp(mix)

    # -- files ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "legs": list(LEG_NAMES),
            "grid_v": self.grid_v.tolist(),
            "grid_r": self.grid_r.tolist(),
            "weights": self.weights.tolist(),
            "meta": self.meta,
        }

    def save(self, path: str | Path) -> Path:
        """Write the library atomically (a reader sees the old file or the new one)."""
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> TrajectoryLibrary:
        """Read a library file; raises :class:`LibraryError` with the reason if it is bad."""
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise LibraryError(f"gait library {path} does not exist") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise LibraryError(f"gait library {path} is not valid JSON: {exc}") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise LibraryError(f"{path} is not a quadteleop gait library")
        if data.get("version") != VERSION:
            raise LibraryError(f"{path} has library version {data.get('version')}, need {VERSION}")
        if data.get("legs") != list(LEG_NAMES):
            raise LibraryError(f"{path} has legs {data.get('legs')}, need {list(LEG_NAMES)}")
        try:
            lib = cls(
                np.asarray(data["weights"], dtype=float),
                np.asarray(data["grid_v"], dtype=float),
                np.asarray(data["grid_r"], dtype=float),
                dict(data.get("meta") or {}),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise LibraryError(f"gait library {path} is malformed: {exc}") from None
        return lib

