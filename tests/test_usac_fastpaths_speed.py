"""Faster paths of the usac default (issue 11, item 4), each against the plain computation it
replaced: the same values (to the bit, or to rounding where stated). No timings."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special

from explorer.robust.scores import MagsacScore


def _magsac_tables_of(threshold: float, dof: int):
    """MAGSAC++'s float32 tables built on the r^2 grid of one threshold (the plain way)."""
    t2 = threshold**2
    k = float(np.sqrt(special.chdtri(dof, 0.01)))
    a = (dof - 1) / 2.0
    r2 = np.linspace(0.0, t2, 4097)
    w = np.maximum(special.gammaincc(a, r2 / (2.0 * (threshold / k) ** 2)) - special.gammaincc(a, k * k / 2.0), 0.0)
    rho = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(r2))])
    w[-1] = 0.0
    return (w / w[0]).astype(np.float32), (rho / rho[-1]).astype(np.float32)


@settings(max_examples=40, deadline=None)
@given(st.floats(1e-3, 1e3), st.sampled_from([2, 4]), st.integers(0, 2**32 - 1))
def test_magsac_score_is_the_per_threshold_table(threshold, dof, seed):
    """One pair of tables serves every threshold: the losses and weights are those of the
    tables built for that threshold, bit for bit, at random residuals and at the grid."""
    w, rho = _magsac_tables_of(threshold, dof)
    s = MagsacScore(threshold, dof)
    rng = np.random.default_rng(seed)
    r2 = np.r_[rng.uniform(0.0, 1.2 * threshold**2, 500), np.linspace(0.0, threshold**2, 97), np.inf, np.nan]
    idx = np.fmin(r2 * (4096 / threshold**2), 4096).astype(np.int32)
    assert np.array_equal(s.loss(r2), rho[idx])
    assert np.array_equal(s.weights(r2), w[idx].astype(float))
