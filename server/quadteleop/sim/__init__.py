"""The pybullet simulator backend and its measurements.

Names are imported lazily so that importing ``quadteleop.sim.cli`` (which every
``quadteleop`` command does) does not load pybullet.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CONTROL_DT", "PHYSICS_DT", "PybulletBackend"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from quadteleop.sim import backend

        return getattr(backend, name)
    raise AttributeError(f"module 'quadteleop.sim' has no attribute {name!r}")
