"""The loading and session actions of the app's controller, so that a user's work is never
lost (docs/app.md, "Sessions"):

- every edit is autosaved to the store folder of the loaded pair's identity (a bundled pair's
  name, or the content hash of its two images: :mod:`explorer.app.pair_source`), never to a
  file chosen with Open or Save as;
- loading a pair that has an autosave restores it (the status says so, with its time and
  counts); :meth:`SessionActions.start_empty` begins again as one undoable edit;
- the store keeps a rotating history of versions (:mod:`explorer.app.session_store`);
  whatever an action replaces (start empty, Open, restore a version) is kept as one first;
- Open makes a file the working session of *its* pair (loading that pair when it can be
  found) and never writes to the file; Save as writes a copy and refuses to replace a file
  unless asked to.

:class:`SessionActions` is a mixin of :class:`explorer.app.controller.Controller`: it uses the
controller's ``state``, ``store``, ``autosave``, ``max_size``, ``flush``, ``estimate``,
``_fail``, ``_say``, ``_notify`` and ``_on_revision``.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np

from explorer.app.pair_source import PairSource, candidates, open_pair, upload_pair
from explorer.app.session import SESSION_FORMAT, SESSION_VERSION, SessionError, read_session, write_session_copy
from explorer.app.session_store import local_time


def _to_uint8(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.uint8:
        return a
    return (a.astype(np.float64) / max(1.0, float(a.max())) * 255).round().astype(np.uint8)


def _file_pixels(x: np.ndarray, scale) -> np.ndarray:
    """Shown-image pixels back to pixels of the file (inverse of explorer.images.scale_points)."""
    s = np.tile(np.asarray(scale, float), x.shape[1] // 2)
    return (x + 0.5) / s - 0.5


def _shown_pixels(x: np.ndarray, scale) -> np.ndarray:
    s = np.tile(np.asarray(scale, float), x.shape[1] // 2)
    return (x + 0.5) * s - 0.5


def result_summary(result) -> dict | None:
    """A JSON-able summary of an estimate (F or H) or a failure."""
    if result is None:
        return None
    out = {"method": result.method, "success": bool(result), "elapsed": float(result.elapsed)}
    out["warnings"] = list(result.warnings)
    if not result:
        out["reason"] = result.reason
        return out
    out["rms"] = float(result.rms)
    out["n_inliers"] = int(result.n_inliers)
    out["iterations"] = int(result.iterations)
    if result.model_kind == "fundamental":
        e1, e2 = result.epipole_pixels
        out["F"] = result.F.tolist()
        out["epipoles"] = [[float(v) if np.isfinite(v) else str(v) for v in e] for e in (e1, e2)]
    else:
        out["H"] = result.H.tolist()
    return out


class _Loaded:
    """A pair ready to be shown: its source, the shown images and the pair in their pixels."""

    def __init__(self, src: PairSource, max_size: int):
        self.src = src
        self.ims = src.pair.load_images(max_size=max_size)
        self.scales = (tuple(self.ims[0].scale), tuple(self.ims[1].scale))
        self.shown = src.pair.scaled(self.scales) if self.scales != ((1.0, 1.0), (1.0, 1.0)) else src.pair
        self.pixels = tuple(_to_uint8(im.pixels) for im in self.ims)


class SessionActions:
    """Loading pairs, the autosave and its versions, Open and Save as (see the module docstring)."""

    source: PairSource | None = None

    # ---------------------------------------------------------------- loading
    def _try_load(self, load) -> tuple[_Loaded | None, str]:
        """(the pair ``load()`` gives, ready to show, "") or (None, why it cannot be loaded)."""
        try:
            return _Loaded(load(), self.max_size), ""
        except (ValueError, OSError) as exc:
            return None, str(exc)
        except Exception as exc:  # noqa: BLE001
            # a malformed manifest or image file can raise from deep in json, numpy or PIL's
            # decoders (KeyError, OverflowError, RecursionError, DecompressionBombError ...):
            # only around reading files, an action reports what it got and never raises
            return None, f"{type(exc).__name__}: {exc}"

    def load_pair(self, name_or_paths="corridor", *, with_matches: bool = True, restore: bool = True) -> bool:
        """Load a bundled pair by name, a pair folder, two image files (path1, path2) (an
        own pair's images are copied into the store), or an own pair of the store by its
        identity (``controller.source.identity``, "sha256-..."). When the pair has an autosave and
        ``restore`` (and autosave is on), it is restored: the status says so, with its time
        and counts. Otherwise its own matches, unless ``with_matches=False``. False (and a
        status) on failure; never raises."""
        self.flush()  # the previous pair's pending autosave goes to that pair, now
        record = self._stored_record(name_or_paths)
        if record is not None:
            loaded, why = self._pair_of(record), f"the images of {record['name']!r} are no longer in the store"
        else:
            loaded, why = self._try_load(lambda: open_pair(name_or_paths, self.store))
        if loaded is None:
            self.state.status = why
            return False
        self._show(loaded, with_matches=with_matches, restore=restore)
        return True

    def _stored_record(self, spec) -> dict | None:
        """The pair record of an own pair's autosave when ``spec`` is its identity."""
        if not isinstance(spec, str) or not spec.startswith("sha256-"):
            return None
        try:
            content = self.store.read_current(spec)
        except ValueError:  # not an identity, or an unreadable autosave (SessionError)
            return None
        return None if content is None else content.pair

    def load_upload(self, files) -> bool:
        """Load the pair of two uploaded images, ``files`` two (file name, bytes): they are
        kept in the store, the pair is named after them and its autosave restored."""
        self.flush()
        loaded, why = self._try_load(lambda: upload_pair(list(files), self.store))
        if loaded is None:
            self.state.status = why
            return False
        self._show(loaded)
        return True

    def _autosave_of(self, identity: str):
        """(the pair's autosave or None, a note for the status when it could not be read)."""
        try:
            return self.store.read_current(identity), ""
        except SessionError as exc:
            try:
                aside = self.store.set_aside(identity)
            except OSError as err:
                return None, f"; its autosave cannot be read ({exc}) nor moved aside ({err})"
            return None, f"; its autosave could not be read ({exc}): it is kept as {aside}"

    def _show(self, loaded: _Loaded, *, with_matches: bool = True, restore: bool = True) -> None:
        src, shown, st = loaded.src, loaded.shown, self.state
        saved, note = self._autosave_of(src.identity) if restore and self.autosave else (None, "")
        self.pair, self.source = shown, src
        st.unobserve(self._on_revision, "revision")
        try:
            with st.hold_trait_notifications():
                st.pair_name = src.name
                st.image1, st.image2 = loaded.pixels
                st.image_sizes = (loaded.ims[0].size, loaded.ims[1].size)
                st.scales = loaded.scales
                st.K1, st.K2 = shown.K1, shown.K2
                empty = (np.zeros((0, 2)), np.zeros((0, 2)))
                st.x1, st.x2 = (shown.x1, shown.x2) if with_matches else empty
                st.s1 = st.s2 = np.zeros((0, 4))
                if saved is not None:
                    for k, v in self._values(saved).items():
                        setattr(st, k, v)
                    self.matcher, self.matcher_options = saved.matcher, dict(saved.matcher_options)
                st.pending = st.pending_segment = st.selection = st.hover = None
                st.result = None
            st.reset_history()
            self.estimation.forget()
            self.estimate(force=True)
            st.revision += 1
            self._notify()
        finally:
            st.observe(self._on_revision, "revision")
        self._versions_changed()
        if saved is not None:
            when = local_time(self.store.current_path(src.identity).stat().st_mtime)
            st.status = (
                f"restored autosave of {src.name} from {when}: {saved.counts} (Start empty to begin "
                "again; earlier versions: the version list, Restore)"
            )
            return
        (w1, h1), (w2, h2) = st.image_sizes
        st.status = f"loaded {src.name}: {w1} x {h1} and {w2} x {h2} px, {st.n_matches} matches{note}"

    # ------------------------------------------------- replacing the session
    def _values(self, content) -> dict:
        """The editable traits of a session's content, in the shown images' pixels."""
        sc1, sc2 = self.state.scales
        return {
            "x1": _shown_pixels(content.x1, sc1),
            "x2": _shown_pixels(content.x2, sc2),
            "s1": _shown_pixels(content.s1, sc1),
            "s2": _shown_pixels(content.s2, sc2),
            "model": content.model,
            "method": content.method,
            "options": dict(content.options),
        }

    def _replace(self, values: dict, reason: str, said: str) -> bool:
        """One undoable edit to ``values``, the session it replaces kept first as a version
        (``reason``); False (and nothing changed) when that version cannot be written."""
        st = self.state
        if self.autosave:
            try:
                self.store.add_version(self.source.identity, self.session_dict(), reason)
            except OSError as exc:
                st.status = f"nothing was changed: cannot keep the current session as a version ({exc})"
                return False
            self._versions_changed()
        st.edit(**values, pending=None, pending_segment=None, selection=None)
        self._say(said)
        return True

    def start_empty(self, *, with_pair_matches: bool = False) -> bool:
        """Begin again on the loaded pair: no matches (or the pair's own ones with
        ``with_pair_matches``) and no segments, as one undoable edit; the session it
        replaces stays as a version (see :meth:`session_versions`)."""
        if self.source is None:
            self.state.status = "no pair loaded"
            return False
        self.flush()
        x1, x2 = (self.pair.x1, self.pair.x2) if with_pair_matches else (np.zeros((0, 2)), np.zeros((0, 2)))
        what = f"the pair's {len(x1)} matches" if with_pair_matches else "an empty session"
        empty = np.zeros((0, 4))
        kept = "kept as a version, " if self.autosave else ""
        return self._replace(
            {"x1": x1, "x2": x2, "s1": empty, "s2": empty},
            "before-start-empty",
            f"started from {what} (the previous session is {kept}Undo brings it back)",
        )

    def session_versions(self) -> list:
        """The loaded pair's versions, newest first (:class:`explorer.app.session_store.Version`:
        ``id``, ``saved_at``, ``n_matches``, ``n_segments``, ``reason``, ``label``)."""
        if self.source is None or not self.autosave:
            return []
        return self.store.versions(self.source.identity)

    def restore_version(self, version_id: str) -> bool:
        """Make a version the working session (one undoable edit; the session it replaces
        is kept as a version first). False and a status when it cannot be read."""
        if self.source is None:
            self.state.status = "no pair loaded"
            return False
        self.flush()
        try:
            content = self.store.read_version(self.source.identity, str(version_id))
        except SessionError as exc:
            self.state.status = str(exc)
            return False
        label = next((v.label for v in self.session_versions() if v.id == version_id), version_id)
        return self._replace(self._values(content), "before-restore", f"restored the version of {label}")

    def on_versions(self, callback) -> None:
        """Call ``callback()`` when the loaded pair's list of versions may have changed."""
        self._version_listeners.append(callback)

    def _versions_changed(self) -> None:
        for cb in list(self._version_listeners):
            cb()

    # -------------------------------------------------------------- open, save
    def _is_loaded(self, record: dict) -> bool:
        if self.source is None:
            return False
        if "identity" in record:
            return record["identity"] == self.source.identity
        return record["name"] == self.source.name  # a version 1 file: by its pair's name

    def _is_autosave_file(self, path: Path, record: dict) -> bool:
        """Whether ``path`` is the store's own autosave of the pair (opening it restores it)."""
        ident = record.get("identity")
        if ident is None or not self.autosave:
            return False
        try:
            return Path(path).resolve() == self.store.current_path(ident).resolve()
        except (OSError, ValueError):
            return False

    def _pair_of(self, record: dict) -> _Loaded | None:
        """The pair of a session's record, found (bundled, its folder, its stored images)."""
        for spec, name in candidates(record, self.store.root / "images"):
            loaded, _why = self._try_load(lambda s=spec, n=name: open_pair(s, self.store, name=n))
            if loaded is not None and record.get("identity", loaded.src.identity) == loaded.src.identity:
                return loaded
        return None

    def open_session(self, path=None) -> bool:
        """Open a session file as the working session of its pair (one undoable edit; the
        session it replaces is kept as a version): that pair is loaded first when it is not
        (found by name, folder or stored images; else the status says so). The file itself
        is never written; the autosave stays the pair's own. A bad file changes nothing."""
        path = Path(path) if path not in (None, "") else self.session_path
        if path is None:
            self.state.status = "Open: type the path of a session file"
            return False
        self.flush()
        try:
            content = read_session(path)
        except SessionError as exc:
            self.state.status = str(exc)
            return False
        record = content.pair
        if self._is_autosave_file(path, record):
            return self.load_pair(record["identity"])  # a bundled pair's identity is its name
        if not self._is_loaded(record):
            loaded = self._pair_of(record)
            if loaded is None:
                self.state.status = (
                    f"session {path} is of pair {record['name']!r}, which is not loaded and cannot be found "
                    "(no bundled pair, folder or stored images of it): load that pair first, then Open; "
                    "nothing was changed"
                )
                return False
            self._show(loaded)
        done = self._replace(
            self._values(content),
            "before-open",
            f"opened session {path}: {content.counts} (the working session of {self.source.name}; "
            "the file itself is left as it is)",
        )
        if done:
            self.matcher, self.matcher_options = content.matcher, dict(content.matcher_options)
        return done

    def open_session_from(self, path: str = "") -> bool:
        """Open ``path`` (the controller's ``session_path`` when empty): see :meth:`open_session`."""
        return self.open_session(str(path or "").strip() or None)

    def session_dict(self) -> dict:
        """The session as a JSON-able dict: the pair (name, identity, kind, folder, stored
        images), matches and segments in pixels of the image files, settings, result summary."""
        st = self.state
        s1, s2 = st.scales
        return {
            "format": SESSION_FORMAT,
            "version": SESSION_VERSION,
            "saved_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "pair": self.source.record() if self.source is not None else {"name": st.pair_name},
            "coordinates": "pixels of the image files, origin at the centre of the top-left pixel",
            "matches": {"x1": _file_pixels(st.x1, s1).tolist(), "x2": _file_pixels(st.x2, s2).tolist()},
            "segments": {"s1": _file_pixels(st.s1, s1).tolist(), "s2": _file_pixels(st.s2, s2).tolist()},
            "settings": {
                "model": st.model,
                "method": st.method,
                "options": st.options,
                "matcher": self.matcher,
                "matcher_options": self.matcher_options,
            },
            "result": result_summary(st.result),
        }

    def autosave_path(self) -> Path | None:
        """The loaded pair's autosave file (None when autosave is off or no pair is loaded)."""
        if self.source is None or not self.autosave:
            return None
        return self.store.current_path(self.source.identity)

    def save_session_as(self, path: str = "", *, overwrite: bool = False) -> Path | None:
        """Write a copy of the session to ``path`` (the controller's ``session_path`` when
        empty). An existing file is replaced only with ``overwrite=True`` (else the status
        says so and nothing is written); the autosave target does not change."""
        text = str(path or "").strip() or (str(self.session_path) if self.session_path else "")
        if self.source is None or not text:
            self.state.status = "Save as: load a pair and type a file path" + self._autosaved_note()
            return None
        p = Path(text).expanduser()
        self.flush()  # the autosave is as fresh as the copy
        try:
            write_session_copy(p, self.session_dict(), overwrite=overwrite)
        except FileExistsError:
            self.state.status = f"{p} exists: nothing was written (tick 'replace' to overwrite it)"
            return None
        except OSError as exc:
            self.state.status = f"cannot save the session to {p}: {exc}"
            return None
        self.state.status = f"session saved to {p} (a copy{self._autosaved_note(', ')})"
        return p

    def _autosaved_note(self, sep: str = "; ") -> str:
        where = self.autosave_path()
        return f"{sep}the work is autosaved to {where}" if where is not None else ""

    def save_session(self, path=None, *, overwrite: bool = False) -> Path | None:
        """With ``path``: :meth:`save_session_as`. Without: write the autosave now (its path,
        None when autosave is off or it cannot be written: the status says why)."""
        if path is not None:
            return self.save_session_as(str(path), overwrite=overwrite)
        return self._autosave()

    def _autosave(self) -> Path | None:
        where = self.autosave_path()
        if where is None:
            return None
        try:
            added = self.store.save(self.source.identity, self.session_dict())
        except OSError as exc:
            self.state.status = f"autosave failed, your work is not saved: cannot write {where}: {exc}"
            return None
        if added:
            self._versions_changed()
        return where
