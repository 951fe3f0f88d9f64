"""The guarantees of docs/reliability.md that had no test of their own (issue 10): the label,
``meta`` and pair-record caps, a failed autosave reported and the next one written, and the
command line's internal-error path (one line, exit 1, no traceback)."""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import explorer
from explorer import cli
from explorer.app.controller import Controller
from explorer.app.session_store import MAX_RECORD_BYTES, SessionStore
from explorer.manifest import MAX_LABEL
from explorer.matches_io import MAX_META_CHARS, load_matches
from explorer.pairs import read_matches

ROOT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ caps
def test_a_label_beyond_the_cap_is_refused_in_the_manifest_and_in_the_matches_file(tmp_path):
    folder = shutil.copytree(ROOT / "sample_pairs" / "corridor", tmp_path / "pair")
    man = json.loads((folder / "manifest.json").read_text())
    man["matches"]["labels"][str(MAX_LABEL + 1)] = {"meaning": "too large", "role": "tentative"}
    (folder / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ValueError, match="matches.labels"):
        explorer.load_pair(folder)

    rows = np.array([[10.0, 20.0, 1.0, 11.0, 21.0, 1.0, lab] for lab in (0, MAX_LABEL, MAX_LABEL + 1)])
    table = tmp_path / "pts.txt"
    np.savetxt(table, rows[:2])
    _, _, labels = read_matches(table, "x1 y1 1 x2 y2 1 label")
    assert labels.tolist() == [0, MAX_LABEL]  # the cap itself is a label
    np.savetxt(table, rows)
    with pytest.raises(ValueError, match=f"from 0 to {MAX_LABEL}"):
        read_matches(table, "x1 y1 1 x2 y2 1 label")


def test_a_meta_beyond_the_cap_is_refused_from_its_header(tmp_path):
    x = np.zeros((3, 2))
    path = tmp_path / "m.npz"
    np.savez(path, x1=x, x2=x, meta=np.array(json.dumps({"note": "a" * (MAX_META_CHARS - 20)})))
    assert load_matches(path)["meta"]["note"].startswith("aaa")
    np.savez(path, x1=x, x2=x, meta=np.array(json.dumps({"note": "a" * (MAX_META_CHARS + 1)})))
    with pytest.raises(ValueError, match="key 'meta'"):
        load_matches(path)


def test_a_pair_record_beyond_the_cap_is_skipped_and_the_others_listed(tmp_path):
    store = SessionStore(tmp_path / "store")
    good, big = tmp_path / "store" / ("sha256-" + "a" * 16), tmp_path / "store" / ("sha256-" + "b" * 16)
    for folder in (good, big):
        folder.mkdir(parents=True)
    (good / "pair.json").write_text(json.dumps({"name": "mine"}))
    (big / "pair.json").write_text(json.dumps({"name": "huge", "pad": "x" * MAX_RECORD_BYTES}))
    assert store.own_pairs() == [(good.name, "mine")]


# ------------------------------------------------------------------ a failed autosave
def test_a_failed_autosave_is_reported_and_the_next_edit_is_saved(tmp_path, monkeypatch):
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path / "store"))
    c = Controller()
    assert c.load_pair("corridor"), c.state.status
    c.clear_matches()
    real_save = c.store.save

    def full_disk(*_args, **_kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(c.store, "save", full_disk)
    c.add_match((10.0, 20.0), (11.0, 21.0))
    assert c.save_session() is None
    assert "autosave failed, your work is not saved" in c.state.status
    assert "No space left on device" in c.state.status

    monkeypatch.setattr(c.store, "save", real_save)
    c.add_match((30.0, 40.0), (31.0, 41.0))
    where = c.save_session()
    assert where is not None and where.is_file()
    saved = np.asarray(json.loads(where.read_text())["matches"]["x1"], float).reshape(-1, 2)
    assert saved.tolist() == [[10.0, 20.0], [30.0, 40.0]]  # the edit made while the disk was full is kept


# ------------------------------------------------------------------ the command line's last resort
def test_an_internal_error_is_one_line_and_exit_1_and_the_traceback_on_request(monkeypatch, capsys):
    def bug(_args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "_run", bug)
    monkeypatch.delenv("EXPLORER_TRACEBACK", raising=False)
    assert cli.main(["pairs"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.strip().splitlines() == [
        "explorer: error: internal error, ZeroDivisionError: a bug (EXPLORER_TRACEBACK=1 shows where)"
    ]
    monkeypatch.setenv("EXPLORER_TRACEBACK", "1")
    with pytest.raises(ZeroDivisionError):
        cli.main(["pairs"])
