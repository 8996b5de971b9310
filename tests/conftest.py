"""Every test writes its learned parts into a private cache, never the user's."""

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_user_cache(tmp_path_factory):
    """$AMA_CACHE_DIR → a session temporary folder (tests that need an empty one set their own)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("AMA_CACHE_DIR", str(tmp_path_factory.mktemp("ama-cache")))
    yield
    mp.undo()
