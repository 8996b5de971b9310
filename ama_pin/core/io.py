"""Files written whole or not at all, and JSON at the edge.

Every file ama-pin writes goes through :func:`write_bytes_atomic` / :func:`write_text_atomic`
(a temporary file in the same folder, then ``os.replace``): an interrupted write leaves the
previous file, never half of a new one. :func:`save_npz_atomic` does the same for numpy
archives, and :func:`to_jsonable` turns numpy values into what :mod:`json` can write.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_text_atomic", "write_bytes_atomic", "save_npz_atomic", "write_json_atomic",
           "to_jsonable"]


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically: a temporary file in the same folder, then
    rename. On any error the destination is left as it was and the temporary file is removed.
    """
    return _write_atomic(path, text, "w")


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`write_text_atomic`), e.g. a PNG."""
    return _write_atomic(path, data, "wb")


def save_npz_atomic(path: str | Path, arrays: dict[str, np.ndarray], *,
                    compressed: bool = True) -> Path:
    """Write ``arrays`` as an ``.npz`` archive to ``path`` atomically."""
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return write_bytes_atomic(path, buf.getvalue())


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` (numpy values allowed) as indented JSON to ``path`` atomically."""
    return write_text_atomic(path, json.dumps(to_jsonable(obj), indent=2) + "\n")


def _write_atomic(path: str | Path, content, mode: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if "b" not in mode else {})) as fh:
            fh.write(content)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def to_jsonable(obj: Any) -> Any:
    """Numpy arrays/scalars → lists/floats, recursively; non-finite floats → None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
