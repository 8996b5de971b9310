"""The artifact store: learned parts keyed by the hashes of what they depend on.

An artifact is an ``.npz`` file in the user cache (:func:`ama_pin.core.resources.user_cache_dir`),
under a folder per kind and named by its key::

    <cache>/ik/<kinematics>.npz                          IK networks of an arm's kinematics
    <cache>/compensator/<arm>-<scenario>-<settings>.npz  compensator of (arm, scenario, settings)

An :class:`ArtifactKey` is the kind plus named hashes (full SHA-256 hex digests; the file name
shows their first 12 characters). The store writes one extra member into the archive,
``artifact_key`` (the key as JSON), and checks it on every read: a file whose key differs from
the one asked for is an error (:class:`~ama_pin.core.errors.WeightsMismatch`), never a reuse.
A different key is a different file, so nothing is silently overwritten; only an explicit
retraining (``ama train-ik``, ``ama train-comp``) replaces the artifact of the same key.
Every write is atomic (a temporary file in the same folder, then rename).

One format for every learned part, shipped or cached: the part's own arrays, its provenance as
JSON in the member ``meta_json`` (:data:`META_MEMBER`) and its key as JSON in ``artifact_key``
(:data:`KEY_MEMBER`), written by :meth:`ArtifactStore.save` (or :func:`write_key` for the
shipped files). One content hash for what a key is made of: :func:`sha256_of`.

Shipped parts (``ama_pin/data/*.npz``) are read-only package data, not in the store; they carry
their key like any stored part, and serve a run whose key is theirs.

Every learned part is found and trained by one policy, driven by its caller (nothing here calls
back up): :meth:`ArtifactStore.lookup` gives the shipped file that holds the key, else the
store's file, else None; on None the caller trains the part now (a one-line note first) and
stores it — or, when training was not allowed, raises
:class:`~ama_pin.core.errors.MissingLearnedPart` naming what trains it. The IK networks
(:func:`ama_pin.planning.ik.store.ik_networks`), the compensator
(:func:`ama_pin.experiment.compensators.ensure_compensator`), the tuned settings and the identified
models differ only in their keys and their training.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from ama_pin.core.errors import ConfigError, WeightsMismatch
from ama_pin.core.resources import user_cache_dir

__all__ = ["ArtifactKey", "ArtifactStore", "CacheEntry", "KEY_MEMBER", "META_MEMBER",
           "SHOWN_HASH_CHARS", "read_key", "save_learned", "write_key", "sha256_of",
           "file_sha256"]

KEY_MEMBER = "artifact_key"
"""Name of the archive member that holds the key (JSON)."""
META_MEMBER = "meta_json"
"""Name of the archive member that holds a learned part's provenance (JSON)."""

SHOWN_HASH_CHARS = 12
"""Characters of each hash in a file name (48 bits: no collision among a user's artifacts)."""


@dataclass(frozen=True)
class ArtifactKey:
    """What an artifact depends on: its kind and named hashes, in order.

    Attributes:
        kind: folder of the store ("ik", "compensator", …; letters, digits, ``-``, ``_``).
        hashes: (name, hex digest) pairs, e.g. ``(("kinematics", "289380ea…"),)``.
    """

    kind: str
    hashes: tuple[tuple[str, str], ...]

    def __post_init__(self):
        if not self.kind or not all(c.isalnum() or c in "-_" for c in self.kind):
            raise ValueError(f"artifact kind {self.kind!r}: letters, digits, '-', '_' only")
        for name, digest in self.hashes:
            if len(digest) < SHOWN_HASH_CHARS or any(c not in "0123456789abcdef" for c in digest):
                raise ValueError(f"artifact key {self.kind}.{name}: expected a hex digest, got "
                                 f"{digest!r}")

    @property
    def stem(self) -> str:
        """The file name without suffix: the shortened hashes joined by ``-``."""
        return "-".join(digest[:SHOWN_HASH_CHARS] for _, digest in self.hashes)

    def as_dict(self) -> dict:
        """The key as JSON-able data (stored in the archive)."""
        return {"kind": self.kind, "hashes": {name: digest for name, digest in self.hashes}}

    @classmethod
    def from_dict(cls, data: dict) -> "ArtifactKey":
        """The key of :meth:`as_dict`'s data (hash order as stored: JSON keeps it)."""
        return cls(str(data["kind"]), tuple((str(n), str(d)) for n, d in data["hashes"].items()))

    def describe(self) -> str:
        """One line for messages: ``ik kinematics 289380ea1b2c…``."""
        return f"{self.kind} " + ", ".join(f"{n} {d[:SHOWN_HASH_CHARS]}…" for n, d in self.hashes)


@dataclass(frozen=True)
class CacheEntry:
    """One file of the store (``ama cache list``).

    Attributes:
        kind: its folder.
        path: the file.
        size_bytes: its size [bytes].
        key: the key stored in it (None when unreadable).
    """

    kind: str
    path: Path
    size_bytes: int
    key: dict | None


class ArtifactStore:
    """Artifacts under ``root`` (default: the user cache, read when used, so ``$AMA_CACHE_DIR``
    set after import counts)."""

    def __init__(self, root: str | Path | None = None):
        self._root = Path(root) if root is not None else None

    @property
    def root(self) -> Path:
        """The store's folder (not created until something is saved)."""
        return self._root if self._root is not None else user_cache_dir()

    def path(self, key: ArtifactKey) -> Path:
        """Where the artifact of ``key`` lives (it may not exist)."""
        return self.root / key.kind / f"{key.stem}.npz"

    def find(self, key: ArtifactKey) -> Path | None:
        """The artifact file of ``key``, checked; None when there is none.

        Raises:
            WeightsMismatch: a file is there but holds another key or none (it is not reused).
        """
        return _checked(self.path(key), key)

    def lookup(self, key: ArtifactKey, shipped: Path | None = None) -> Path | None:
        """The file of the learned part of ``key``: ``shipped`` (the read-only package file that
        serves the key, as its kind's rule decided from the key it carries, or None) when there
        is one, else the store's (:meth:`find`), else None.

        Raises:
            WeightsMismatch: a stored file that does not hold ``key``.
        """
        return shipped if shipped is not None else self.find(key)

    def save(self, key: ArtifactKey, write: Callable[[Path], object]) -> Path:
        """Store an artifact: ``write(tmp_path)`` writes the ``.npz`` (any format), the store adds
        the key member and renames it into place atomically. Returns the artifact's path.

        Raises:
            ConfigError: the cache folder cannot be written (names ``$AMA_CACHE_DIR``).
        """
        return save_learned(self.path(key), key, write)

    def entries(self, kind: str | None = None) -> list[CacheEntry]:
        """Every artifact of the store (of ``kind``), sorted by kind and name."""
        if not self.root.is_dir():
            return []
        out = []
        for folder in sorted(p for p in self.root.iterdir() if p.is_dir()):
            if kind is not None and folder.name != kind:
                continue
            for path in sorted(folder.glob("*.npz")):
                if path.name.startswith("."):
                    continue
                try:
                    key = read_key(path)
                except WeightsMismatch:
                    key = None
                out.append(CacheEntry(folder.name, path, path.stat().st_size, key))
        return out

    def clear(self, kind: str | None = None) -> list[Path]:
        """Remove the artifacts (of ``kind``) and what else the store's folders hold (e.g. a
        compiled-code cache); returns what was removed."""
        if not self.root.is_dir():
            return []
        removed = []
        for folder in sorted(p for p in self.root.iterdir() if p.is_dir()):
            if kind is None or folder.name == kind:
                shutil.rmtree(folder)
                removed.append(folder)
        return removed


def _checked(path: Path, key: ArtifactKey) -> Path | None:
    """``path`` if it is a file holding ``key``; None when there is no file.

    Raises:
        WeightsMismatch: the file holds another key or none (it is not reused).
    """
    if not path.is_file():
        return None
    found = read_key(path)
    if found != key.as_dict():
        raise WeightsMismatch(f"cache.{key.kind}", f"{path} holds the key {found}, expected "
                              f"{key.as_dict()}; remove it (ArtifactStore.clear("
                              f"{key.kind!r}), or `ama cache clear`) and run again", str(path))
    return path


def save_learned(path: Path, key: ArtifactKey, write: Callable[[Path], object]) -> Path:
    """Write a learned part to ``path`` in the one format: ``write(tmp_path)`` writes the
    ``.npz`` (the part's arrays and its ``meta_json``), the key member is added
    (:func:`write_key`) and the file renamed into place atomically. Returns ``path``. How the
    store saves, and how the shipped parts are written.

    Raises:
        ConfigError: the folder cannot be written (names ``$AMA_CACHE_DIR``).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".npz")
        os.close(fd)
    except OSError as exc:
        raise ConfigError("AMA_CACHE_DIR", f"cannot write the folder {path.parent} "
                          f"({exc.strerror or exc}); set $AMA_CACHE_DIR to a writable "
                          "folder", "environment") from None
    tmp = Path(tmp_name)
    try:
        write(tmp)
        write_key(tmp, key)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_key(path: Path, key: ArtifactKey) -> Path:
    """Add the key member to the learned part written at ``path`` (an ``.npz`` without one):
    what :meth:`ArtifactStore.save` does to every part it stores, and how a shipped part gets
    its key. Not atomic by itself: write into a temporary file, then rename."""
    with zipfile.ZipFile(path, "a") as archive:
        if f"{KEY_MEMBER}.npy" in archive.namelist():
            raise ValueError(f"the artifact already has a member {KEY_MEMBER!r}")
        with archive.open(f"{KEY_MEMBER}.npy", "w") as member:
            np.lib.format.write_array(member, np.array(json.dumps(key.as_dict(),
                                                                  sort_keys=True)))
    return path


def sha256_of(data) -> str:
    """SHA-256 hex digest of JSON-able ``data`` (sorted keys; numpy values and dataclasses via
    ``str`` as a last resort): the hash of what an artifact depends on."""
    text = json.dumps(data, sort_keys=True, default=_plain)
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file's bytes (a description or scenario file a key names)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def read_key(path: Path) -> dict:
    """The key stored in the artifact at ``path`` (a new dict on every call; the archive is
    parsed once per content and process, :func:`_key_text`).

    Raises:
        WeightsMismatch: unreadable, or no key member.
    """
    try:
        text = _key_text(Path(path).read_bytes())
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise WeightsMismatch("cache", f"unreadable artifact {path} ({exc})", str(path)) from exc
    if text is None:
        raise WeightsMismatch("cache", f"{path} has no {KEY_MEMBER!r}: not written by the "
                              "artifact store", str(path))
    return json.loads(text)


@lru_cache(maxsize=32)
def _key_text(content: bytes) -> str | None:
    """The key member's JSON text of an artifact's bytes (None: it has none). Memoised on the
    bytes themselves: reading a file (~30–150 kB) and comparing it costs tens of µs, parsing the
    archive milliseconds; equal bytes are the same file, whatever its name or time."""
    with np.load(io.BytesIO(content), allow_pickle=False) as data:
        return str(data[KEY_MEMBER]) if KEY_MEMBER in data.files else None
