"""Internal failures are typed (issue 14): a method's step returns a dict or an
``Undetermined`` (the data do not determine F), never a bare string; the public call turns
the latter into an EstimationFailure, and anything else is a bug that is not hidden."""

import numpy as np
import pytest

from explorer.failure import EstimationFailure, Undetermined
from explorer.geometry.fundamental.contract import MethodSpec, run_estimator
from explorer.synthetic import random_scene


@pytest.fixture(scope="module")
def scene():
    return random_scene(30, rng=np.random.default_rng(0), noise=0.5)


def test_an_undetermined_step_is_a_failure_with_its_reason(scene):
    spec = MethodSpec(8, {}, lambda x1, x2, rng, control: Undetermined("these matches say nothing"))
    r = run_estimator("probe", spec, scene.x1, scene.x2, 0, {})
    assert isinstance(r, EstimationFailure) and not r
    assert r.method == "probe" and r.reason == "these matches say nothing"
    assert not Undetermined("x")


@pytest.mark.parametrize("bad", ["a bare reason", None, 3.0])
def test_any_other_step_output_is_a_bug_shown_as_such(scene, bad):
    spec = MethodSpec(8, {}, lambda x1, x2, rng, control: bad)
    with pytest.raises(TypeError, match="probe: its step returned"):
        run_estimator("probe", spec, scene.x1, scene.x2, 0, {})


def test_the_review_methods_fail_with_reasons_on_degenerate_data():
    """Collinear matches: every method of the review (and the default) answers with a
    failure that says why."""
    import explorer

    t = np.linspace(0, 100, 40)
    x1 = np.c_[t, 2 * t + 1]
    x2 = x1 + np.c_[np.ones(40), np.zeros(40)]
    for method in explorer.FUNDAMENTAL_METHODS:
        r = explorer.estimate_fundamental(x1, x2, method, rng=0)
        assert not r and isinstance(r.reason, str) and r.reason, method


def test_the_default_on_seven_distinct_matches_says_so(scene):
    """Seven distinct matches, each three times: the default's own step (not the
    pre-checks) finds too few distinct matches and says so through Undetermined."""
    x1, x2 = np.tile(scene.x1[:7], (3, 1)), np.tile(scene.x2[:7], (3, 1))
    import explorer

    r = explorer.estimate_fundamental(x1, x2, rng=0)
    assert not r and "only 7 distinct matches" in r.reason


@pytest.mark.parametrize("method", ["dlt", "a33", "ransac", "lmeds", "usac"])
def test_homography_methods_say_why_through_the_typed_path(method):
    """Four points, three of them collinear, repeated: no homography; every H method answers
    with a failure and its reason (its step's Undetermined), never a bare string or a crash."""
    import explorer

    x1 = np.tile([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [0.0, 10.0]], (3, 1))
    r = explorer.estimate_homography(x1, x1 + 1.0, method=method, rng=0)
    assert not r and isinstance(r, EstimationFailure) and r.reason and r.method == method
