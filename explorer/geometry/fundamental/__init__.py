"""Estimators of the fundamental matrix: every method of Zhang's review (1996)."""
