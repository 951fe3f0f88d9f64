"""Growing planes by hypothesis, prediction and verification (section 9)."""

import numpy as np
import pytest

import explorer
from explorer.matching.evaluate import misclassification
from explorer.planar.epipolar_transfer import fundamental_from_plane_motion, points_from_line_match
from explorer.planar.growing import grow_planes, information_update, mahalanobis


@pytest.fixture(scope="module")
def corridor():
    p = explorer.load_pair("synthetic_corridor")
    return p


@pytest.fixture(scope="module")
def matched(corridor):
    """Matching mode on the render: SIFT keypoints and LSD segments of both images,
    unmatched, hypotheses from 40 SIFT matches (segments are matched after the planes, so
    the point results are those of a run without them)."""
    from explorer.matching import detect_segments, match_points

    p = corridor
    im1, im2 = p.load_images()
    m = match_points(im1.pixels, im2.pixels, "sift")
    sg1, _ = detect_segments(im1.pixels)
    sg2, _ = detect_segments(im2.pixels)
    seeds = np.random.default_rng(0).choice(len(m), 40, replace=False)
    g = grow_planes(
        m.x1[seeds],
        m.x2[seeds],
        mode="matching",
        keypoints1=m.info["keypoints1"],
        keypoints2=m.info["keypoints2"],
        segments1=sg1,
        segments2=sg2,
        sigma=0.3,
        ambiguity=0.1,
        rng=0,
        hypotheses=10,
        K1=p.K1,
        K2=p.K2,
    )
    return g, m.info["keypoints1"], m.info["keypoints2"], sg1, sg2


@pytest.mark.slow
def test_grouping_splits_the_rendered_corridor_into_its_planes(corridor):
    rng = np.random.default_rng(3)
    p = corridor
    x1 = p.x1 + rng.normal(0, 0.3, p.x1.shape)
    x2 = p.x2 + rng.normal(0, 0.3, p.x2.shape)
    out = rng.random(len(x1)) < 0.2
    x2[out] = rng.uniform(0, [639, 479], (out.sum(), 2))
    truth = np.where(out, 0, p.labels)
    g = grow_planes(x1, x2, sigma=0.3, rng=0, min_support=15)
    assert misclassification(g.labels, truth) < 0.15
    assert len(g.planes) >= 3
    for pl in g.planes:
        assert np.isclose(np.linalg.norm(pl.H), 1) and pl.cov.shape == (8, 8)


@pytest.mark.slow
@pytest.mark.parametrize("name, bound", [("elderhalla", 0.1), ("unihouse", 0.12)])
def test_grouping_on_adelaide_pairs(name, bound):
    """Measured over seeds 0-3: elderhalla 1.4-6 %, unihouse 2.5-6 % misclassified."""
    p = explorer.load_pair(name)
    g = grow_planes(p.x1, p.x2, sigma=1.0, rng=1)
    assert misclassification(g.labels, p.labels) < bound


def test_events_replay_to_the_final_labels(corridor):
    p = corridor
    g = grow_planes(p.x1, p.x2, sigma=0.3, rng=0, min_support=15, max_planes=3, hypotheses=10, record=True)
    kinds = {e.kind for e in g.events}
    assert {"hypothesis", "pass", "accept", "plane"} <= kinds
    final = g.replay(len(g.events))
    assert np.array_equal(final["labels"], g.labels)
    first_plane = next(k for k, e in enumerate(g.events) if e.kind == "plane")
    mid = g.replay(first_plane + 1)
    assert mid["planes"] == [1] and np.all(mid["labels"][g.labels == 1] == 1)
    assert any("rejected" in e.data for e in g.events if e.kind == "pass")


@pytest.mark.slow
def test_matching_mode_finds_matches_among_unmatched_keypoints(corridor, matched):
    from explorer.matching import planar_truth, score_matches
    from explorer.matching.result import PointMatches

    p = corridor
    g, k1, k2, _, _ = matched
    l1, l2 = p.load_label_maps()
    R, t = p.reference["R"], p.reference["t"]
    Hs = p.plane_homographies()
    pm = PointMatches(
        k1[g.matches[:, 0]],
        k2[g.matches[:, 1]],
        np.ones(len(g.matches)),
        "grow",
        info={"keypoints1": k1, "keypoints2": k2},
    )
    s = score_matches(pm, planar_truth(l1, l2, Hs))
    # measured: precision 0.88, recall 0.49 with sigma 0.3 (the renders' keypoints are precise)
    assert s.precision > 0.75 and s.recall > 0.35
    # the two largest planes agree on one motion (section 6); measured 0.1-0.23 degrees, t within 1.4 degrees
    assert all(pl.pruning is not None for pl in g.planes)
    c = g.info["motion"]["choice"].chosen[0]
    angle = np.degrees(np.arccos(np.clip((np.trace(c.R.T @ R) - 1) / 2, -1, 1)))
    tdir = np.degrees(np.arccos(abs(c.t @ t) / np.linalg.norm(c.t) / np.linalg.norm(t)))
    assert angle < 1.0 and tdir < 5.0


def _eq17(x, a):
    """Eq. (17) written out for one match x = (x1, y1, x2, y2): the test's own reference."""
    A = np.append(a, 1.0).reshape(3, 3)
    m1 = np.array([x[0], x[1], 1.0])
    return np.array([A[0] @ m1 - x[2] * (A[2] @ m1), A[1] @ m1 - x[3] * (A[2] @ m1)])


def _central(fun, z, h):
    """Central differences of fun at z, (p, len(z)). Eq. (17) is quadratic in (x, a) jointly
    (x2 times a3 . m1), so they are exact but for rounding: about eps |f| / h."""
    cols = [(fun(z + h * e) - fun(z - h * e)) / (2 * h) for e in np.eye(len(z))]
    return np.stack(cols, axis=1)


def _information_terms(a, X1, X2, lam, h=1e-3):
    """M_k (2, 8), W_k (2, 2) and y_k (2,) of eq. (22) for each match, from _eq17 alone."""
    out = []
    for x in np.c_[X1, X2]:
        M = _central(lambda b, x=x: _eq17(x, b), a, h)
        Jx = _central(lambda z: _eq17(z, a), x, h)
        out.append((M, Jx @ np.diag(lam) @ Jx.T, -_eq17(x, a) + M @ a))
    return out


def _plane_matches(rng, a, n, sigma):
    X1 = rng.normal(0, 1, (n, 2))
    q = np.c_[X1, np.ones(n)] @ np.append(a, 1).reshape(3, 3).T
    X2 = q[:, :2] / q[:, 2:]
    return X1 + rng.normal(0, sigma, X1.shape), X2 + rng.normal(0, sigma, X2.shape)


def test_information_update_is_the_minimiser_of_criterion_27(rng):
    """Eq. (26)-(27) for a batch linearized at a: the information is P0 + sum M^T W^-1 M and
    the estimate a' the minimiser of (a' - a)^T P0 (a' - a) + sum (y - M a')^T W^-1 (y - M a'),
    with M, W, y derived here from eq. (17) by differences (not the batch code's Jacobians);
    applied one match at a time at the same a, the information is the same (additive)."""
    a = np.array([1.0, 0.02, 0.1, -0.01, 0.98, -0.05, 0.01, -0.02])
    X1, X2 = _plane_matches(rng, a, 12, 0.01)
    lam = np.full(4, 1e-4)
    P0 = np.eye(8) * 1e-2
    batch_a, batch_P = information_update(a, P0, X1, X2, lam)
    terms = _information_terms(a, X1, X2, lam)
    P_ref = P0 + sum(M.T @ np.linalg.inv(W) @ M for M, W, _ in terms)
    # rounding of the differences (~1e-13 relative), through 2 x 2 W of condition below 10
    assert np.abs(batch_P - P_ref).max() <= 1e-8 * np.abs(P_ref).max()
    grad = P0 @ (batch_a - a) - sum(M.T @ np.linalg.solve(W, y - M @ batch_a) for M, W, y in terms)
    scale = np.abs(P_ref).max() * (np.abs(batch_a).max() + 1.0)  # the size of the terms that cancel
    assert np.abs(grad).max() <= 1e-8 * scale
    assert not np.allclose(batch_a, a)  # the data moved the estimate: the check above is not 0 = 0
    seq_P = P0
    for k in range(12):
        _, seq_P = information_update(a, seq_P, X1[k : k + 1], X2[k : k + 1], lam)
    assert np.allclose(seq_P, batch_P, rtol=1e-12, atol=1e-12 * np.abs(batch_P).max())
    d = mahalanobis(batch_a, np.linalg.inv(batch_P), X1, X2, lam)
    assert np.all(d < 20)


def test_information_update_inverse_is_the_covariance_of_its_estimate(rng):
    """Over 400 noise draws at the variances lam, the estimate a' (no prior, linearized at
    the truth) has covariance P'^-1: the mean of (a' - a)^T P' (a' - a) is the 8 dof of a
    chi-square, within 5 of its standard errors sqrt(2 * 8 / 400) = 0.2 (first order: the
    noise, 0.01 on unit coordinates, is small)."""
    a = np.array([1.0, 0.02, 0.1, -0.01, 0.98, -0.05, 0.01, -0.02])
    lam = np.full(4, 1e-4)
    nees = []
    for _ in range(400):
        X1, X2 = _plane_matches(rng, a, 12, 0.01)
        est, P = information_update(a, np.zeros((8, 8)), X1, X2, lam)
        nees.append((est - a) @ P @ (est - a))
    assert abs(np.mean(nees) - 8.0) < 5 * np.sqrt(2 * 8 / 400)


def test_line_match_gives_two_point_matches(corridor):
    p = corridor
    F = fundamental_from_plane_motion(p.reference["R"], p.reference["t"], p.K1, p.K2)
    assert explorer.frobenius_difference(F, p.reference["F"]) < 1e-9
    a, b = p.x1[:2], p.x2[:2]  # a segment of image 1 and the line through the true points in image 2
    l2 = np.cross(np.r_[b[0], 1], np.r_[b[1], 1])
    x1, x2 = points_from_line_match(F, np.r_[a[0], a[1]], l2)
    assert np.allclose(x2, b, atol=1e-6) and np.allclose(x1, a)


def test_bad_input():
    x = np.random.default_rng(0).random((10, 2))
    with pytest.raises(ValueError, match="mode"):
        grow_planes(x, x, mode="magic")
    with pytest.raises(ValueError, match="at least 4"):
        grow_planes(x[:3], x[:3])
    with pytest.raises(ValueError, match="keypoints1"):
        grow_planes(x, x, mode="matching", keypoints1=None, keypoints2=x)
    with pytest.raises(ValueError, match="K1 and K2"):
        grow_planes(x, x, K1=np.eye(3))
    with pytest.raises(ValueError, match="sigma"):
        grow_planes(x, x, sigma=0)


@pytest.mark.slow
def test_grouping_with_segment_matches(corridor):
    """Segments whose endpoints slide along their lines join the plane they lie on."""
    rng = np.random.default_rng(5)
    p = corridor
    x1 = p.x1 + rng.normal(0, 0.3, p.x1.shape)
    x2 = p.x2 + rng.normal(0, 0.3, p.x2.shape)
    s1, s2, truth = [], [], []
    for lab in (1, 2, 3):
        idx = np.flatnonzero(p.labels == lab)
        for _ in range(8):
            i, j = rng.choice(idx, 2, replace=False)
            a, b = p.x2[i], p.x2[j]
            s1.append(np.r_[p.x1[i], p.x1[j]])
            s2.append(np.r_[a + 0.2 * (b - a), a + 0.9 * (b - a)])
            truth.append(lab)
    s1, s2 = np.array(s1), np.array(s2)
    bad = np.r_[rng.uniform(0, 640, (6, 2)), rng.uniform(0, 480, (6, 2))].reshape(6, 4)
    s1, s2, truth = np.r_[s1, bad], np.r_[s2, bad[::-1]], np.r_[truth, np.zeros(6, int)]
    g = grow_planes(x1, x2, lines1=s1, lines2=s2, sigma=0.3, rng=0, min_support=15)
    # map found planes to true ones through the points, then check the segments
    mapping = {}
    for pl in g.planes:
        lab, cnt = np.unique(p.labels[pl.members], return_counts=True)
        mapping[pl.label] = lab[np.argmax(cnt)]
    found = np.array([mapping.get(k, 0) for k in g.line_labels])
    assert np.mean(found[:24] == truth[:24]) > 0.8
    assert np.all(found[24:] == 0)
    assert any(e.data.get("kind") == "segment" for e in g.events if e.kind == "accept")
    assert np.array_equal(g.replay(len(g.events))["line_labels"], g.line_labels)


def test_matching_mode_with_detected_segments_and_line_point_matches(corridor, matched):
    """Detected, unmatched segments matched plane by plane; measured precision 0.79 (0.58
    without a geometric model, tests/test_matching_api.py); each segment match gives two
    point matches through the epipolar lines of the common motion."""
    from explorer.matching import planar_truth
    from explorer.matching.evaluate import score_segment_matches, segment_homographies
    from explorer.matching.result import SegmentMatches

    p = corridor
    g, _, _, sg1, sg2 = matched
    sm = g.info["segment_matches"]
    l1, l2 = p.load_label_maps()
    Hs = p.plane_homographies()
    s = score_segment_matches(
        SegmentMatches(sg1[sm[:, 0]], sg2[sm[:, 1]], np.ones(len(sm)), "grow"), segment_homographies(l1, l2, Hs)
    )
    assert s.precision > 0.7 and s.n_correct > 100
    assert sum(len(pl.segment_members) for pl in g.planes) == len(sm)
    x1, x2 = g.info["line_point_matches"]
    assert len(x1) == 2 * len(sm)
    t2, ok = planar_truth(l1, l2, Hs)(x1)
    assert np.median(np.linalg.norm(t2[ok] - x2[ok], axis=1)) < 3.0  # measured 1.8 px: LSD endpoints are not corners


def test_a_prior_from_physical_parameters_guides_the_first_plane(corridor):
    """Section 9.1: a prior on the floor's A from (R, t, n, d) with the vertical-axis
    covariance; the first plane found is then the floor."""
    from explorer.kalman.homography import prior_from_motion, vertical_axis_covariance

    p = corridor
    floor = next(pl for pl in p.reference["planes"] if pl["label"] == 1)
    prior = prior_from_motion(
        p.reference["R"],
        p.reference["t"],
        floor["n"],
        floor["d"],
        vertical_axis_covariance(1e-6, 1e-2, vertical=(0, 1, 0)),
        np.eye(3) * 1e-4,
        np.eye(3) * 1e-4,
        K=p.K1,
    )
    rng = np.random.default_rng(8)
    x1 = p.x1 + rng.normal(0, 0.3, p.x1.shape)
    x2 = p.x2 + rng.normal(0, 0.3, p.x2.shape)
    runs = {
        k: grow_planes(
            x1, x2, sigma=0.3, rng=0, min_support=15, prior=pr, max_planes=1, hypotheses=20, grouping="greedy"
        )
        for k, pr in (("without", None), ("with", prior))
    }
    share = {k: np.mean(p.labels[g.planes[0].members] == 1) for k, g in runs.items()}
    # measured: without the prior the first plane found is the right wall (5 % floor); with it, 85 % floor
    assert share["with"] > 0.75 and share["with"] > share["without"] + 0.5


@pytest.mark.slow
def test_plane_homography_covariance_in_pixels_matches_sampling():
    """Plane.H_cov propagates the Kalman state's covariance to the unit-norm pixel H: compare
    with the empirical covariance of pixel_H over samples of the state."""
    from explorer.planar.growing import _Frames

    rng = np.random.default_rng(5)
    pts1 = rng.uniform(0, 640, (50, 2))
    pts2 = pts1 * 0.9 + 30 + rng.normal(0, 1, (50, 2))
    frames = _Frames(pts1, pts2, 1.0)
    a = np.array([0.95, 0.02, 0.01, -0.01, 0.9, 0.03, 0.001, -0.002])
    L = rng.normal(0, 1e-3, (8, 8))
    S = L @ L.T
    C = frames.pixel_H_cov(a, S)
    samples = np.array([frames.pixel_H(s).ravel() for s in rng.multivariate_normal(a, S, 20000)])
    E = np.cov(samples.T)
    assert np.abs(E - C).max() < 0.05 * np.abs(C).max()
    h = frames.pixel_H(a).ravel()
    assert np.linalg.norm(C @ h) < 1e-9 * np.linalg.norm(C)  # unit norm: no variance along H itself
    assert frames.plane(1, a, np.linalg.inv(S), np.arange(3)).H_cov.shape == (9, 9)


@pytest.mark.slow
def test_recorded_pass_states_give_the_filters_own_gates_in_pixels():
    """grow_planes(record=True) keeps the Kalman state at the start of each pass in pixels
    (H_start, H_cov_start); eq. 28 evaluated with it in pixels (growth_view.mahalanobis_pixels)
    reproduces the distance the filter recorded for the first candidate it accepted in the pass
    whenever that one was gated by the starting state (the pass's first chunk)."""
    from explorer.planar.growth_view import gate_polygons, mahalanobis_pixels

    p = explorer.load_pair("unihouse")
    g = explorer.grow_planes(p.x1, p.x2, sigma=1.0, rng=0, record=True, grouping="greedy")
    rel, start = [], 0
    for k, e in enumerate(g.events):
        if e.kind == "hypothesis":
            start = k + 1
        if e.kind != "pass":
            continue
        acc = [a for a in g.events[start:k] if a.kind == "accept" and a.data["index"] < len(p.x1)]
        start = k + 1
        assert e.data["H_start"].shape == (3, 3) and e.data["H_cov_start"].shape == (9, 9)
        if acc:
            i, d = acc[0].data["index"], acc[0].data["distance"]
            ours = mahalanobis_pixels(e.data["H_start"], p.x1[[i]], p.x2[[i]], 1.0, e.data["H_cov_start"])[0]
            rel.append(abs(ours - d) / max(d, 1e-12))
    rel = np.array(rel)
    assert len(rel) > 50 and np.median(rel) < 1e-5 and (rel < 1e-5).mean() > 0.4
    e = next(e for e in g.events if e.kind == "pass")
    wide = gate_polygons(e.data["H_start"], p.x1[:5], 1.0, 9.21, H_cov=e.data["H_cov_start"])
    narrow = gate_polygons(e.data["H_start"], p.x1[:5], 1.0, 9.21)
    spread = lambda q: np.ptp(q, axis=1).max(axis=1)  # noqa: E731
    assert np.all(spread(wide) >= spread(narrow) - 1e-9)  # the state's uncertainty only widens the gate
