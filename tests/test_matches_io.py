import os

import numpy as np
import pytest

from explorer.matches_io import load_matches, save_matches


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".json"])
def test_round_trip(tmp_path, rng, suffix):
    x1, x2 = rng.random((7, 2)) * 500, rng.random((7, 2)) * 500
    s1, s2 = rng.random((3, 4)) * 500, rng.random((3, 4)) * 500
    p = save_matches(
        tmp_path / f"m{suffix}",
        x1=x1,
        x2=x2,
        labels=np.arange(7),
        scores=[0.5] * 6 + [np.nan],
        s1=s1,
        s2=s2,
        segment_scores=[1, 2, 3],
        meta={"pair": "corridor", "by": "hand"},
    )
    d = load_matches(p)
    assert np.array_equal(d["x1"], x1) and np.array_equal(d["x2"], x2)
    assert np.array_equal(d["s1"], s1) and np.array_equal(d["s2"], s2)
    assert list(d["labels"]) == list(range(7)) and np.isnan(d["scores"][-1]) and d["scores"][0] == 0.5
    assert d["meta"] == {"pair": "corridor", "by": "hand"}


def test_points_only_and_segments_only(tmp_path, rng):
    d = load_matches(save_matches(tmp_path / "p.csv", x1=rng.random((2, 2)), x2=rng.random((2, 2))))
    assert "s1" not in d and d["x1"].shape == (2, 2)
    d = load_matches(save_matches(tmp_path / "s.json", s1=rng.random((2, 4)), s2=rng.random((2, 4))))
    assert "x1" not in d and d["s1"].shape == (2, 4)


def test_bad_input_and_files(tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        save_matches(tmp_path / "m.txt", x1=np.zeros((1, 2)), x2=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="same length"):
        save_matches(tmp_path / "m.csv", x1=np.zeros((2, 2)), x2=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="NaN"):
        save_matches(tmp_path / "m.csv", s1=np.full((1, 4), np.nan), s2=np.zeros((1, 4)))
    (tmp_path / "bad.csv").write_text("garbage\n1,2\n")
    with pytest.raises(ValueError, match="cannot read matches"):
        load_matches(tmp_path / "bad.csv")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="cannot read matches"):
        load_matches(tmp_path / "bad.json")


def test_a_failed_write_leaves_the_good_file(tmp_path, monkeypatch):
    p = save_matches(tmp_path / "m.npz", x1=np.ones((3, 2)), x2=np.ones((3, 2)))
    good = p.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        save_matches(p, x1=np.zeros((5, 2)), x2=np.zeros((5, 2)))
    assert p.read_bytes() == good
    assert [f.name for f in tmp_path.iterdir()] == ["m.npz"]  # no temporary file left behind
