"""UsacOptions is validated once, when made: a bad setting is a ValueError naming it (issue
14: frozen option objects validated once), and the defaults of both robust defaults pass."""

import dataclasses

import numpy as np
import pytest

import explorer
from explorer.robust.usac import UsacOptions

BAD = [
    ("lo_threshold", 0.0),
    ("lo_threshold", float("nan")),
    ("confidence", 1.0),
    ("confidence", 0),
    ("max_iter", 0),
    ("max_iter", 10**9),
    ("max_iter", 2.5),
    ("min_iter", -1),
    ("batch", 0),
    ("preemption", -5),
    ("lo_inner", 0),
    ("lo_sample", True),
    ("irls", -1),
    ("irls_tol", -1e-6),
    ("irls_tol", float("inf")),
    ("closing", 1.5),
    ("local_optimization", "yes"),
    ("degeneracy", 1),
]


@pytest.mark.parametrize(("name", "value"), BAD)
def test_a_bad_setting_is_a_value_error_naming_it(name, value):
    with pytest.raises(ValueError, match=name):
        UsacOptions(**{"lo_threshold": 1.5, name: value})


def test_min_iter_above_max_iter_is_a_value_error():
    with pytest.raises(ValueError, match="min_iter"):
        UsacOptions(lo_threshold=1.5, min_iter=200, max_iter=100)


def test_good_settings_are_kept_frozen_and_the_defaults_run():
    opts = UsacOptions(lo_threshold=np.float64(2.0), min_iter=np.int64(0), local_optimization=np.bool_(False))
    assert opts.lo_threshold == 2.0 and opts.min_iter == 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.closing = 3
    s = explorer.synthetic.random_scene(60, rng=np.random.default_rng(0), noise=0.5, outlier_fraction=0.3)
    assert explorer.estimate_fundamental(s.x1, s.x2, rng=0)  # both defaults build their options
    x1 = np.random.default_rng(1).uniform(0, 500, (40, 2))
    H = explorer.estimate_homography(x1, x1 + [12.0, -7.0], rng=0)  # a translation
    assert H and np.allclose(H.H / H.H[2, 2], [[1, 0, 12], [0, 1, -7], [0, 0, 1]], atol=1e-6)
