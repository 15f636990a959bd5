"""mavtraj: effort/time-optimal trajectories for hovering vehicles, streamed over MAVLink."""

__version__ = "0.1.0"
__all__ = ["__version__"]
