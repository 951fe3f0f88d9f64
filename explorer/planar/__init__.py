"""The piecewise-planar engine of Faugeras & Lustman (1988), numpy only."""
