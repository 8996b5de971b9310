"""Every test writes its learned parts into a private cache, never the user's."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_user_cache(tmp_path_factory):
    """$AMA_CACHE_DIR → a session temporary folder (tests that need an empty one set their own)."""
    mp = pytest.MonkeyPatch()
    from ama_pin.control.kernel_module import KERNELS_DIR_ENV
    from ama_pin.core.resources import cache_subdir
    # the compiled kernels' module (named by everything it depends on, not a learned part) is
    # built once per machine, not once per test session
    mp.setenv(KERNELS_DIR_ENV, os.environ.get(KERNELS_DIR_ENV) or str(cache_subdir("kernels")))
    mp.setenv("AMA_CACHE_DIR", str(tmp_path_factory.mktemp("ama-cache")))
    yield
    mp.undo()
