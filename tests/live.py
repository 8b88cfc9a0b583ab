"""Tests import the live server from here (it lives in the package for the benchmarks too)."""

from quadteleop.app.live import LiveServer, free_port

__all__ = ["LiveServer", "free_port"]
