"""The pair and session widgets of the edit panel: load a bundled pair or upload two images,
start empty (or from the pair's matches), restore a version, Save as and Open. They only
forward to the controller's actions (:mod:`explorer.app.session_actions`)."""

from __future__ import annotations

import ipywidgets as w

import explorer
from explorer.app.panels import button as _button
from explorer.app.panels import observe as _observe
from explorer.app.panels import with_class as _with_class


class SessionBox(w.VBox):
    """``.ex-pair`` + ``button.ex-load``, ``.ex-upload``, ``button.ex-start-empty``,
    ``button.ex-start-pair``, ``.ex-versions`` + ``button.ex-restore-version``,
    ``.ex-session-path``, ``.ex-overwrite``, ``button.ex-save``, ``button.ex-open``."""

    def __init__(self, controller):
        self.controller = c = controller
        st = c.state  # errors of the callbacks go to this app's log
        self.pairs = _with_class(w.Dropdown(options=self._pair_options(), description="pair"), "ex-pair")
        load = _button("Load pair", "ex-load", lambda: c.load_pair(self.pairs.value), state=st)
        self.upload = _with_class(w.FileUpload(accept="image/*", multiple=True, description="Two images"), "ex-upload")
        _observe(self.upload, self._uploaded, "value", "Upload", st)
        empty = _button("Start empty", "ex-start-empty", c.start_empty, "no matches nor segments (undoable)", state=st)
        own = _button(
            "Pair's matches",
            "ex-start-pair",
            lambda: c.start_empty(with_pair_matches=True),
            "start again from them",
            state=st,
        )
        self.versions = _with_class(w.Dropdown(options=[], description="version"), "ex-versions")
        self.restore = _button(
            "Restore", "ex-restore-version", self._restore, "make it the session (undoable)", state=st
        )
        self.path = _with_class(
            w.Text(
                description="file",
                placeholder="a session file to save a copy to or to open",
                layout=w.Layout(width="420px"),
            ),
            "ex-session-path",
        )
        self.overwrite = _with_class(
            w.Checkbox(description="replace", indent=False, layout=w.Layout(width="90px")), "ex-overwrite"
        )
        save = _button("Save as", "ex-save", self._save, "write a copy (the autosave goes on as before)", state=st)
        open_ = _button("Open", "ex-open", lambda: c.open_session_from(self.path.value), state=st)
        super().__init__(
            [
                w.HBox([self.pairs, load]),
                self.upload,
                w.HBox([empty, own]),
                w.HBox([self.versions, self.restore]),
                self.path,
                w.HBox([save, self.overwrite, open_]),
            ]
        )
        _with_class(self, "ex-session-box")
        if c.session_path is not None:
            self.path.value = str(c.session_path)
        c.on_versions(self._show_versions)
        _observe(c.state, self._show_pair, "pair_name", "Pair list", st)
        self._show_pair()
        self._show_versions()

    def _pair_options(self) -> list:
        """The bundled pairs, then the own pairs of the store (by identity)."""
        own = self.controller.store.own_pairs() if self.controller.autosave else []
        return [(n, n) for n in explorer.list_pairs()] + [(f"{name} (own)", ident) for ident, name in own]

    def _show_pair(self, _change=None):
        src = self.controller.source
        options = self._pair_options()
        if options != list(self.pairs.options):
            self.pairs.options = options
        if src is not None and src.identity in {v for _label, v in options}:
            self.pairs.value = src.identity  # a bundled pair's identity is its name

    def _show_versions(self):
        self._show_pair()  # an own pair joins the picker with its first autosave
        vs = self.controller.session_versions()
        self.versions.options = [(v.label, v.id) for v in vs]
        self.versions.value = vs[0].id if vs else None
        self.restore.disabled = not vs

    def _restore(self):
        if self.versions.value is not None:
            self.controller.restore_version(self.versions.value)

    def _save(self):
        if self.controller.save_session_as(self.path.value, overwrite=self.overwrite.value) is not None:
            self.overwrite.value = False  # each replacement is asked for again

    def _uploaded(self, change):
        files = [(f["name"], bytes(f["content"])) for f in change.new]
        if len(files) != 2:
            self.controller.state.status = f"upload two images at once (got {len(files)})"
            return
        self.controller.load_upload(files)
