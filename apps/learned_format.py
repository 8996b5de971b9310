"""Bring shipped learned parts into the one format of :mod:`ama_pin.core.cache`.

    python -m apps.learned_format              # convert every ama_pin/data/*.npz in place
    python -m apps.learned_format --check      # exit 1 if a shipped file is not in the format

The format: the part's arrays, its provenance as JSON in ``meta_json`` and its key as JSON in
``artifact_key``. A file in an older layout — the IK networks' provenance in ``meta``, a
compensator's key inside its provenance — is rewritten: every array member is copied byte for
byte (its ``.npy`` bytes and its compression unchanged), the provenance moves to ``meta_json``
without the key, and the key becomes its own member (the IK networks' key is their kinematics
hash, which their provenance names). A file already in the format is left untouched.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from ama_pin.core.cache import KEY_MEMBER, META_MEMBER, ArtifactKey, save_learned
from ama_pin.core.resources import PACKAGE_DATA

LEGACY_META = "meta"
"""The member that held the IK networks' provenance before the one format."""


def _npy(name: str) -> str:
    return f"{name}.npy"


def needs_conversion(path: Path) -> bool:
    """Whether the learned part at ``path`` lacks the key member or keeps a legacy meta."""
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    return _npy(KEY_MEMBER) not in names or _npy(LEGACY_META) in names


def _key_of(meta: dict) -> ArtifactKey:
    """The key a legacy file's provenance names (a compensator's ``artifact_key``, or the IK
    networks' ``kinematics_sha256``)."""
    if "artifact_key" in meta:
        return ArtifactKey.from_dict(meta["artifact_key"])
    if "kinematics_sha256" in meta:
        return ArtifactKey("ik", (("kinematics", meta["kinematics_sha256"]),))
    raise ValueError("the provenance names no key (no artifact_key, no kinematics_sha256)")


def convert(path: Path, out: Path | None = None) -> Path:
    """Write the part at ``path`` in the one format to ``out`` (default: in place, atomically);
    every other member's bytes are copied unchanged. Returns the path written."""
    path = Path(path)
    out = Path(out) if out is not None else path
    with zipfile.ZipFile(path) as src:
        infos = src.infolist()
        members = {i.filename: src.read(i) for i in infos}
    legacy = _npy(LEGACY_META) if _npy(LEGACY_META) in members else _npy(META_MEMBER)
    meta = json.loads(str(np.lib.format.read_array(io.BytesIO(members[legacy]))))
    key = _key_of(meta)
    meta.pop("artifact_key", None)
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.array(json.dumps(meta, sort_keys=True)))
    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w") as dst:
            for info in infos:
                if info.filename == _npy(KEY_MEMBER):
                    continue
                if info.filename == legacy:
                    dst.writestr(zipfile.ZipInfo(_npy(META_MEMBER), info.date_time),
                                 buffer.getvalue(), compress_type=info.compress_type)
                else:
                    dst.writestr(info, members[info.filename], compress_type=info.compress_type)

    return save_learned(out, key, write)


def main(argv: list[str] | None = None) -> int:
    """Convert (or, with ``--check``, list) the shipped files not in the one format."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="convert nothing; exit 1 if any "
                        "shipped file needs it")
    args = parser.parse_args(argv)
    stale = [p for p in sorted(Path(PACKAGE_DATA).glob("*.npz")) if needs_conversion(p)]
    for path in stale:
        if args.check:
            print(f"{path.name}: not in the one format")
        else:
            convert(path)
            print(f"converted {path.name}", file=sys.stderr)
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
