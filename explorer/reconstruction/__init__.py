"""Projective and metric reconstruction from two views (Zhang's review, appendix A), numpy only."""
