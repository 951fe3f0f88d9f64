"""The other camera paths (a projective basis, A.2.2; a plane, F&L sections 4-6), point
covariances, plane patches, and the one-call pipeline."""

import numpy as np
import pytest
from space_homography import fit_space_homography

import explorer
from explorer.pipeline import reconstruct_pair
from explorer.planar.decomposition import compose_pixel_homography
from explorer.reconstruction.cameras import cameras_from_basis, pentagon
from explorer.reconstruction.model import plane_patches, reconstruct
from explorer.reconstruction.plane_cameras import cameras_from_plane
from explorer.reconstruction.triangulation import fundamental_from_cameras, triangulate
from explorer.reconstruction.uncertainty import ellipsoid_axes, point_covariances
from explorer.synthetic import random_scene

BASIS = np.c_[np.eye(4), np.ones(4)].T  # (5, 4): (1,0,0,0) ... (1,1,1,1)


def _project(P, X):
    h = X @ P.T
    return h[:, :2] / h[:, 2:]


@pytest.mark.parametrize("seed", range(4))
def test_basis_cameras_keep_F_and_put_the_five_points_on_the_basis(seed):
    s = random_scene(50, rng=np.random.default_rng(seed))
    c = cameras_from_basis(s.F, image_size=s.image_size)
    assert c and c.kind == "projective"
    G = fundamental_from_cameras(c.P1, c.P2)
    G, F = G / np.linalg.norm(G), s.F / np.linalg.norm(s.F)
    assert min(np.abs(G - F).max(), np.abs(G + F).max()) < 1e-10
    m1, m2 = c.basis
    assert np.allclose(_project(c.P1, BASIS), m1, atol=1e-8) and np.allclose(_project(c.P2, BASIS), m2, atol=1e-8)
    assert np.abs(np.einsum("ij,jk,ik->i", np.c_[m2, np.ones(5)], s.F, np.c_[m1, np.ones(5)])).max() < 1e-10
    # the review: ten constraints on each camera leave one parameter -- ours lies in that pencil
    for P, m in ((c.P1, m1), (c.P2, m2)):
        rows = []
        for X, (u, w) in zip(BASIS, m, strict=True):
            rows += [np.r_[X, 0 * X, -u * X], np.r_[0 * X, X, -w * X]]
        sv = np.linalg.svd(np.array(rows), compute_uv=False)
        assert len(sv) == 10 and sv[-1] > 1e-9 * sv[0]  # rank 10 of 12 unknowns: a two-dimensional null space
        assert np.linalg.norm(np.array(rows) @ P.ravel()) < 1e-9 * np.linalg.norm(P)


def test_basis_reconstruction_is_the_truth_up_to_a_4x4(rng):
    s = random_scene(40, rng=rng)
    c = cameras_from_basis(s.F, image_size=s.image_size)
    r = reconstruct(s.F, s.x1_true, s.x2_true, cameras=c)
    assert r.valid.all() and np.abs(r.reprojection_errors).max() < 1e-6
    T = fit_space_homography(r.X, np.c_[s.X, np.ones(len(s.X))])
    Z = r.X @ T.T
    assert np.allclose(Z[:, :3] / Z[:, 3:], s.X, atol=1e-6 * np.abs(s.X).max())
    assert r.to_metric.shape == (4, 4)  # relates it to the canonical frame


def test_basis_failures_are_data_and_mistakes_raise(rng):
    s = random_scene(30, rng=rng)
    m1 = pentagon(s.image_size)
    H = compose_pixel_homography(s.R, s.t, np.array([0.0, 0.0, 1.0]), -5.0, s.K1, s.K2)
    on_plane = np.c_[m1, np.ones(5)] @ H.T  # five points of one space plane: coplanar
    f = cameras_from_basis(s.F, m1, on_plane[:, :2] / on_plane[:, 2:])
    assert not f and "coplanar" in f.reason
    e1 = np.linalg.svd(s.F)[2][-1]
    m1[0] = e1[:2] / e1[2]
    f = cameras_from_basis(s.F, m1)
    assert not f and "epipole" in f.reason
    with pytest.raises(ValueError, match="basis1"):
        cameras_from_basis(s.F, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="image_size"):
        cameras_from_basis(s.F, image_size=(0, 10))


@pytest.fixture(scope="module")
def corridor():
    return explorer.load_pair("synthetic_corridor")


def _plane(p, label):
    m = p.labels == label
    return p.plane_homographies()[label], p.x1[m], p.x2[m]


def test_plane_gives_the_motion_and_the_scale_with_a_second_plane(corridor):
    p = corridor
    H, a1, a2 = _plane(p, 1)
    alone = cameras_from_plane(H, p.K1, p.K2, a1, a2)
    assert not alone and "second plane" in alone.reason  # Proposition 4 leaves two
    m = cameras_from_plane(H, p.K1, p.K2, a1, a2, second=_plane(p, 3))
    assert m and m.choice is not None and len(m.pruning.verdicts) == 8
    R, t = p.reference["R"], p.reference["t"]
    d1 = abs(next(q["d"] for q in p.reference["planes"] if q["label"] == 1))
    assert np.allclose(m.cameras.R, R, atol=1e-9) and np.allclose(m.cameras.t, t / d1, atol=1e-9)
    r = reconstruct(m.F, p.x1, p.x2, cameras=m.cameras)
    X_true = triangulate(
        p.K1 @ np.eye(3, 4), p.K2 @ np.c_[R, t], p.x1, p.x2, "linear_eigen"
    ).points  # the scene in its own units
    assert np.allclose(r.points, X_true / d1, atol=1e-7)  # the plane fixes the scale: floor at distance 1


def test_plane_of_a_pure_rotation_gives_no_structure(corridor):
    p = corridor
    R = p.reference["R"]
    H = p.K2 @ R @ np.linalg.inv(p.K1)
    x2 = np.c_[p.x1, np.ones(len(p.x1))] @ H.T
    f = cameras_from_plane(H, p.K1, p.K2, p.x1[:20], x2[:20, :2] / x2[:20, 2:])
    assert not f and "rotation" in f.reason


def test_point_covariances_match_monte_carlo(rng):
    s = random_scene(1, rng=rng)
    P1, P2 = s.K1 @ np.eye(3, 4), s.K2 @ np.c_[s.R, s.t]
    sigma, n = 0.5, 4000
    x1 = s.x1_true + rng.normal(0, sigma, (n, 2))
    x2 = s.x2_true + rng.normal(0, sigma, (n, 2))
    X = triangulate(P1, P2, x1, x2, "optimal").points
    empirical = np.cov(X.T)
    predicted = point_covariances(P1, P2, s.X, sigma)[0]
    # the covariance of an n-sample estimate: relative error ~ sqrt(2 / n) = 2 %; allow 4 sigma
    w, V = np.linalg.eigh(predicted)
    ratio = np.diag(V.T @ empirical @ V) / w
    assert np.all(np.abs(ratio - 1) < 0.12), ratio
    lengths, dirs = ellipsoid_axes(predicted[None], confidence=0.95)
    assert np.allclose(np.sort(lengths[0]), np.sort(2.7955 * np.sqrt(w)), rtol=1e-3)


def test_point_covariances_flag_degenerate_points_with_inf(rng):
    s = random_scene(3, rng=rng)
    P1, P2 = s.K1 @ np.eye(3, 4), s.K2 @ np.c_[s.R, s.t]
    c = point_covariances(P1, P2, s.X, 1.0, valid=np.array([True, False, True]))
    assert np.isinf(c[1]).all() and np.isfinite(c[[0, 2]]).all() and not np.isnan(c).any()
    with pytest.raises(ValueError, match="sigma"):
        point_covariances(P1, P2, s.X, -1.0)
    with pytest.raises(ValueError, match="points"):
        point_covariances(P1, P2, s.X[:, :2], 1.0)


def test_plane_patches_of_exact_planes(corridor):
    p = corridor
    r = reconstruct(p.reference["F"], p.x1, p.x2, K1=p.K1, K2=p.K2)
    d_scale = np.linalg.norm(p.reference["t"])  # the reconstruction has |t| = 1
    labels = p.labels.copy()
    labels[np.flatnonzero(labels == 1)[0]] = 2  # one floor point mislabelled as left wall
    patches = {q.label: q for q in plane_patches(r.points, labels, valid=r.valid)}
    assert sorted(patches) == [1, 2, 3, 4, 5]
    for q in p.reference["planes"]:
        patch = patches[q["label"]]
        n = np.asarray(q["n"]) * -np.sign(q["d"])  # towards camera 1: offset < 0
        assert np.allclose(patch.normal, n, atol=1e-6)
        assert patch.offset == pytest.approx(-abs(q["d"]) / d_scale, rel=1e-6)
        assert patch.rms < 1e-6 * abs(patch.offset)  # the mislabelled point is dropped by the refit
        rel = patch.polygon - patch.polygon.mean(axis=0)
        area = 0.5 * np.cross(rel, np.roll(rel, -1, axis=0)).sum(axis=0) @ patch.normal
        assert area > 0  # counter-clockwise seen from the normal's side
        assert np.allclose(patch.polygon @ patch.normal, patch.offset, atol=1e-6)
    with pytest.raises(ValueError, match="labels"):
        plane_patches(r.points, labels[:-1])


@pytest.mark.slow
def test_pipeline_metric_with_planes_and_progress():
    seen = []
    r = reconstruct_pair("synthetic_corridor", progress=lambda d, t: seen.append((d, t)))
    p = explorer.load_pair("synthetic_corridor")
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert r.cameras.kind == "metric" and np.allclose(r.cameras.R, p.reference["R"], atol=1e-6)
    assert r.valid.all() and np.isfinite(r.covariances).all() and len(r.planes) >= 3
    assert r.image_sizes == tuple(tuple(s) for s in p.image_sizes) and len(r.image_paths) == 2
    assert r.colors.any()  # sampled from the rendered image
    assert r.F_cov.shape == (9, 9) and r.motion_cov.shape == (6, 6) and np.isfinite(r.motion_cov).all()
    assert all(q.H_cov.shape == (9, 9) for q in r.planes)


def test_pipeline_projective_pair_and_cancel():
    r = reconstruct_pair("corridor", planes=False)
    assert r.cameras.kind == "projective" and r.valid.all() and r.to_metric is None
    f = reconstruct_pair("corridor", planes=False, cancel=lambda: True)
    assert not f and "cancelled" in f.reason


@pytest.mark.slow
def test_motion_covariance_matches_sampling_of_F(rng):
    """R and t inherit F's uncertainty: the propagated (6, 6) covariance against the spread of
    the motions of F drawn from N(F, F_cov)."""
    from explorer.reconstruction.cameras import metric_cameras
    from explorer.reconstruction.uncertainty import motion_covariance

    s = random_scene(150, rng=rng, noise=0.5)
    F = explorer.estimate_fundamental(s.x1, s.x2, "nonlinear").F
    cov = explorer.covariance_analytic(F, s.x1, s.x2).cov_F
    cams = metric_cameras(F, s.K1, s.K2, s.x1, s.x2)
    C = motion_covariance(F, cov, s.K1, s.K2, cams.R, cams.t)
    w, V = np.linalg.eigh(cov)
    draws = rng.normal(size=(3000, 9)) * np.sqrt(np.clip(w, 0, None)) @ V.T
    from explorer.geometry.rotations import rotation_vector
    from explorer.reconstruction.uncertainty import _nearest_motion

    samples = []
    for d in draws:
        E = s.K2.T @ (F + d.reshape(3, 3)) @ s.K1
        U, _, Vt = np.linalg.svd(E)
        R, t = _nearest_motion(U @ np.diag([1.0, 1.0, 0.0]) @ Vt, cams.R, cams.t)
        samples.append(np.r_[rotation_vector(cams.R.T @ R), t])
    emp = np.cov(np.array(samples).T)
    assert np.allclose(np.diag(emp), np.diag(C), rtol=0.2, atol=1e-3 * np.diag(C).max())
    assert np.linalg.norm(C[3:, 3:] @ cams.t) < 1e-4 * np.linalg.norm(C[3:, 3:])  # |t| = 1: none along t


@pytest.mark.slow
def test_pipeline_grows_planes_with_the_defaults_unless_a_sigma_is_forced():
    """reconstruct_matches grows the planes with grow_planes's defaults (the noise marginalised),
    not with a sigma of its own; ``plane_sigma`` forces one (and is checked)."""
    from explorer.pipeline import reconstruct_matches

    p = explorer.load_pair("synthetic_corridor")
    x1, x2 = p.tentative()
    est = explorer.estimate_fundamental(x1, x2, rng=0)
    keep = np.asarray(est.inliers, bool)
    for forced, opts in ((None, {}), (0.5, {"sigma": 0.5})):
        r = reconstruct_matches(x1, x2, est, K1=p.K1, K2=p.K2, plane_sigma=forced)
        g = explorer.grow_planes(x1[keep], x2[keep], K1=p.K1, K2=p.K2, rng=0, **opts)
        assert g.info["sigma_marginalised"] is (forced is None)
        assert r.source["plane_labels"] == g.labels.tolist()
    with pytest.raises(ValueError, match="plane_sigma"):
        reconstruct_matches(x1, x2, est, K1=p.K1, K2=p.K2, plane_sigma=-1.0)
