import pytest

from taichi_ocl import runtime


@pytest.fixture(scope="session")
def taichi():
    """Taichi on the CPU in float64, started once for the test session."""
    runtime.init()
    yield
