"""apps.learned_format: shipped learned parts in the one format, every array byte for byte."""

import io
import json
import zipfile

import numpy as np
import pytest

from apps import learned_format
from ama_pin.core.cache import KEY_MEMBER, META_MEMBER, ArtifactKey, read_key
from ama_pin.core.resources import PACKAGE_DATA

SHIPPED = sorted(PACKAGE_DATA.glob("*.npz"))


def _legacy(path, out):
    """The file at ``path`` written back in the layout before the one format: the key inside a
    compensator's provenance, the IK networks' provenance in ``meta``, no key member; every
    array member's bytes and compression as they are."""
    key = read_key(path)
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == f"{KEY_MEMBER}.npy":
                continue
            if info.filename == f"{META_MEMBER}.npy":
                meta = json.loads(str(np.lib.format.read_array(io.BytesIO(data))))
                name = "meta.npy" if key["kind"] == "ik" else info.filename
                if key["kind"] != "ik":
                    meta["artifact_key"] = key
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.array(json.dumps(meta)))
                dst.writestr(zipfile.ZipInfo(name, info.date_time), buffer.getvalue(),
                             compress_type=info.compress_type)
            else:
                dst.writestr(info, data, compress_type=info.compress_type)
    return out


def test_every_shipped_file_is_in_the_one_format():
    """Each shipped part holds its key and its provenance in the members of every learned part."""
    assert SHIPPED
    for path in SHIPPED:
        assert not learned_format.needs_conversion(path), path.name
        files = np.load(path).files
        assert KEY_MEMBER in files and META_MEMBER in files and "meta" not in files
        ArtifactKey.from_dict(read_key(path))   # a valid key


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_conversion_keeps_every_array_bit_identical(path, tmp_path):
    """A file in the former layout converts to the shipped one: the same key, the same
    provenance, and every array member byte for byte the same as in the previous file."""
    old = _legacy(path, tmp_path / "old.npz")
    assert learned_format.needs_conversion(old)
    new = learned_format.convert(old, tmp_path / "new.npz")
    assert not learned_format.needs_conversion(new)
    assert read_key(new) == read_key(path)
    with zipfile.ZipFile(old) as a, zipfile.ZipFile(new) as b:
        arrays = [n for n in a.namelist() if n not in ("meta.npy", f"{META_MEMBER}.npy")]
        assert arrays and all(a.read(n) == b.read(n) for n in arrays)
    with np.load(new) as b, np.load(path) as c:
        assert json.loads(str(b[META_MEMBER])) == json.loads(str(c[META_MEMBER]))
        for name in c.files:   # the provenance compared as JSON above (its text's key order
            if name == META_MEMBER:  # is the writer's: the converter's or the trainer's)
                continue
            assert c[name].dtype == b[name].dtype and np.array_equal(c[name], b[name])


def test_a_file_naming_no_key_is_refused(tmp_path):
    """A legacy file whose provenance names no key cannot be converted (no guessed key)."""
    path = tmp_path / "x.npz"
    np.savez(path, meta_json=np.array(json.dumps({"what": "no key"})), w=np.zeros(2))
    with pytest.raises(ValueError, match="no key"):
        learned_format.convert(path)
