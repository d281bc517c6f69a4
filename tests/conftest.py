"""Test-session set-up: the bounds cache (``benchmarks.bound_cache``) goes to a temporary
folder, so tests neither read the shipped thesis bounds nor write into the repository."""
import pytest


@pytest.fixture(autouse=True, scope="session")
def _bounds_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("QTOC_BOUNDS_CACHE", str(tmp_path_factory.mktemp("bound_cache")))
    yield
    mp.undo()
