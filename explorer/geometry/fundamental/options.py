"""Validators of the estimators' options, shared by the review's methods and the anchors.

Each validator takes ``(value, name)`` and returns the checked value or raises
``ValueError`` naming the option. Counts of work are bounded: subsamples by
:data:`explorer._validate.MAX_SAMPLES`, iterations by :data:`explorer._validate.MAX_ITERATIONS`.
"""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.robust.losses import LOSSES

NON_ROBUST_INITS = ("linear", "eigen", "normalized", "analytic_rank2", "iterative_linear", "nonlinear", "gradient")


def boolean(x, name):
    """``x`` if it is True or False (a numpy bool too), as bool."""
    if not isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {x!r}")
    return bool(x)


def positive_real(x, name):
    """``x`` as a float > 0 (finite)."""
    return float(v.positive(x, name))


def probability(x, name):
    """``x`` as a float in (0, 1)."""
    return v.probability(x, name)


def iterations(x, name):
    """A whole number of iterations in [1, MAX_ITERATIONS]."""
    return v.count(x, name, cap=v.MAX_ITERATIONS, what="iterations")


def samples(x, name):
    """A whole number of subsamples in [1, MAX_SAMPLES]."""
    return v.count(x, name, cap=v.MAX_SAMPLES, what="subsamples")


def optional_samples(x, name):
    """None, or a whole number of subsamples (:func:`samples`)."""
    return None if x is None else samples(x, name)


def init(x, name):
    """One of ``NON_ROBUST_INITS``: the estimator that starts a nonlinear refinement."""
    return v.choice(x, name, NON_ROBUST_INITS)


def loss(x, name):
    """One of the robust losses of :data:`explorer.robust.losses.LOSSES`."""
    return v.choice(x, name, tuple(LOSSES))


def optional_positive(x, name):
    """None, or a float > 0 (:func:`positive_real`)."""
    return None if x is None else positive_real(x, name)


def buckets(x, name):
    """A whole number of buckets per image side in [1, 64]."""
    b = v.positive(x, name, integer=True)
    if b > 64:
        raise ValueError(f"{name} must be between 1 and 64, got {b}")
    return b


def score(x, name):
    """The score of a USAC loop: 'msac' or 'magsac' (:mod:`explorer.robust.scores`)."""
    return v.choice(x, name, ("msac", "magsac"))


def outlier_fraction(x, name):
    """A float in [0, 1): an assumed fraction of outliers."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not 0 <= x < 1:
        raise ValueError(f"{name} must be in [0, 1), got {x!r}")
    return float(x)


#: threshold (pixels), confidence, max_iter (subsamples): every RANSAC-like method, ours and anchors.
SAMPLING_OPTIONS = {"threshold": positive_real, "confidence": probability, "max_iter": samples}
