"""Which pair the app shows and under which identity its session is autosaved.

A bundled pair (``sample_pairs/<name>``) is identified by its name. Any other pair, a folder
with a manifest or two image files (paths or an upload), by the content of its two images:
``sha256-<hex>`` of their SHA-256 digests, in order. Own pairs keep their images: they are
copied into the session store (content-addressed, :meth:`SessionStore.store_image`), the
session records those copies, so it reopens after the originals (or /tmp) are gone. Two
image files are named after the files ("IMG_1.jpg + IMG_2.jpg"), a folder after its manifest
(or the folder's name).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import explorer
from explorer.app.session_schema import IDENTITY_RE, MAX_NAME_CHARS
from explorer.manifest import read_limited
from explorer.pairs import SAMPLE_DIR, Pair

MAX_IMAGE_BYTES = 512 * 2**20
UNNAMED = "user pair"  # the name explorer.load_pair gives two image files


@dataclasses.dataclass
class PairSource:
    """A loaded pair and where it came from. ``identity``: the name of its folder in the
    store; ``kind``: "bundled", "folder" or "images"; ``name``: shown to the user;
    ``folder``: a pair folder; ``images``: the stored copies of an own pair's images;
    ``sources``: where they came from (paths, or the uploaded files' names)."""

    pair: Pair
    identity: str
    kind: str
    name: str
    folder: str | None = None
    images: tuple = ()
    sources: tuple = ()

    def __post_init__(self):
        self.name = str(self.name)[:MAX_NAME_CHARS] or "pair"  # what a session file may hold

    def record(self) -> dict:
        """The session file's ``pair`` object."""
        out = {"name": self.name, "identity": self.identity, "kind": self.kind}
        if self.folder is not None:
            out["folder"] = self.folder
        if self.images:
            out["images"] = list(self.images)
            out["sources"] = list(self.sources)
        return out


def _bundled_name(pair: Pair) -> str | None:
    if pair.folder is None:
        return None
    folder = Path(pair.folder).resolve()
    if folder.parent == SAMPLE_DIR.resolve() and folder.name in explorer.list_pairs():
        return folder.name if IDENTITY_RE.match(folder.name) else None  # else known by its images
    return None


def read_image_bytes(path) -> bytes:
    """The bytes of an image file, refusing (``ValueError``) what is not a regular file or is
    larger than :data:`MAX_IMAGE_BYTES` before reading it."""
    return read_limited(path, MAX_IMAGE_BYTES, "path")


def _keep(blobs, names, store) -> tuple[tuple, str]:
    """Copy the images into the store; (their stored paths, the pair's identity)."""
    digests = [hashlib.sha256(b).hexdigest() for b in blobs]
    paths = tuple(str(store.store_image(d, Path(n).suffix, b)) for d, n, b in zip(digests, names, blobs))
    return paths, "sha256-" + hashlib.sha256("\n".join(digests).encode()).hexdigest()


def _two_images(paths, store, name, sources) -> PairSource:
    paths = tuple(Path(p) for p in paths)
    blobs = [read_image_bytes(p) for p in paths]
    pair = explorer.load_pair(paths)  # decodes both: a clear error when one is not an image
    stored, identity = _keep(blobs, [p.name for p in paths], store)
    name = name or " + ".join(p.name for p in paths)
    pair = dataclasses.replace(pair, name=name, images=tuple(Path(p) for p in stored))
    sources = tuple(sources or map(str, paths))
    return _remembered(PairSource(pair, identity, "images", name, images=stored, sources=sources), store)


def _remembered(src: PairSource, store) -> PairSource:
    """``src``, its record written to the store: the pair picker lists it from now on."""
    store.remember_pair(src.identity, src.record())
    return src


def _known(identity: str, store) -> PairSource:
    """The own pair the store knows as ``identity`` (its pair record), from its stored images
    or, when they are gone, its originals."""
    record = store.pair_record(identity)
    if record is None or "name" not in record:
        raise ValueError(f"pair: no own pair {identity[:80]!r} in the store")
    why = "they are no longer in the store nor where they came from"
    for spec, name in candidates(record, store.root / "images"):
        try:
            return open_pair(spec, store, name=name)
        except (ValueError, OSError) as exc:
            why = str(exc)
    raise ValueError(f"pair: the images of {record['name']!r} cannot be opened: {why}")


def open_pair(spec, store, *, name: str | None = None, sources=None) -> PairSource:
    """Load ``spec`` (a bundled pair's name, a pair folder, two image paths, or an own pair's
    identity "sha256-...") with ``explorer.load_pair``; an own pair's images are copied into
    ``store`` (a :class:`~explorer.app.session_store.SessionStore`) and its record written
    there (the pair picker lists it). ``name``: the name to show instead of the files'.
    Raises ``ValueError`` or ``OSError``."""
    if isinstance(spec, (list, tuple)):
        if len(spec) != 2:
            raise ValueError(f"name_or_paths: give two image paths, got {len(spec)}")
        return _two_images(spec, store, name, sources)
    if isinstance(spec, str) and spec.startswith("sha256-"):
        return _known(spec, store)
    pair = explorer.load_pair(spec)
    bundled = _bundled_name(pair)
    if bundled is not None:
        return PairSource(pair, bundled, "bundled", pair.name)
    blobs = [read_image_bytes(p) for p in pair.images]
    stored, identity = _keep(blobs, [Path(p).name for p in pair.images], store)
    name = name or pair.name
    src = PairSource(
        dataclasses.replace(pair, name=name),
        identity,
        "folder",
        name,
        folder=str(pair.folder),
        images=stored,
        sources=tuple(str(p) for p in pair.images),
    )
    return _remembered(src, store)


def upload_pair(files, store) -> PairSource:
    """An uploaded pair: ``files`` two (file name, bytes); the bytes go straight into the
    store (removed again when they turn out not to be images)."""
    if len(files) != 2:
        raise ValueError(f"upload two images at once (got {len(files)})")
    names = [Path(str(n)).name or f"image{k + 1}" for k, (n, _b) in enumerate(files)]
    blobs = [bytes(b) for _n, b in files]
    if any(len(b) > MAX_IMAGE_BYTES for b in blobs):
        raise ValueError(f"upload: an image of more than {MAX_IMAGE_BYTES} bytes")
    existed = [any((store.root / "images").glob(hashlib.sha256(b).hexdigest() + "*")) for b in blobs]
    stored, _identity = _keep(blobs, names, store)
    try:
        return _two_images(stored, store, " + ".join(names), names)
    except Exception:  # not images: drop the copies this upload made, then report as usual
        for path, was_there in zip(stored, existed):
            if not was_there:
                Path(path).unlink(missing_ok=True)
        raise


def candidates(record: dict, images_dir: Path) -> list[tuple]:
    """Where the pair of a session's ``pair`` record may be found, best first: (spec, name)
    for :func:`open_pair`. A version 1 record (no kind) tries its folder, a bundled pair of
    its name, then its image paths; a version 2 one its stored images, also under
    ``images_dir`` (the store's images: a store moved or copied elsewhere), then the
    originals."""
    kind, name = record.get("kind"), record["name"]
    shown = None if name == UNNAMED else name
    bundled = record.get("identity", name) if kind in (None, "bundled") else None
    folder = record.get("folder") if kind in (None, "folder") else None
    out = []
    if folder and (Path(folder) / "manifest.json").is_file():
        out.append((folder, None))
    if bundled in explorer.list_pairs():
        out.append((bundled, None))
    if kind != "bundled":
        stored = record.get("images") or ()
        moved = [str(Path(images_dir) / Path(p).name) for p in stored] if kind else ()
        for paths in (stored, moved, record.get("sources") or ()):
            if len(paths) == 2 and all(Path(p).is_file() for p in paths):
                out.append((tuple(paths), shown))
    return out
