import numpy as np
import pytest

from explorer.synthetic import random_scene


def f_error(F, G) -> float:
    """Frobenius distance of two unit-norm matrices up to sign."""
    A, B = F / np.linalg.norm(F), G / np.linalg.norm(G)
    return float(min(np.linalg.norm(A - B), np.linalg.norm(A + B)))


def true_line_rms(F, scene) -> float:
    """RMS distance of the noise-free points to the epipolar lines of F: the error of F
    itself, free of the noise of the observations."""
    from explorer.geometry.epipolar import rms, symmetric_residuals

    return rms(symmetric_residuals(F, scene.x1_true, scene.x2_true))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def scene(rng):
    return random_scene(200, rng=rng, noise=0.5)


@pytest.fixture
def exact_scene(rng):
    return random_scene(60, rng=rng, noise=0.0)


def _hypothesis_profiles():
    import os

    from hypothesis import settings

    # CI runs the same examples every time: a failure there is reproducible, never luck
    settings.register_profile("ci", derandomize=True, database=None)
    if os.environ.get("CI"):
        settings.load_profile("ci")


_hypothesis_profiles()
