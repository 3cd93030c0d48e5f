import os

if os.environ.get("PYTEST_XDIST_WORKER"):  # test processes share the cores: no BLAS threads
    for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, "1")
# pytest wraps sys.stdout: Taichi would note so on the console (no kernel of ours prints);
# and its banner, printed by each test process, says nothing the suite needs
os.environ.setdefault("TI_ENABLE_PYBUF", "0")
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

import pytest

from taichi_ocl import runtime


@pytest.fixture(scope="session", autouse=True)
def taichi():
    """Taichi on the CPU in float64, started once for the test session before any test, with
    at least two threads (so the two-thread step is tested on any machine)."""
    runtime.init(threads=max(2, os.cpu_count() or 1))
    yield
