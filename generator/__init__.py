"""gaitlib's planner: hybrid DIRCON for a planar biped on non-flat terrain."""
