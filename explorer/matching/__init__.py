"""Automatic matching of points and line segments (OpenCV, kornia; outside the numpy core)."""
