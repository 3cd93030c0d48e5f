import os

import pytest

from taichi_ocl import runtime


@pytest.fixture(scope="session", autouse=True)
def taichi():
    """Taichi on the CPU in float64, started once for the test session before any test, with
    at least two threads (so the two-thread step is tested on any machine)."""
    runtime.init(threads=max(2, os.cpu_count() or 1))
    yield
