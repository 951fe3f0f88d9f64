"""Property-based tests: random and hostile input never gives NaN, a crash, a hang or an
exception other than ValueError (OSError for a file the system cannot read).

The contract (docs/conventions.md, "Failures and errors"): every public function returns a
valid result -- finite numbers of the documented shapes; an estimate truthy with a finite
unit-norm model, or falsy with a non-empty reason -- or raises ValueError naming what is
wrong. pytest turns any RuntimeWarning into an error. Strategies and checks are shared in
tests/fuzz_strategies.py; CI runs them derandomized without a database (conftest.py).

A deeper search by hand: ``EXPLORER_FUZZ_SCALE=8 pytest tests/test_fuzz*.py`` (8 times the examples);
what it finds that the default budget misses becomes a fixed case next to its property.

Coverage: every public function and where it is fuzzed (``fuzz`` = tests/test_fuzz.py,
``planar``, ``recon``, ``io``, ``export``, ``matching`` = tests/test_fuzz_<name>.py).

============================================  ======================================================
explorer.estimate_fundamental, every method    fuzz: test_estimators_never_give_garbage,
  of FUNDAMENTAL_METHODS                         test_reprojection_never_gives_garbage,
                                                 test_robust_options_are_checked
explorer.estimate_fundamental, ANCHOR_METHODS  fuzz: test_anchors_keep_the_result_contract,
  (opencv_*, kornia_ransac)                      test_anchor_options_are_checked
symmetric_residuals, sampson_residuals,        fuzz: test_public_helpers_reject_or_answer
  epipolar_lines, epipolar_rms, epipoles,
  frobenius_difference
fundamental_distance                           fuzz: test_distance_is_finite_or_refuses
covariance_analytic, epipolar_band             fuzz: test_uncertainty_is_finite_wherever_F_is;
                                                 recon: test_epipolar_band_is_finite_or_refused
covariance_monte_carlo                         recon: test_monte_carlo_covariance_is_finite_or_refused,
                                                 test_monte_carlo_refuses_an_estimator_that_is_not_callable
estimate_homography, every method, points,     planar: test_homography_estimators_never_give_garbage,
  lines (M, 3) and segments (M, 4)               test_planar_entry_points_reject_or_answer
kalman.homography.kalman_homography            planar: test_kalman_homography_never_gives_garbage
kalman.homography.prior_from_motion,           planar: test_prior_from_motion_is_finite_or_refuses
  vertical_axis_covariance
kalman.homography.line_from_segment,           planar: test_kalman_helpers_reject_or_answer
  point_measurement, matrix_to_params,
  params_to_matrix, rotation_derivatives,
  homography_from_motion
decompose_homography, prune                    planar: test_decomposition_and_pruning_are_finite_at_any_scale
decompose_pixel_homography                     planar: test_pixel_decomposition_refuses_bad_intrinsics
planar.compose_homography,                     planar: test_compose_and_plane_motion_F_are_finite_or_refuse
  fundamental_from_plane_motion
planar.points_from_line_match                  planar: test_points_from_line_match_are_finite_or_none
planar.by_second_plane, by_third_view,         planar: test_section6_choices_are_reasoned
  by_known_angle
grow_planes, grouping mode (points, segments,  planar: test_grouping_on_hostile_matches
  K1/K2, record, prior)
grow_planes, matching mode (keypoints, seeds,  planar: test_matching_on_hostile_keypoints
  segments, K1/K2)
calibrate_from_grid (two and three views)      planar: test_grid_calibration_is_finite_or_a_failure
reconstruction.plane_cameras.cameras_from_     planar: test_cameras_from_plane_are_finite_or_a_failure
  plane
triangulate, every TRIANGULATION_METHODS       recon: test_triangulation_on_any_cameras,
                                                 test_triangulation_at_any_coordinate_scale,
                                                 test_triangulation_of_a_tiny_coordinate_on_identical_cameras
reconstruction.cameras_from_fundamental        recon: test_cameras_of_F_are_finite_or_refused
reconstruction.fundamental_from_cameras        recon: test_fundamental_of_any_cameras
reconstruction.motions_from_essential,         recon: test_motions_of_any_essential_matrix
  choose_motion
reconstruction.metric_cameras, metric_upgrade  recon: test_metric_cameras_refuse_bad_intrinsics
reconstruction.cameras.cameras_from_basis      fuzz: test_basis_cameras_are_finite_or_a_failure
  (F, both bases, image_size)
reconstruction.model.reconstruct               recon: test_reconstruct_is_finite_or_refused,
                                                 test_reconstruct_names_a_singular_K,
                                                 test_reconstruct_at_the_epipole_of_a_nearly_degenerate_F
pipeline.reconstruct_matches                   recon: test_reconstruct_matches_is_finite_or_a_failure,
                                                 test_reconstruction_entry_points_reject_or_answer
pipeline.reconstruct_pair                      io: test_load_pair_on_fuzzed_manifests (on each pair that
                                                 loads)
reconstruction.uncertainty.point_covariances,  fuzz: test_point_covariances_and_plane_patches_never_nan
  ellipsoid_axes; model.plane_patches
reconstruction.uncertainty.motion_covariance   recon: test_motion_covariance_is_finite_or_refused
save_matches, load_matches                     io: test_matches_round_trip_exactly_and_atomically,
                                                 test_load_matches_on_damaged_files,
                                                 test_load_matches_refuses_an_npz_of_an_unsupported_zip_version
load_pair (a folder), Pair.matches,            io: test_load_pair_on_fuzzed_manifests
  Pair.tentative_mask, Pair.load_images
load_pair (two image files)                    io: test_load_pair_of_two_image_files
load_image                                     io: test_load_image_on_any_file
list_pairs                                     not fuzzed: no input
app.session.parse_session, read_session        io: test_parse_session_on_fuzzed_json,
                                                 test_read_session_on_fuzzed_files
export(recon, path), every format of FORMATS   export: test_exports_of_hostile_reconstructions
export.matrices, export.ply_bytes              export: test_matrices_of_hostile_reconstructions_are_
                                                 finite_or_refused, test_ply_bytes_of_hostile_points
matching.match_points, each available matcher  matching: test_point_matchers_on_small_images,
                                                 test_kornia_sift_on_small_images (~5 s a call: 2 examples)
matching.detect_segments, match_segments       matching: test_segments_on_small_images
matching.segment_candidates                    matching: test_segment_candidates_of_any_segments
matching.segments_to_lines                     matching: test_segments_to_lines_are_unit_or_refused
matching.homography_truth, score_matches       matching: test_scores_against_a_homography
matching.planar_truth                          not fuzzed: label maps of a bundled pair, tested in
                                                 test_matching_api.py
matching.available_matchers                    not fuzzed: no input
view3d.*                                       not fuzzed: rendering (pyvista); its input is a
                                                 Reconstruction, fuzzed through the exports
============================================  ======================================================
"""

import numpy as np
import pytest
from fuzz_strategies import (
    assert_finite,
    check_fundamental,
    fuzz,
    hostile,
    matches,
    rank2_F,
    refuses,
)
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.geometry.fundamental.compare import fundamental_distance

FAST = [m for m in explorer.FUNDAMENTAL_METHODS if m not in ("reprojection",)]
ROBUST = ("ransac", "msac", "lo_ransac")
OPENCV = [m for m in explorer.ANCHOR_METHODS if m.startswith("opencv_")]


@pytest.mark.slow
@pytest.mark.parametrize("method", FAST)
@fuzz(25)
@given(data=matches())
def test_estimators_never_give_garbage(method, data):
    x1, x2 = data
    r = explorer.estimate_fundamental(x1, x2, method, rng=0, **({"n_samples": 30} if method == "lmeds" else {}))
    check_fundamental(r, len(x1))


@pytest.mark.slow
@fuzz(10)
@given(data=matches(n_max=15))
def test_reprojection_never_gives_garbage(data):
    check_fundamental(explorer.estimate_fundamental(*data, "reprojection"), len(data[0]))


@pytest.mark.parametrize("method", OPENCV)
@fuzz(30)
@given(data=matches())
def test_anchors_keep_the_result_contract(method, data):
    x1, x2 = data
    check_fundamental(explorer.estimate_fundamental(x1, x2, method, rng=0), len(x1))


@pytest.mark.slow
@fuzz(6)
@given(data=matches(n_max=25))
def test_kornia_ransac_keeps_the_result_contract(data):
    x1, x2 = data
    check_fundamental(explorer.estimate_fundamental(x1, x2, "kornia_ransac", rng=0), len(x1))


hostile_options = st.fixed_dictionaries(
    {},
    optional={
        "threshold": st.sampled_from([-1.0, 0.0, 0.5, 3.0, np.nan, np.inf, "1", True]),
        "confidence": st.sampled_from([-0.5, 0.0, 0.5, 0.99, 1.0, 2.0, np.nan]),
        "max_iter": st.sampled_from([-5, 0, 1, 50, 2.5, None]),
    },
)


def _good_option(name, value):
    """Whether the option's value is valid: threshold > 0, confidence in (0, 1), max_iter >= 1
    (real numbers, not booleans or text)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        return False
    if name == "max_iter":
        return isinstance(value, int) and value >= 1
    return value > 0 if name == "threshold" else 0 < value < 1


def _check_options(method, data, options):
    x1, x2 = data
    r = refuses(lambda: explorer.estimate_fundamental(x1, x2, method, rng=0, **options))
    if not all(_good_option(k, val) for k, val in options.items()):
        assert r is None, f"{method} accepted {options}"
    elif r is not None:
        check_fundamental(r, len(x1))


@pytest.mark.parametrize("method", explorer.ANCHOR_METHODS)
@fuzz(15)
@given(data=matches(n_max=20), options=hostile_options)
def test_anchor_options_are_checked(method, data, options):
    _check_options(method, data, options)


@pytest.mark.slow
@pytest.mark.parametrize("method", ROBUST)
@fuzz(15)
@given(data=matches(n_max=20), options=hostile_options)
def test_robust_options_are_checked(method, data, options):
    _check_options(method, data, options)


@fuzz(30)
@given(
    arrays(np.float64, (3, 3), elements=st.floats(-10, 10, allow_nan=False)),
    arrays(np.float64, (3, 3), elements=st.floats(-10, 10, allow_nan=False)),
)
def test_distance_is_finite_or_refuses(F1, F2):
    d = refuses(lambda: fundamental_distance(F1, F2, (100, 80), n_samples=200, rng=0))
    if d is not None:
        assert np.isfinite(d) and d >= 0


@fuzz(40)
@given(data=matches(n_min=9))
def test_uncertainty_is_finite_wherever_F_is(data):
    x1, x2 = data
    r = explorer.estimate_fundamental(x1, x2, "normalized")
    if not r:
        return
    c = explorer.covariance_analytic(r.F, x1, x2)
    assert np.all(np.isfinite(c.cov_F)) and np.all(np.isfinite(c.cov_params)) and np.isfinite(c.sigma)
    band = explorer.epipolar_band(r.F, c.cov_F, x1[0])
    up, lo = band.boundary((640, 480), 30)
    assert np.all(np.isfinite(up)) and np.all(np.isfinite(lo))


@fuzz(60)
@given(a=hostile, b=hostile)
def test_public_helpers_reject_or_answer(a, b):
    F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    calls = [
        lambda: explorer.symmetric_residuals(F, a, b),
        lambda: explorer.sampson_residuals(F, a, b),
        lambda: explorer.epipolar_lines(F, a),
        lambda: explorer.epipolar_rms(F, a, b),
        lambda: explorer.epipoles(a),
        lambda: explorer.frobenius_difference(a, F),
        lambda: explorer.estimate_fundamental(a, b, "normalized"),
        lambda: explorer.estimate_fundamental(a, b, "opencv_lmeds"),
        lambda: explorer.covariance_analytic(F, a, b),
    ]
    for call in calls:
        out = refuses(call)
        for arr in out if isinstance(out, tuple) else (out,):
            if isinstance(arr, np.ndarray):
                assert not np.any(np.isnan(arr))


basis_points = st.one_of(
    st.none(),
    arrays(np.float64, (5, 2), elements=st.floats(-1e3, 1e3)),
    arrays(np.float64, (5, 2), elements=st.sampled_from([0.0, 1.0, 1e8])),
)


@fuzz(60)
@given(F=rank2_F(), size=st.tuples(st.integers(2, 4000), st.integers(2, 4000)), b1=basis_points, b2=basis_points)
def test_basis_cameras_are_finite_or_a_failure(F, size, b1, b2):
    from explorer.reconstruction.cameras import cameras_from_basis

    c = refuses(lambda: cameras_from_basis(F, b1, b2, image_size=size))
    if c is None:
        return
    if c:
        assert_finite(c.P1, c.P2, *c.basis)
    else:
        assert c.reason


@fuzz(60)
@given(
    pts=arrays(np.float64, (12, 3), elements=st.floats(-1e3, 1e3, allow_nan=False)),
    sigma=st.floats(1e-3, 10),
    data=st.data(),
)
@pytest.mark.slow
def test_point_covariances_and_plane_patches_never_nan(pts, sigma, data):
    from explorer.reconstruction.model import plane_patches
    from explorer.reconstruction.uncertainty import ellipsoid_axes, point_covariances

    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    P1, P2 = K @ np.eye(3, 4), K @ np.c_[np.eye(3), [1.0, 0, 0]]
    C = point_covariances(P1, P2, pts, sigma)
    assert not np.isnan(C).any()
    lengths, dirs = ellipsoid_axes(C)
    assert not np.isnan(lengths).any() and not np.isnan(dirs).any()
    labels = np.asarray(data.draw(st.lists(st.integers(0, 3), min_size=12, max_size=12)))
    for q in plane_patches(pts, labels):
        assert np.isfinite(q.normal).all() and np.isfinite(q.polygon).all() and np.isfinite(q.offset)
        assert abs(np.linalg.norm(q.normal) - 1) < 1e-9
