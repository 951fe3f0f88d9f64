"""The public ``estimate_homography``: the planar engine's estimators of x2 ~ H x1 (numpy
core, :func:`explorer.planar.homography.estimate_homography`), run with one BLAS thread
(:mod:`explorer.threads`)."""

from __future__ import annotations

from explorer.planar.homography import estimate_homography as _core_estimate
from explorer.threads import one_blas_thread

estimate_homography = one_blas_thread(_core_estimate)
