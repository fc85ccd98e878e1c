"""gaitlib's planner: hybrid DIRCON for a planar biped on non-flat terrain."""

__version__ = "0.1.0"
