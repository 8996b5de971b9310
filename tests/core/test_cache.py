"""The artifact store: keyed files, written atomically, the key checked on every read."""


import numpy as np
import pytest

from ama_pin.core.cache import ArtifactKey, ArtifactStore, read_key, save_learned, sha256_of
from ama_pin.core.errors import ConfigError, WeightsMismatch

A, B = "a" * 64, "b" * 64


def _write(arrays):
    def write(path):
        np.savez(path, **arrays)
    return write


def test_save_then_find_returns_the_file_and_the_arrays_survive(tmp_path):
    """An artifact saved under a key is found under it, holds its arrays and the key."""
    store = ArtifactStore(tmp_path)
    key = ArtifactKey("ik", (("kinematics", A),))
    path = store.save(key, _write({"w": np.arange(3.0)}))
    assert path == tmp_path / "ik" / f"{A[:12]}.npz"
    assert store.find(key) == path
    with np.load(path) as data:
        assert data["w"].tolist() == [0.0, 1.0, 2.0]
    assert read_key(path) == {"kind": "ik", "hashes": {"kinematics": A}}
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]


def test_a_different_key_is_a_different_file(tmp_path):
    """Two keys never share a file: saving the second leaves the first as it was."""
    store = ArtifactStore(tmp_path)
    first = store.save(ArtifactKey("compensator", (("arm", A), ("scenario", A))),
                       _write({"w": np.zeros(2)}))
    before = first.read_bytes()
    second = store.save(ArtifactKey("compensator", (("arm", A), ("scenario", B))),
                        _write({"w": np.ones(2)}))
    assert second != first and first.read_bytes() == before
    assert store.find(ArtifactKey("compensator", (("arm", B), ("scenario", B)))) is None


def test_a_file_whose_key_does_not_match_its_name_is_an_error(tmp_path):
    """A file at a key's path holding another key (or none) is refused, never reused."""
    store = ArtifactStore(tmp_path)
    key = ArtifactKey("ik", (("kinematics", A),))
    other = ArtifactKey("ik", (("kinematics", A[:12] + "0" * 52),))  # same name, other key
    store.save(other, _write({"w": np.zeros(1)}))
    with pytest.raises(WeightsMismatch, match="ama cache clear"):
        store.find(key)
    np.savez(store.path(key), w=np.zeros(1))  # a file the store did not write
    with pytest.raises(WeightsMismatch, match="artifact_key"):
        store.find(key)


def test_a_failed_write_leaves_nothing(tmp_path):
    """An exception in the writer leaves no file and no temporary file behind."""
    store = ArtifactStore(tmp_path)
    key = ArtifactKey("ik", (("kinematics", A),))

    def broken(path):
        path.write_bytes(b"half")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        store.save(key, broken)
    assert list((tmp_path / "ik").iterdir()) == []


def test_unwritable_cache_is_a_config_error_naming_the_variable(tmp_path):
    """A cache folder that cannot be created → ConfigError naming AMA_CACHE_DIR."""
    (tmp_path / "file").write_text("x")
    store = ArtifactStore(tmp_path / "file" / "cache")
    with pytest.raises(ConfigError, match="AMA_CACHE_DIR"):
        store.save(ArtifactKey("ik", (("kinematics", A),)), _write({"w": np.zeros(1)}))


def test_entries_and_clear(tmp_path):
    """entries lists every artifact with its key; clear(kind) removes that kind only."""
    store = ArtifactStore(tmp_path)
    store.save(ArtifactKey("ik", (("kinematics", A),)), _write({"w": np.zeros(1)}))
    store.save(ArtifactKey("compensator", (("arm", B),)), _write({"w": np.zeros(1)}))
    assert [(e.kind, e.key["hashes"]) for e in store.entries()] == [
        ("compensator", {"arm": B}), ("ik", {"kinematics": A})]
    assert store.clear("ik") == [tmp_path / "ik"]
    assert [e.kind for e in store.entries()] == ["compensator"]
    store.clear()
    assert store.entries() == []


def test_store_follows_the_environment(monkeypatch, tmp_path):
    """The default store's root is $AMA_CACHE_DIR, read when used."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "later"))
    assert ArtifactStore().root == tmp_path / "later"


def test_keys_reject_what_is_not_a_digest():
    """A kind with a slash or a hash that is not hex is refused (no path escapes)."""
    with pytest.raises(ValueError):
        ArtifactKey("../ik", (("k", A),))
    with pytest.raises(ValueError):
        ArtifactKey("ik", (("k", "../../etc/passwd"),))


def test_sha256_of_is_order_independent_and_sensitive():
    """Dict order does not change the hash; any value does."""
    assert sha256_of({"a": 1, "b": [1.0, 2.0]}) == sha256_of({"b": [1.0, 2.0], "a": 1})
    assert sha256_of({"a": 1}) != sha256_of({"a": 1.0000001})
    assert sha256_of({"x": np.array([1.0, 2.0])}) == sha256_of({"x": [1.0, 2.0]})


def test_lookup_takes_shipped_then_stored_then_none(tmp_path):
    """The policy's order: the shipped file that serves the key (the store is not read), else
    the store's file, else None; a stored file of another key is refused, not reused."""
    store = ArtifactStore(tmp_path / "store")
    key = ArtifactKey("demo", (("x", "ab" * 32),))
    shipped = save_learned(tmp_path / "shipped.npz", key, lambda p: np.savez(p, a=np.ones(1)))
    assert store.lookup(key) is None
    assert store.lookup(key, shipped) == shipped
    path = store.save(key, lambda p: np.savez(p, a=np.zeros(1)))
    assert store.lookup(key) == path and store.lookup(key, shipped) == shipped
    other = ArtifactKey("demo", (("x", "cd" * 32),))
    store.path(other).write_bytes(path.read_bytes())   # a file under the other key's name
    with pytest.raises(WeightsMismatch):
        store.lookup(other)


def test_one_format_shipped_and_stored(tmp_path):
    """A part saved by the store and one written by save_learned hold the same members: the
    part's arrays, and the key member, readable with read_key and ArtifactKey.from_dict."""
    key = ArtifactKey("demo", (("x", "ab" * 32), ("y", "cd" * 32)))
    a = ArtifactStore(tmp_path / "s").save(key, lambda p: np.savez(p, w=np.arange(3.0)))
    b = save_learned(tmp_path / "b.npz", key, lambda p: np.savez(p, w=np.arange(3.0)))
    assert sorted(np.load(a).files) == sorted(np.load(b).files) == ["artifact_key", "w"]
    assert ArtifactKey.from_dict(read_key(a)) == ArtifactKey.from_dict(read_key(b)) == key


def _same_stat_rewrite(path, content: bytes) -> None:
    """Rewrite ``path`` in place (same inode) with ``content`` (same size) and give it back its
    old modification time: only the bytes tell the two versions apart."""
    import os

    st = os.stat(path)
    assert len(content) == st.st_size
    with open(path, "r+b") as fh:
        fh.write(content)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert os.stat(path).st_ino == st.st_ino and os.stat(path).st_mtime_ns == st.st_mtime_ns


def test_read_key_follows_the_bytes_not_the_name_size_or_time(tmp_path):
    """The key read from a file is that of its bytes now: a file rewritten in place with the
    same size and time but another key reads as the other key (the per-process memo is keyed
    by content); each call gives a new dict."""
    one = save_learned(tmp_path / "one.npz", ArtifactKey("ik", (("kinematics", A),)),
                       _write({"w": np.zeros(2)}))
    two = save_learned(tmp_path / "two.npz", ArtifactKey("ik", (("kinematics", B),)),
                       _write({"w": np.zeros(2)}))
    assert read_key(one)["hashes"] == {"kinematics": A}
    assert read_key(two)["hashes"] == {"kinematics": B}
    first = read_key(one)
    first["hashes"]["kinematics"] = "changed by the caller"
    assert read_key(one)["hashes"] == {"kinematics": A}
    _same_stat_rewrite(one, two.read_bytes())
    assert read_key(one)["hashes"] == {"kinematics": B}
