"""The extended Kalman filter for implicit measurement equations (Faugeras & Lustman 1988,
appendix), numpy only."""
