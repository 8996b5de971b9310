"""The IK networks of an arm: the shipped ones, the cached ones, or trained on first use.

The four RBF modules depend on the arm's kinematics only
(:func:`~ama_pin.planning.ik.rbf_ik.kinematics_sha256`: the DH table and the locked joints;
masses and colours do not matter). For the default arm's kinematics the shipped, read-only
``ama_pin/data/ik_weights.npz`` is used; for any other arm the user cache's
``ik/<kinematics>.npz`` (:mod:`ama_pin.core.cache`). When neither exists, :func:`ik_networks`
trains the networks (full size, a one-line note on stderr and a progress bar) and stores them
— or, with ``train=False``, raises a :class:`~ama_pin.core.errors.ConfigError` naming the
command that trains them.
"""

from __future__ import annotations

import sys
import time
from functools import lru_cache
from pathlib import Path
from typing import Callable


from ama_pin.core.cache import ArtifactKey, ArtifactStore, read_key
from ama_pin.core.errors import MissingLearnedPart
from ama_pin.core.progress import progress
from ama_pin.planning.ik.rbf_ik import WEIGHTS_PATH, RBFIK
from ama_pin.planning.ik.training import TrainSettings, train_rbf_ik

__all__ = ["ik_key", "shipped_ik_key", "shipped_kinematics_sha256", "ik_networks", "train_and_store_ik",
           "FIRST_USE_SECONDS_ESTIMATE", "FIRST_USE_SETTINGS"]

FIRST_USE_SECONDS_ESTIMATE = 40
"""About how long the full training of the four modules takes here [s] (31–37 s measured on a
lightly loaded 2-core machine; docs/upper-layer.md): the estimate the first-use note prints."""


FIRST_USE_SETTINGS = TrainSettings()
"""The training a first use runs: the full size of the shipped weights (docs/upper-layer.md)."""


def ik_key(description) -> ArtifactKey:
    """The key of the IK networks of an arm description: its kinematics hash."""
    return ArtifactKey("ik", (("kinematics", description.kinematics_sha256),))


@lru_cache(maxsize=1)
def shipped_ik_key() -> ArtifactKey | None:
    """The key the shipped weights carry (None when there are none)."""
    return ArtifactKey.from_dict(read_key(WEIGHTS_PATH)) if WEIGHTS_PATH.is_file() else None


def shipped_kinematics_sha256() -> str:
    """The kinematics hash the shipped weights were trained for ("" when there are none)."""
    key = shipped_ik_key()
    return "" if key is None else dict(key.hashes)["kinematics"]


def ik_networks(arm, *, train: bool = True, store: ArtifactStore | None = None,
                quiet: bool = False, note: Callable[[str], None] | None = None) -> RBFIK:
    """The IK networks of ``arm``: shipped, cached, or trained now and cached (the one policy
    of every learned part, :mod:`ama_pin.core.cache`).

    Args:
        arm: the :class:`~ama_pin.model.robot.Arm`.
        train: train what is missing (else a MissingLearnedPart naming the function that does).
        store: the artifact store (default: the user cache).
        quiet: no progress bar.
        note: where the one-line note on a first-use training goes (default: stderr).

    Raises:
        MissingLearnedPart: none stored and ``train`` is False; WeightsMismatch: a cached file
            whose key differs from its name.
    """
    key = ik_key(arm.description)
    store = store or ArtifactStore()
    path = store.lookup(key, WEIGHTS_PATH if key == shipped_ik_key() else None)
    if path is not None:
        return _load(str(path), path.stat().st_mtime_ns)
    sha, source = dict(key.hashes)["kinematics"], arm.description.source
    if not train:
        raise MissingLearnedPart(
            "ik", f"no IK networks for arm kinematics {sha[:12]}… ({source}) in {store.root}",
            "train them with train_and_store_ik(arm, settings) (or pass train=True)",
            description=str(source))
    (note or _stderr)(f"no IK networks for arm {sha[:8]}… ({source}): training 4 modules, "
                      f"~{FIRST_USE_SECONDS_ESTIMATE} s")
    return train_and_store_ik(arm, FIRST_USE_SETTINGS, store, quiet=quiet)[0]


def train_and_store_ik(arm, settings: TrainSettings, store: ArtifactStore | None = None, *,
                       quiet: bool = False, on_iteration=None):
    """Train the four modules of ``arm`` and store them under its key (replacing an earlier
    training of the same kinematics); returns (RBFIK, {branch: TrainResult}) with
    ``ik.meta["path"]`` set to the stored file."""
    store = store or ArtifactStore()
    with progress(total=4 * (settings.max_iterations + 1), desc="train IK", quiet=quiet) as bar:
        def tick(branch, it, tr, va):
            bar.set_postfix_str(f"{branch} it {it} val {va:.2e} rad")
            bar.update(1)
            if on_iteration is not None:
                on_iteration(branch, it, tr, va)

        start = time.perf_counter()
        ik, results = train_rbf_ik(arm, settings, on_iteration=tick)
        ik.meta["train_wall_s"] = time.perf_counter() - start
    path = store.save(ik_key(arm.description), ik.save)
    ik.meta["path"] = str(path)
    return ik, results


@lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int) -> RBFIK:
    """The networks of a file whose key was checked (one object per file version)."""
    return RBFIK.load(Path(path))


def _stderr(text: str) -> None:
    print(f"ama: {text}", file=sys.stderr, flush=True)
