"""The worked examples in the public docstrings run and give what they show (issue 14):
the top-level calls each carry one, in numpy style, as scikit-image's ``measure.ransac``
does. Part of the fast loop (``pytest -m "not slow"``)."""

from __future__ import annotations

import doctest
import importlib

import pytest

import explorer

#: The modules whose docstring examples run here.
MODULES = [
    "explorer.fundamental",
    "explorer.pairs",
    "explorer.matches_io",
    "explorer.images",
    "explorer.planar.decomposition",
    "explorer.reconstruction.triangulation",
    "explorer.geometry.fundamental.estimate",
    "explorer.planar.homography",
    "explorer.planar.growing",
    "explorer.planar.growth_options",
    "explorer.pipeline_options",
    "explorer.matching.points",
    "explorer.export",
    "explorer.adapters.fundamental",
    "explorer.robust.ransac",
    "explorer.synthetic.scenes",
    "explorer.pipeline",
    "explorer.io",
    "explorer.manifest",
    "explorer.geometry.levenberg_marquardt",
    "explorer.export.ply",
    "explorer.export.colmap",
    "explorer.geometry.homogeneous",
    "explorer.geometry.homography_dlt",
    "explorer.matching.result",
    "explorer.reconstruction.cameras",
    "explorer.reconstruction.model",
    "explorer.reconstruction.uncertainty",
    "explorer.kalman.batch_filter",
    "explorer.kalman.batch_equations",
]
#: The top-level calls that must show a worked example.
WORKED = [
    "load_pair",
    "list_pairs",
    "epipolar_lines",
    "epipoles",
    "symmetric_residuals",
    "sampson_residuals",
    "save_matches",
    "load_image",
    "decompose_homography",
    "prune",
    "triangulate",
    "estimate_fundamental",
    "estimate_homography",
    "grow_planes",
]


def _examples(module):
    return [t for t in doctest.DocTestFinder().find(module) if t.examples]


@pytest.mark.parametrize("name", MODULES)
def test_the_examples_run(name):
    lines = []
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = _examples(importlib.import_module(name))
    assert tests, f"{name} has no examples"
    for t in tests:
        runner.run(t, out=lines.append)
    assert runner.failures == 0, "".join(lines)


@pytest.mark.parametrize("name", WORKED)
def test_the_top_level_calls_show_a_worked_example(name):
    doc = getattr(explorer, name).__doc__ or ""
    assert "Examples\n    --------" in doc and ">>> " in doc, f"explorer.{name} has no Examples section"
    assert "Parameters\n    ----------" in doc or name == "list_pairs", f"explorer.{name} has no Parameters section"
    module = importlib.import_module(getattr(explorer, name).__module__)
    assert module.__name__ in MODULES, f"the examples of explorer.{name} are not run by this file"
