"""Progress bars on long work: tqdm on stderr, shown only on a terminal."""

from __future__ import annotations

import sys
from typing import Iterable

from tqdm import tqdm

__all__ = ["progress"]


def progress(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
             quiet: bool = False):
    """A tqdm progress bar on stderr, shown only on a terminal and when not ``quiet``."""
    disable = quiet or not sys.stderr.isatty()
    return tqdm(iterable, total=total, desc=desc, disable=disable, file=sys.stderr,
                dynamic_ncols=True, leave=False)
