"""quadteleop: teleoperation of the Stoch 2 quadruped with a learned command filter."""

__version__ = "0.1.0"
