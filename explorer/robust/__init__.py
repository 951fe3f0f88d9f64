"""Robust estimation: M-estimators, LMedS, RANSAC and their samplers (numpy only)."""
