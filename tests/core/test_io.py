"""Atomic writers: a failed write leaves the previous file."""

import pytest

from ama_pin.core.io import write_text_atomic


def test_write_text_atomic_leaves_the_old_file_on_error(tmp_path):
    """A failing write keeps the previous content and leaves no temporary file behind."""
    path = tmp_path / "out.urdf"
    write_text_atomic(path, "old\n")
    with pytest.raises(UnicodeEncodeError):
        write_text_atomic(path, "new\n" * 1000 + "\ud800")  # a lone surrogate fails mid-write
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.urdf"]
