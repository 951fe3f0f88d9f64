import subprocess
import sys

import numpy as np
import pytest

import explorer
from explorer.cli import main


def test_bundled_corridor_pair():
    assert "corridor" in explorer.list_pairs()
    p = explorer.load_pair("corridor")
    assert p.image_size == (512, 512) and all(f.is_file() for f in p.images)
    x1, x2 = p.matches(0)
    g1, g2 = p.matches(1)
    assert len(x1) == 93 and len(g1) == 13
    assert np.all((x1 >= 0) & (x1 < 512))


def test_load_pair_errors(tmp_path):
    with pytest.raises(ValueError, match="no pair"):
        explorer.load_pair("nowhere")
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="malformed"):
        explorer.load_pair(tmp_path)


def test_cli_estimate_scores_on_hand_annotated_matches(capsys):
    assert main(["estimate", "corridor", "--method", "lmeds"]) == 0
    out = capsys.readouterr().out
    assert "hand-annotated" in out and "epipoles" in out
    line = next(s for s in out.splitlines() if "hand-annotated" in s)
    assert float(line.split()[-2]) < 0.5  # LMedS on the corridor: ~0.2 px on the ground truth


def test_cli_all_methods_table(capsys):
    assert main(["estimate", "corridor", "--all"]) == 0
    out = capsys.readouterr().out
    for m in explorer.ALL_METHODS:
        assert m in out


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "explorer.cli", "pairs"], capture_output=True, text=True, check=True)
    assert "corridor" in out.stdout


def test_cli_uncertainty(capsys):
    assert main(["uncertainty", "corridor", "--method", "nonlinear", "--trials", "20"]) == 0
    out = capsys.readouterr().out
    assert "epipole 1" in out and "Monte Carlo over 20 trials" in out
